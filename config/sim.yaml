# dual_arm_sim: two torque-controlled Franka Panda arms carrying a 12 kg box (MuJoCo, 1 kHz).
# Read by dual_arm_sim.config.load_config; the ROS node dual_panda_sim takes its path as the
# `sim_config` parameter. Units: m, rad, kg, N, Nm, s.

timestep: 0.001          # s; the 1 kHz torque loop runs once per physics step
armature: 0.1            # kg m^2 per joint (reflected rotor inertia; keeps 1 ms impedance stable)
weld_solref: [0.005, 1.0]   # rigid grasp stiffness (timeconst, dampratio): ~1 mm sag at 12 kg
brake_solref: [0.005, 1.0]  # reflex brakes (joint equality constraints)

object:
  mass: 12.0                    # kg
  size: [0.20, 0.40, 0.12]      # m, full box edges (x, y, z); the grasps sit on the y ends

# Bases upright, side by side 1 m apart, both facing +x (the shared workspace in front).
# grasp_position / grasp_rpy: the TCP pose in the object frame (top-down grasps on the handles
# at the two ends, 0.15 m either side of the centre of mass; TCP z pointing down).
arms:
  left_arm:
    prefix: left_
    base_position: [0.0, 0.5, 0.0]
    base_yaw: 0.0
    grasp_position: [0.0, 0.15, 0.06]
    grasp_rpy: [3.141592653589793, 0.0, 0.0]
    q_posture: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # null-space target ('ready')
  right_arm:
    prefix: right_
    base_position: [0.0, -0.5, 0.0]
    base_yaw: 0.0
    grasp_position: [0.0, -0.15, 0.06]
    grasp_rpy: [3.141592653589793, 0.0, 0.0]
    q_posture: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

# Per-arm torque law (dual_arm_sim.controller.ControllerGains). The impedance follows the
# object's measured pose, so its error is the grasp compliance (~1 mm): these terms add well
# under 1 Nm and leave the weaker arm's margin (1 - G/F_max) f_max to the load share.
controller:
  kp: 1000.0
  dp: 30.0
  kr: 30.0
  dr: 1.0
  kn: [4.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0]
  dn: [2.0, 2.0, 2.0, 2.0, 0.3, 0.3, 0.3]
  null_torque_max: 3.0

# The simulated person moving the object (dual_arm_sim.operator.OperatorGains).
operator:
  kp: 800.0
  dp: 200.0
  kr: 600.0
  dr: 30.0
  force_max: 150.0
  torque_max: 25.0

scenario: config/scenarios/fig3_four_poses.yaml
