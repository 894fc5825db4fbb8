# The default path (fig3_four_poses: the same four positions and times, 20 s) while the operator
# also turns the box about the vertical: +0.15 rad at pose 2, -0.15 rad at pose 3, +0.15 rad at
# pose 4 (0.3 rad = 17 deg between poses 2 and 3 in 2.5 s). The yaw-turning case: the
# yaw is the operator's (the pair holds only roll and pitch), so with the person it is carried
# by the pair's co-manipulation following the person's couple.
name: yaw_turn
description: >-
  As fig3_four_poses (far right, middle, low centre, far left), with the box's yaw going to
  +0.15 rad, -0.15 rad and +0.15 rad at poses 2, 3 and 4.
duration: 20.0
poses:
  pose1: {position: [0.45, -0.25, 0.22], rpy: [0.0, 0.0, 0.0]}
  pose2: {position: [0.45, 0.00, 0.35], rpy: [0.0, 0.0, 0.15]}
  pose3: {position: [0.35, 0.08, 0.22], rpy: [0.0, 0.0, -0.15]}
  pose4: {position: [0.42, 0.27, 0.28], rpy: [0.0, 0.0, 0.15]}
waypoints:
  - {t: 0.0, pose: pose1}
  - {t: 3.0, pose: pose1}
  - {t: 5.5, pose: pose2}
  - {t: 8.0, pose: pose2}
  - {t: 10.5, pose: pose3}
  - {t: 12.0, pose: pose3}
  - {t: 16.0, pose: pose4}
  - {t: 20.0, pose: pose4}
