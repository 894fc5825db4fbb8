# How the carried load's weight is split between arms
std_msgs/Header header
string strategy                   # "adaptive", "constant" or "optimal"
string[] arms
float64[] shares                  # lambda_i, sum to 1
float64[] capacities              # N, each arm's capacity along its lifting direction as the split used it (with an object description: at the hand moment the split commands, so capacity - setpoint is a true margin)
float64[] setpoints               # N, upward force each arm must apply
float64 demand                    # N, weight to carry (M g)
float64 total_capacity            # N, sum of capacities
bool feasible                     # every setpoint within its arm's capacity, every commanded wrench within its torque limits and its grasp wrench set
bool stale                        # some capacity is older than its timeout; last valid split held
geometry_msgs/Wrench[] wrenches   # per arm: the commanded hand wrench (force N, moment Nm about the TCP), in the arm's base frame
float64 moment_residual           # Nm, |sum_i (m_i + p_i x F_i)| in the object frame: 0 when the commanded wrenches balance the object
float64 carriable_mass            # kg, largest mass this split's rule could carry now (optimal: the LP's s* M; adaptive/constant: M times the largest multiple of these wrenches within the torque limits and the grasp wrench set)
float64[] torque_margins          # per arm, optimal only: smallest normalised joint torque margin min(tau_max - tau, tau - tau_min) / (tau_max - tau_min)
float64 solve_time                # s, optimal only: time of the LPs of this split
float64[] grasp_ratios            # per arm: the commanded hand wrench against the object's grasp wrench set (its gauge: <= 1 the grasp holds it, > 1 it does not); empty without an object description
