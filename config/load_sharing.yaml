# Parameters of the load-sharing node (capacity_ros load_sharing_node). strategy, object_mass,
# constant_shares, safety_margin, max_share_rate and the optimal bounds can also be changed at run time
# (ros2 param set /load_sharing_node object_mass 12.5: what the arms are told to carry; a mass below the true one
# leaves the rest to the operator, and the arms lift and can drop it when it is far off — the change is ramped at
# object_mass_rate); the others are read-only.
# Key `/**`: the node reads it in any namespace (run_sim.sh's root one, or a cell's: -r __ns:=/cell_b, whose
# arms are then /cell_b/left_arm ...); `arms` are relative to the node's namespace.
/**:
  ros__parameters:
    arms: [left_arm, right_arm]
    autostart: true          # a lifecycle node: configured and activated at start-up (false: `ros2 lifecycle set`)
    object_mass: 12.0        # kg, the paper's load
    object_mass_rate: 1.0    # kg/s: a changed object_mass is reached at most this fast
    # mass_source: estimate (the node's default) - it weighs the object through the arms' joint torque sensors (the
    # joint states' efforts) while the pair holds it still, before its first split, and publishes
    # /object/mass_estimate; given - it splits object_mass. The simulated experiment says `given` here until its
    # default runs are re-measured with the braked weighing (which moves the brake release from 0.025 to 0.35 s);
    # run_experiment --estimate-mass weighs (the sim holds its brakes meanwhile).
    mass_source: given
    mass_estimate_duration: 0.25   # s of capacity stamps averaged
    mass_estimate_max_std: 0.5     # kg: a less certain estimate is not taken (the window slides on)
    mass_estimate_stillness: 0.05  # kg: the window's samples scatter by at most this (the brakes settle in ~0.1 s)
    gravity: 9.81            # m/s^2, as in the simulation
    strategy: adaptive       # adaptive (lambda_i = f_i,max / sum f_j,max) or constant
    constant_shares: [0.5, 0.5]
    capacity_timeout: 0.075  # s, 3 periods of the 40 Hz capacity stream
    safety_margin: 0.0
    max_share_rate: 0.0      # 1/s, 0: lambda follows the capacities at once
    torque_reserve: 1.5      # Nm per joint kept free for the arm controllers' own feedback (capacities leave it)
    # the grasp's margin (the fraction of its wrench set kept free for the controllers' feedback at the hand) is the
    # object description's, grasp.<type>.margin (config/object.yaml): the controllers' feedback_wrench_max: auto
    # reads the same number
    # The optimal LP's own bounds, on top of the grasp wrench set (the fixture transmits 200 N / 15 Nm): without
    # them the LP equalises the joints' margins with large squeezing forces and hand moments, up to the grasp's
    # limits, whose vertex switches then jerk the arms (a random path tripped joint 6 so). A choice of the law.
    hand_side_force_max: 40.0   # N, horizontal force of a hand
    hand_moment_max: 10.0       # Nm, per axis
