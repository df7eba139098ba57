"""Analysis of a run from its per-tick signal arrays (Record.rows, or the same arrays read
from a bag): metrics (metrics.py), the thesis's Figures 5.1-5.18 (figures.py), an animated
GIF (animation.py). Nothing here imports rclpy."""
from .metrics import compute_metrics, write_metrics_json, write_ticks_csv  # noqa: F401
