"""MCAP recording, reading and analysis of humanoid_gait runs (no rclpy import here)."""
