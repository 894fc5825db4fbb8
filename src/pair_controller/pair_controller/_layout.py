"""The layouts of the pair controller's flat arrays (one arm's model vector, kinematics row, scratch row,
parameter row, co-manipulation state; the pair's co-manipulation parameters and state) and its flag values: the
constants every kernel module of this package and the controller share (plain Python: numba freezes them into
the kernels, so each kernel module keys its cache on this file)."""

N_JOINTS = 7

# ---- layout of one arm's model vector (ArmModel + its base pose): the serial chain, flattened from pinocchio
J_STRIDE = 25            # per joint: placement in the parent joint's frame R (9, row-major), t (3); axis in the
J_R, J_T, J_AXIS, J_MASS, J_LEVER = 0, 9, 12, 15, 16   # joint frame (3); mass of the body it moves (1), its COM (3)
J_INERTIA = 19           # 6: its rotational inertia about its COM, joint frame (Ixx, Ixy, Ixz, Iyy, Iyz, Izz)
M_TCP_R = N_JOINTS * J_STRIDE        # 9: TCP frame in the last joint's frame
M_TCP_T = M_TCP_R + 9                # 3
M_BASE_R = M_TCP_T + 3               # 9: world_R_base
M_BASE_T = M_BASE_R + 9              # 3: base position in the world
N_MODEL = M_BASE_T + 3

# ---- layout of one arm's kinematics output row (world frame)
K_POS = 0                # 3: TCP position
K_ROT = 3                # 9: world_R_tcp, row-major
K_JAC = 12               # 42: 6 x 7 TCP Jacobian, row-major, linear rows first, at the TCP, world axes
K_GRAV = 54              # 7: gravity torque g(q) of the arm's own links (hand included)
N_KIN = 61

# ---- layout of one arm's scratch row
W_ORIGIN = 0             # 21: joint origins (world)
W_AXIS = 21              # 21: joint axes (world)
W_COM = 42               # 21: link COMs (world)
W_A = 63                 # 36: J J^T + reg I
W_L = 99                 # 36: its Cholesky factor
W_B, W_Y, W_X = 135, 141, 147   # 6 each: J tau0, forward and backward substitution
W_TAU0 = 153             # 7: posture torque
W_TWIST = 160            # 6: J qd
W_WRENCH = 166           # 6: the wrench the law applies
W_RREL = 172             # 9: grasp frame vs TCP
W_HAND = 181             # 6: the wrench the hand applies on the object, from the torque sensors (force, moment
                         #    about the TCP; world axes)
W_LROT = 187             # 63: each link's rotation world_R_link (row-major), from arm_kinematics
W_TAUIN = 250            # 7: the links' own inertial torque M(q) qdd + C(q, qd) qd (gravity excluded)
W_NE = 257               # 42: per link its inertial force (3) and moment about the world origin (3)
N_WORK = 299

# ---- layout of one arm's co-manipulation state (the joint accelerations its inertia needs)
AS_DQPREV = 0            # 7: last cycle's joint velocities
AS_QDD = 7               # 7: joint accelerations, low-passed finite difference
N_ARM_STATE = 14

# ---- layout of one arm's float parameter row
P_KP, P_DP, P_KR, P_DR, P_NULLMAX, P_REG = range(6)
P_GRASP_POS = 6          # 3: TCP position in the object frame
P_GRASP_ROT = 9          # 9: object_R_tcp, row-major
P_KN = 18                # 7
P_DN = 25                # 7
P_QPOST = 32             # 7: the posture target
P_TAUMAX = 39            # 7
P_GRAVITY = 46           # 3: world gravity (m/s^2)
P_QMIN = 49              # 7: position limits flagged (-inf: none)
P_QMAX = 56              # 7 (inf: none)
P_VMAX = 63              # 7: velocity limits flagged (inf: none)
P_KLEVEL, P_DLEVEL = 70, 71   # this arm's part of the pair's levelling stiffness / damping
P_FBMAX = 72             # 7: the feedback torque budget per joint (Nm; inf: none), see ControllerGains
P_FBWMAX = 79            # 6: the feedback wrench bound at the hand, TCP axes (N, Nm; inf: none)
P_FBWON = 85             # 1: 1.0 if any of P_FBWMAX is finite (the bound is applied), else 0.0
N_PARAMS = 86

# ---- flags: each entry is a joint index (0..N_JOINTS-1) or NO_JOINT, never a count or status
F_POSITION, F_VELOCITY = 0, 1
N_FLAGS = 2
NO_JOINT = -1

# ---- an object estimate: position (3), rotation row-major (9), COM velocity (3), angular velocity (3), world
OBJ_EST_SIZE = 18

# ---- co-manipulation (pair_follow): parameters ...
PA_ON, PA_DT, PA_K, PA_D, PA_KYAW, PA_DYAW = 0, 1, 2, 3, 4, 5   # on flag; s; box impedance N/m, N s/m, Nm/rad, Nm s/rad
PA_MASS = 6              # 3: the admittance's virtual mass per world axis (kg)
PA_DAMP = 9              # 3: its virtual damping per axis (N s/m)
PA_IYAW, PA_DAYAW = 12, 13   # yaw: virtual inertia (kg m^2), damping (Nm s/rad)
PA_HANDLE = 14           # 3: where a person holds the object (object frame): their push there turns nothing
PA_SENSORS = 17          # 1: the push from the joint torque sensors (hand wrenches); 0: what the impedance resists
PA_INERTIA = 18          # 1: add the object's modelled m a to the sensed push; 0: leave it out
PA_ACC_TAU = 19          # s: time constant of the low pass on the accelerations (object's, joints': finite differences)
PA_ARM_INERTIA = 20      # 1: subtract the arms' own link inertia (M qdd + C qd) from tau_J - g; 0: leave it in
PA_TARE = 21             # s: the sensed push's first cycles are its bias (the mean), the setpoint held meanwhile
N_PAIR_PARAMS = 22
PUSH_IMPEDANCE, PUSH_TORQUE_SENSORS = 0.0, 1.0
# ... and state: the box setpoint the pair holds, moved by the estimated push
PS_INIT, PS_POS, PS_VEL, PS_YAW, PS_YAWRATE = 0, 1, 4, 7, 8
PS_PUSH = 9              # 4: the estimated push on the object (force (3), yaw moment), world
PS_VPREV = 13            # 3: the estimate's COM velocity last cycle
PS_ACC = 16              # 3: its acceleration, low-passed (m/s^2, world)
PS_MASS = 19             # 1: the object's mass the wrench setpoints carry (kg)
PS_SENSED = 20           # 1: the last push came from the torque sensors (1) or the impedance (0)
PS_TARED = 21            # 1: sensed cycles averaged into the bias so far
PS_BIAS = 22             # 4: the sensed push's bias (force (3), moment about the vertical), world
N_PAIR_STATE = 26
