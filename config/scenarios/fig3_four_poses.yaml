# Four object poses in 20 s, like Fig. 3 of the paper: at pose 1 the left arm, at pose 4 the
# right arm cannot carry half of the 12 kg (capacity < 58.9 N), while the pair can carry all of
# it everywhere on the path. The capacities printed when the scenario loads are computed with
# capacity_core at the joint configuration the arms settle in.
name: fig3_four_poses
description: >-
  The operator holds the box far to the right (left arm stretched, weak), brings it to the
  middle, to a low central pose close to the bases, then far to the left (right arm weak).
duration: 20.0
poses:
  pose1: {position: [0.45, -0.25, 0.22], rpy: [0.0, 0.0, 0.0]}
  pose2: {position: [0.45, 0.00, 0.35], rpy: [0.0, 0.0, 0.0]}
  pose3: {position: [0.35, 0.08, 0.22], rpy: [0.0, 0.0, 0.0]}
  pose4: {position: [0.42, 0.27, 0.28], rpy: [0.0, 0.0, 0.0]}
waypoints:
  - {t: 0.0, pose: pose1}
  - {t: 3.0, pose: pose1}
  - {t: 5.5, pose: pose2}
  - {t: 8.0, pose: pose2}
  - {t: 10.5, pose: pose3}
  - {t: 12.0, pose: pose3}
  - {t: 16.0, pose: pose4}
  - {t: 20.0, pose: pose4}
