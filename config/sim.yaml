# dual_arm_sim: two torque-controlled Franka Panda arms carrying a 12 kg box (MuJoCo, 1 kHz).
# Read by dual_arm_sim.config.load_config; the ROS node dual_panda_sim takes its path as the
# `sim_config` parameter. Units: m, rad, kg, N, Nm, s.

timestep: 0.001          # s; the 1 kHz torque loop runs once per physics step
armature: 0.1            # kg m^2 per joint (reflected rotor inertia; keeps 1 ms impedance stable)
weld_solref: [0.005, 1.0]   # rigid grasp stiffness (timeconst, dampratio): ~1 mm sag at 12 kg
brake_solref: [0.005, 1.0]  # reflex brakes (joint equality constraints)

# The carried object, how the hands hold it (grasp type: fixture or parallel_gripper, grip force, friction)
# and every arm's grasp: one description shared with the load-sharing node.
object: object.yaml

# MuJoCo settings of the parallel gripper (dual_arm_sim.model.GripperContact); the physical grasp is the
# object description's. Measured at dt = 1 ms, 12 kg held statically at 70 N per pad: the handles creep
# < 0.05 mm/s (impratio 10 and solimp 0.95/0.99: 0.4 mm/s).
gripper:
  solref: [0.004, 1.0]                 # pad/handle contacts (timeconst s, dampratio)
  solimp: [0.99, 0.999, 0.001, 0.5, 2.0]
  impratio: 100.0                      # elliptic cones; frictional vs normal impedance (less creep)
  solver_tolerance: 1.0e-12            # Newton's stop (MuJoCo's 1e-8 needs more iterations per step here)
  pad_thickness: 0.006                 # m along the grip axis
  finger_armature: 0.05                # kg, the finger drive's reflected inertia
  finger_damping: 2.0                  # N s/m per finger
  mimic_solref: [0.004, 1.0]           # the fingers' coupling (the URDF's mimic)
  settle_time: 0.2                     # s the closed grasp settles under the weight, arms held, before t = 0

# When a grasp has failed (dual_arm_sim.grasp.GraspMonitorSpec): the verdict's slip bound.
grasp_monitor:
  slip_max_mm: 2.0       # mm of the handle's motion in the fingers since the grasp closed
  slip_max_deg: 1.0      # deg of its rotation in the fingers
  drop_slip_mm: 20.0     # mm: the handle has left the pads (dropped)
  drop_time: 0.05        # s without any pad contact: dropped

# Bases upright, side by side 1 m apart, both facing +x (the shared workspace in front).
arms:
  left_arm:
    prefix: left_
    base_position: [0.0, 0.5, 0.0]
    base_yaw: 0.0
    q_posture: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # null-space target ('ready')
  right_arm:
    prefix: right_
    base_position: [0.0, -0.5, 0.0]
    base_yaw: 0.0
    q_posture: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

# What a real Panda pair has (dual_arm_sim.hardware.HardwareSpec, sources there). The experiment's
# --ideal switch replaces all of it with idealised robots, for comparison (HardwareSpec.ideal: no friction,
# actuation delay or torque-rate limit, brakes of unlimited torque, no position/velocity reflex or supervisor,
# the controllers on the true object state) and the operator's limits with 150 N / 25 Nm.
hardware:
  friction_coulomb: [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56]   # Nm (Gaz et al., RA-L 2019)
  friction_viscous: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]         # Nm s/rad (assumed)
  friction_compensation: 0.8    # the Panda's joint loop compensates its friction; its model is 20 % low
  friction_compensation_speed: 0.02   # rad/s, tanh smoothing: stiction is not compensated
  actuation_delay: 0.001        # s, command to motor torque (a multiple of the time step)
  torque_rate_limit: 1000.0     # Nm/s per joint (libfranka kMaxTorqueRate)
  brake_torque: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]     # Nm the brakes hold before slipping
  velocity_limit: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]  # rad/s (libfranka), reflex above
  position_limit_reflex: true   # a joint reaching its URDF position limit stops the arm
  supervisor: true              # a reflex on one arm stops the pair
  state_estimate: forward_kinematics   # the controllers know the object from their joint states

# The pair's torque controller (pair_controller: robot-side user code the simulated robots call at 1 kHz, as a
# libfranka control callback): its gains, in their own file.
controller: config/controller.yaml   # relative to this file or to the repository root

# The simulated operator guiding the object (dual_arm_sim.operator), saturated at what a person applies
# with one hand without effort (force_max, torque_max). model: ideal - a 1 kHz PD on the true state at the
# centre of mass, stiff enough (30 N at 12 mm) to drag the arms through their joint friction (the comparison
# case); person - a person holding a handle of the box: soft intrinsic impedance now, a voluntary correction
# of what they saw a reaction time ago (sources and assumptions: dual_arm_sim.operator.PersonGains).
operator:
  model: ideal
  kp: 2500.0          # ideal PD
  dp: 250.0
  kr: 600.0
  dr: 30.0
  force_max: 30.0     # N
  torque_max: 2.0     # Nm
  person:
    intrinsic_stiffness: 300.0       # N/m  (relaxed arm 200-800 N/m, Mussa-Ivaldi 1985, Tee/Burdet 2004)
    intrinsic_damping: 30.0          # N s/m
    intrinsic_rot_stiffness: 5.0     # Nm/rad (assumption)
    intrinsic_rot_damping: 0.5       # Nm s/rad (assumption)
    voluntary_stiffness: 600.0       # N/m on the delayed error (assumption)
    voluntary_damping: 60.0          # N s/m
    voluntary_rot_stiffness: 10.0    # Nm/rad
    voluntary_rot_damping: 1.0       # Nm s/rad
    delay: 0.18                      # s, reaction time (150-250 ms); a multiple of the time step
    bandwidth: 2.0                   # Hz, voluntary correction (1-2 Hz)
    handle: [0.10, 0.0, 0.0]         # m, object frame: the middle of the box's +x face, facing the pair

# Plant != model (dual_arm_sim.plant_mismatch): the simulated links and torque sensors differ from the URDF the
# nodes use - each link's mass and each coordinate of its centre of mass within +-link_mass / +-link_com
# (fractions), each joint torque sensor offset within +-torque_sensor_offset Nm, drawn from seed. Off by default
# (the tables are measured without); run_experiment --plant-mismatch turns it on. Assumed magnitudes.
plant_mismatch:
  enabled: false
  seed: 7
  link_mass: 0.05
  link_com: 0.05
  torque_sensor_offset: 0.5

scenario: config/scenarios/fig3_four_poses.yaml
