# pair_controller: the gains of the pair's 1 kHz torque law (pair_controller.ControllerGains; contract in
# src/pair_controller/README.md). Read by pair_controller.load_gains; config/sim.yaml points here (the simulated
# robots run this controller). Units: m, rad, kg, N, Nm, s.
#
# Per-arm torque law: TCP impedance to the grasp on the object as the pair estimates it from both arms' joint
# states (forward kinematics, rigid grasps), so its error is half the arms' disagreement: these terms add well
# under 1 Nm and leave the weaker arm's margin (1 - G/F_max) f_max to the load share; the wrench setpoint as
# feed-forward J^T w; the pair's levelling; a null-space posture.
controller:
  kp: 1000.0
  dp: 30.0
  kr: 30.0
  dr: 1.0
  kn: [20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 5.0]    # Nm/rad: enough to move the redundancy through joint stiction
  dn: [4.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0]
  null_torque_max: 8.0
  # Nm per joint (one number: every joint): impedance, levelling and posture torques together are clipped to this
  # on each joint, so the feedback never uses more of a joint than the load-sharing law's torque_reserve
  # (config/load_sharing.yaml) leaves free and the law's published margins hold (run_experiment checks the two).
  # Measured unclipped on the default path at 12 kg: up to 1.04 Nm (shoulder), 1.14 Nm (wrist). Co-manipulation's
  # follow wrench (below) is commanded motion, outside it.
  feedback_torque_max: 1.5
  # N, N, N, Nm, Nm, Nm in the TCP's axes: the impedance + levelling wrench the feedback may add at the hand, per
  # axis (.inf: unbounded). auto: the box that fills the grasp's margin of its wrench set (the object description's
  # grasp.<type>.margin, which the load-sharing laws keep free): fixture 20 N / 1.5 Nm per axis (never reached on the
  # default path: the run is the same), the 140 N gripper at margin 0.3 [18.6, 37.2, 18.6, 0.65, 0.19, 0.65].
  # Unbounded by default, because the bound does not make a friction grasp's margin true and costs the levelling
  # (measured, 140 N, 12 kg, optimal: auto 1.24 peak grasp wrench ratio and 3.2 deg orientation error (fails > 3),
  # unbounded 1.21 and 0.4 deg): the hands also carry the arms' own inertia and joint friction as the box moves
  # them, which no feedback bound covers (README, "Grasps"). run_experiment refuses a box beyond the margin.
  feedback_wrench_max: [.inf, .inf, .inf, .inf, .inf, .inf]
  # Co-manipulation (pair_controller.FollowGains): the pair holds the box where it is and follows a
  # push - a box impedance to a setpoint, the push estimated from the joint torque sensors (below), an
  # admittance moving the setpoint. Off by default (the ideal operator positions the box); run_experiment
  # --operator person turns it on. Tuned with the 180 ms person (in-process, the default path adaptive and
  # yaw_turn optimal): the sensed push is the person's (0.3 N rms off on the default path), so what the person
  # feels is this admittance alone, and the delayed person needs its damping: 75 N s/m went unstable (reflex)
  # with 15 kg, 100 carried the path (24 mm), 110 is kept for margin (26 mm); a heavier virtual mass does not
  # help (25 kg at 75: unstable). Yaw: 1 Nm s/rad oscillates, 2.5 gives 2.4 deg on yaw_turn, 0.5 on the
  # default path.
  follow:
    enabled: false
    stiffness: 4000.0                  # N/m, box impedance to the setpoint
    damping: 300.0                     # N s/m
    yaw_stiffness: 200.0               # Nm/rad
    yaw_damping: 20.0                  # Nm s/rad
    mass: [15.0, 15.0, 15.0]           # kg, the admittance's virtual mass per world axis
    admittance_damping: [110.0, 110.0, 110.0]   # N s/m: a steady 11 N push moves the box at 0.1 m/s
    yaw_inertia: 0.3                   # kg m^2
    yaw_admittance_damping: 2.5        # Nm s/rad: a 0.5 Nm couple turns it at 0.2 rad/s
    handle: [0.10, 0.0, 0.0]           # m, object frame: where the person holds (a push there turns nothing)
    # the push: torque_sensors (each hand's wrench on the box from its joint torque sensors tau_J and the
    # model: tau_J - g(q) - the links' own M(q) qdd + C qd, through J^T's least squares; summed at the centre
    # of mass, minus the wrench setpoints' sum, the box's modelled weight, plus its m a) or impedance (what the
    # box impedance resists, tuned with mass 6, damping [20, 20, 30], yaw inertia 1,
    # yaw damping 10: 38.8 mm / 3.43 deg on the default path, 9.6 deg yaw on yaw_turn, see README)
    push_estimate: torque_sensors
    box_inertia: true                  # torque_sensors: add the box's m a (m: the mass the setpoints lift)
    arm_inertia: true                  # torque_sensors: subtract the links' inertial torque (qdd: finite difference)
    acceleration_filter: 0.02          # s, low pass of those accelerations (box and joints)
