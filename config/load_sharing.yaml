# Parameters of the load-sharing node (capacity_ros load_sharing_node). strategy, object_mass,
# constant_shares, safety_margin, max_share_rate and the optimal bounds can also be changed at run time
# (ros2 param set /load_sharing_node object_mass 12.5: what the arms are told to carry; a mass below the true one
# leaves the rest to the operator, and the arms lift and can drop it when it is far off — the change is ramped at
# object_mass_rate); the others are read-only.
load_sharing_node:
  ros__parameters:
    arms: [left_arm, right_arm]
    object_mass: 12.0        # kg, the paper's load
    object_mass_rate: 1.0    # kg/s: a changed object_mass is reached at most this fast
    gravity: 9.81            # m/s^2, as in the simulation
    strategy: adaptive       # adaptive (lambda_i = f_i,max / sum f_j,max) or constant
    constant_shares: [0.5, 0.5]
    capacity_timeout: 0.075  # s, 3 periods of the 40 Hz capacity stream
    safety_margin: 0.0
    max_share_rate: 0.0      # 1/s, 0: lambda follows the capacities at once
