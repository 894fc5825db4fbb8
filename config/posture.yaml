# Parameters of the per-arm posture nodes (capacity_ros posture_node), one per arm namespace: each arm
# uses its redundancy (the Panda's 7th joint) to raise its own vertical capacity and stay off its joint
# limits; the arm's controller follows /<arm>/posture_target with its null-space posture term.
# Every parameter is described by `capacity_ros/posture_node.py` (PARAMETERS); unset ones keep their defaults.
# Key `/**`: every node given this file, in any namespace (/left_arm and /cell_b/left_arm alike), so it still
# applies under -r __ns:=/cell_b/left_arm; a per-arm section would be `/**/left_arm/posture_node:`.
/**:
  ros__parameters:
    robot: panda
    tip_frame: panda_hand_tcp        # the hand must not move: the step is in this frame's null space
    direction: [0.0, 0.0, 1.0]       # raise the capacity upward (the arm lifts the load)
    trigger: timer                   # lockstep experiment: timer at rate_hz on sim time
    rate_hz: 10.0                    # posture updates (the self-motion is slow; the split runs at 40 Hz)
    gain: 0.01                       # rad per (N/rad): s = gain * d(objective)/ds
    max_step: 0.05                   # rad, |s| per update
    max_lead: 0.3                    # rad, the target's lead ahead of q (beats the joints' stiction)
    fd_step: 0.001                   # rad, central difference along the null vector
    limit_margin: 0.3                # rad, the joint-limit barrier rises within this of a limit
    limit_weight: 50.0               # N, the barrier at a limit
    limit_guard: 0.02                # rad, a target never enters this band before a limit
    line_search: 4
    tcp_correction: 2
    joint_state_timeout: 0.1
