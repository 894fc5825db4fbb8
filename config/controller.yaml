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
  # Co-manipulation (pair_controller.FollowGains): the pair holds the box where it is and follows a
  # push - a box impedance to a setpoint, the push estimated from what it resists, an admittance moving the
  # setpoint. Off by default (the ideal operator positions the box); run_experiment --operator person turns
  # it on. Tuned with the 180 ms person: admittance damping 12 N s/m (mass 4 kg) or a 6000 N/m box impedance
  # went unstable (reflexes); these are the lightest measured stable values.
  follow:
    enabled: false
    stiffness: 4000.0                  # N/m, box impedance to the setpoint
    damping: 300.0                     # N s/m
    yaw_stiffness: 200.0               # Nm/rad
    yaw_damping: 20.0                  # Nm s/rad
    mass: [6.0, 6.0, 6.0]              # kg, the admittance's virtual mass per world axis
    admittance_damping: [20.0, 20.0, 30.0]   # N s/m: a steady 10 N push moves the box at 0.5 m/s sideways
    yaw_inertia: 1.0                   # kg m^2
    yaw_admittance_damping: 10.0       # Nm s/rad: the person's 2 Nm couple turns it at 0.2 rad/s
    handle: [0.10, 0.0, 0.0]           # m, object frame: where the person holds (a push there turns nothing)
