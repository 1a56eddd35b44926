"""TransFuser++-style baseline: camera + LiDAR bird's-eye grid -> transformer fusion -> 10 path checkpoints and
target-speed classes, driven by TF++'s controller (steering PID on the angle to the path, speed PID)."""
