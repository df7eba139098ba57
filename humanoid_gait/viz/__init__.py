"""Visualisation of the walker: ROS-free geometry (`skeleton`), marker building (`markers`, message
types only) and the Foxglove layout generator (`layout`)."""
