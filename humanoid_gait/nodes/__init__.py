"""rclpy nodes of the humanoid_gait graph: one thin wrapper per core stage, plus the MCAP recorder.

Each module runs as its own process (`python -m humanoid_gait.nodes.<name>`); `humanoid_gait.bringup`
starts them all, or composes them in one process. The wiring is in `contract`.
"""
