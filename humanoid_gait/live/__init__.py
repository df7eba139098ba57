"""Live view of a run over the Foxglove WebSocket protocol (`foxglove_server`, `live_node`)."""
