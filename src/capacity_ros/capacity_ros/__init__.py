"""ROS 2 nodes: per-arm force capacity at 40 Hz and dual-arm load sharing."""
