# Parameters of the per-arm force polytope markers (capacity_ros polytope_markers), one per arm namespace:
#   ros2 run capacity_ros polytope_markers --ros-args -r __ns:=/left_arm --params-file config/polytope_markers.yaml
# Publishes /<arm>/force_polytope (visualization_msgs/MarkerArray: polytope mesh, force ellipsoid,
# vertical capacity arrow), drawn at the TCP. Every parameter is described by
# `capacity_ros/polytope_markers.py` (PARAMETERS); unset ones keep their defaults (torque limits: the URDF's).
# Keys: `/**` (every node given this file, in any namespace) and `/**/<arm>/<node>` (that arm in any
# cell: /left_arm/... and /cell_b/left_arm/... alike), so the file still applies under -r __ns:=/cell_b.
# The per-arm sections come first: rcl applies a node's matching sections in the order they first appear
# and a command line's -p rules join the `/**` one, so a -p given after the file (`-p base_frame:=...`)
# wins over the per-arm values too.
/**/left_arm/polytope_markers:
  ros__parameters:
    base_frame: left_panda_link0     # as in capacity.yaml: the markers' frame_id

/**/right_arm/polytope_markers:
  ros__parameters:
    base_frame: right_panda_link0

/**:
  ros__parameters:
    robot: panda
    tip_frame: panda_hand_tcp
    rate_hz: 10.0                    # display rate, off the 40 Hz capacity path
    scale: 0.002                     # m/N: 100 N is drawn 0.2 m long
    include_gravity: true            # residual polytope: the arm first holds itself
    method: vertex_search            # the paper's algorithm
