"""An external controller node for the humanoid_gait graph (docs/external_node.md)."""
