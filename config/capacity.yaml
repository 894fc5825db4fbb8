# Parameters of the per-arm capacity nodes (capacity_ros capacity_node), one per arm namespace.
# Every parameter is described by `capacity_ros/capacity_node.py` (PARAMETERS); unset ones keep their
# defaults (torque limits: the URDF's 87,87,87,87,12,12,12 Nm). All are read-only at run time; a name the
# node does not have is named in a warning at start-up.
# Keys: `/**` (every node given this file, in any namespace) and `/**/<arm>/<node>` (that arm in any
# cell: /left_arm/... and /cell_b/left_arm/... alike), so the file still applies under -r __ns:=/cell_b.
# The per-arm sections come first: rcl applies a node's matching sections in the order they first appear
# and a command line's -p rules join the `/**` one, so a -p given after the file (`-p base_frame:=...`)
# wins over the per-arm values too.
/**/left_arm/capacity_node:
  ros__parameters:
    base_frame: left_panda_link0     # the simulation's prefixed base body; a real driver's base frame

/**/right_arm/capacity_node:
  ros__parameters:
    base_frame: right_panda_link0

/**:
  ros__parameters:
    robot: panda
    tip_frame: panda_hand_tcp
    direction: [0.0, 0.0, 1.0]       # up: the arm lifts the load
    rate_hz: 40.0                    # the paper's capacity update rate
    include_gravity: true            # residual capacity: the arm first holds itself
    include_dynamics: false          # slow motions: M qdd + C qd is small and velocity-noise sensitive
    joint_state_timeout: 0.1
