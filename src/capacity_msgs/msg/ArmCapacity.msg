# Force capacity of one arm along one task-space direction
std_msgs/Header header            # stamp: time of the joint state used; frame_id: arm base frame
string arm
geometry_msgs/Vector3 direction   # unit vector in header.frame_id, default (0,0,1)
float64 max_force                 # N, largest force the hand can apply along +direction
float64 min_force                 # N, along -direction (<= 0)
string limiting_joint             # joint whose torque limit bounds max_force
float64 compute_time              # s spent computing this message
geometry_msgs/Pose tcp_pose       # pose of the tip frame (the grasp) in header.frame_id, forward kinematics of the joint state used
# The arm's residual wrench polytope (H-representation) at the same joint state:
# {w = (force N, moment Nm about the tip, header.frame_id axes) : residual_min <= J^T w <= residual_max}
float64[] wrench_jacobian         # 6 x n, row-major: the tip frame Jacobian, linear rows first (empty if not published)
float64[] residual_min            # Nm, n: tau_min - tau_bias
float64[] residual_max            # Nm, n: tau_max - tau_bias
# The wrench the hand applies on the object as the joint torque sensors see it at the same joint state (static:
# J^T w = tau_J - g(q), least squares over the n joints; tau_J = the joint state's effort), header.frame_id axes,
# moment about the tip. Empty when the joint state carries no efforts. Valid while the arm is (nearly) still.
float64[] measured_wrench             # 6: force N, moment Nm
float64[] measured_wrench_covariance  # 36, row-major (N^2, N Nm, Nm^2): from the node's torque_sensor_std
