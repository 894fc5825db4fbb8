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
  # push - a box impedance to a setpoint, the push estimated from the joint torque sensors (below), an
  # admittance moving the setpoint. Off by default (the ideal operator positions the box); run_experiment
  # --operator person turns it on. Tuned with the 180 ms person on the default path (in-process, adaptive):
  # the sensed push is the person's whole push less the arms' own inertia (not their friction), so the
  # admittance needs more damping than with the impedance's estimate (which missed most of the push, ~80 %, to
  # friction and inertia): damping 45 N s/m went unstable (reflex), 60 carried the path (25 mm), 75 is kept
  # for margin (26-28 mm); a 3 kg virtual mass with the box's m a compensated was unstable at 45.
  follow:
    enabled: false
    stiffness: 4000.0                  # N/m, box impedance to the setpoint
    damping: 300.0                     # N s/m
    yaw_stiffness: 200.0               # Nm/rad
    yaw_damping: 20.0                  # Nm s/rad
    mass: [6.0, 6.0, 6.0]              # kg, the admittance's virtual mass per world axis
    admittance_damping: [75.0, 75.0, 75.0]   # N s/m: a steady 15 N push moves the box at 0.2 m/s
    yaw_inertia: 1.0                   # kg m^2
    yaw_admittance_damping: 3.0        # Nm s/rad: a 0.6 Nm couple turns it at 0.2 rad/s (yaw_turn 4.6 deg, 2.0
                                       # on the default path; 2: 3.7 / 2.6 deg; 10: 6.9 / 1.2 deg; 1: oscillates)
    handle: [0.10, 0.0, 0.0]           # m, object frame: where the person holds (a push there turns nothing)
    # the push: torque_sensors (the hands' wrenches on the box from the joint torque sensors tau_J and the
    # model, tau_J - g(q) through J^T's least squares, summed at the centre of mass, minus the wrench setpoints'
    # sum: the box's modelled weight) or impedance (what the box impedance resists; tuned with admittance
    # damping [20, 20, 30] and yaw 10: 38.8 mm / 3.43 deg on the default path, see README)
    push_estimate: torque_sensors
    box_inertia: true                  # torque_sensors: add the box's m a (m: the mass the setpoints lift)
    acceleration_filter: 0.02          # s, low pass of the estimate's acceleration
