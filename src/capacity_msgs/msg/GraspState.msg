# How one hand holds the carried object (dual_panda_sim, at its telemetry rate): the grasp wrench against the
# grasp wrench set of the object description, and the handle's slip in the fingers since the grasp closed.
# Every 1 ms physics step is measured; the max_* fields keep the peaks between two messages.
std_msgs/Header header          # stamp: sim time; frame_id: the arm's TCP frame (<prefix>panda_hand_tcp)
string arm
string grasp_type               # fixture | parallel_gripper
geometry_msgs/Wrench wrench     # N, Nm: what the hand applies on the object now (TCP frame, moment about the TCP)
float64 ratio                   # grasp wrench ratio now: max_k A_k w / b_k over the grasp wrench set (<= 1 inside)
float64 max_ratio               # the largest ratio since the previous message
float64 slip_mm                 # mm: the handle's displacement relative to the TCP since the grasp closed, now
float64 slip_deg                # deg: the handle's rotation relative to the TCP since the grasp closed, now
float64 max_slip_mm             # mm, the largest since the previous message
float64 max_slip_deg            # deg, the largest since the previous message
uint32 contacts                 # contact points of the pads on the handle now (0 with a fixture)
string failure                  # the worst so far: none | slip (beyond the bound) | overload (fixture: ratio > 1) | dropped
