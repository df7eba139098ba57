"""Animated GIF of a run: side (x-z) and front (y-z) views side by side, as Figs. 5.3-5.4.

    write_gif(rows, model, "gait.gif", fps=20, ticks_per_frame=5)

One frame every `ticks_per_frame` ticks, played at `fps`: the frame count is
ceil(N / ticks_per_frame) and with the defaults (0.01 s ticks) the GIF plays in real time,
duration x fps frames (playback speed = fps x ticks_per_frame x tick period). Each frame names
the phase and the time and draws the ground reaction force of every foot in contact as an
arrow from its centre of pressure (WEIGHT_ARROW_LENGTH: a force of one body weight m g is
drawn 0.5 m long). The side view follows O1.
Uses matplotlib's PillowWriter (Pillow is required).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from ..model.names import KEY_POINTS  # noqa: E402
from ..model.phases import PHASES  # noqa: E402
from .figures import segment_colour, skeleton  # noqa: E402

WEIGHT_ARROW_LENGTH = 0.5
"""Length [m] of an arrow for a force equal to the body weight m g."""


def frame_ticks(n_ticks: int, ticks_per_frame: int) -> np.ndarray:
    """Tick index of every frame: 0, k, 2k, ... (ceil(n / k) frames)."""
    return np.arange(0, n_ticks, int(ticks_per_frame))


def write_gif(rows, model, path, fps: int = 20, ticks_per_frame: int = 5, progress=None,
              dpi: int = 80, side_window: float = 0.9) -> Path:
    """Render the run to an animated GIF at `path`; progress(done, total) per frame."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.asarray(rows["t"], float)
    phase = np.asarray(rows["phase"]).astype(int)
    q = np.asarray(rows["q"], float)
    pts = np.asarray(rows["points"], float)
    ground = np.asarray(rows["ground"], float) if "ground" in rows else None
    ticks = frame_ticks(len(t), ticks_per_frame)
    p = model.params
    scale = WEIGHT_ARROW_LENGTH / (p.total_mass * p.gravity)
    o1 = KEY_POINTS.index("O1")

    fig, (ax_side, ax_front) = plt.subplots(1, 2, figsize=(9.6, 5.4),
                                            gridspec_kw={"width_ratios": [1.8, 1]})
    first = skeleton(model, int(phase[0]), q[0], pts[0])
    views = ((ax_side, 0), (ax_front, 1))
    lines = {}
    for ax, axis in views:
        for name in first:
            (lines[ax, name],) = ax.plot([], [], color=segment_colour(name), lw=2.0)
        ax.axhline(0.0, color="0.4", lw=1.2)
        ax.set_aspect("equal")
        ax.set_ylim(-0.1, p.height + 0.1)
        ax.set_ylabel("z [m]")
        ax.grid(alpha=0.25)
    ax_side.set_xlabel("x [m] (forward)")
    ax_front.set_xlabel("y [m] (walker's left on the right)")
    ax_front.set_xlim(-0.6, 0.6)
    g1_dots = {ax: ax.plot([], [], "ko", ms=4)[0] for ax, _ in views}
    arrows = {}
    for ax, axis in views:
        for side in ("left", "right"):
            arrows[ax, side] = ax.quiver([0.0], [0.0], [0.0], [0.0], angles="xy",
                                         scale_units="xy", scale=1.0, width=0.006,
                                         color=segment_colour(side), alpha=0.7)
    title = fig.suptitle("")
    ax_side.plot([], [], color=segment_colour("left"), label="left")
    ax_side.plot([], [], color=segment_colour("right"), label="right")
    ax_side.legend(loc="upper right", fontsize=8, title=f"GRF arrow: m g = {WEIGHT_ARROW_LENGTH} m",
                   title_fontsize=7)
    fig.tight_layout()

    def draw(i):
        k = int(ticks[i])
        seg = skeleton(model, int(phase[k]), q[k], pts[k])
        for ax, axis in views:
            for name, line in seg.items():
                lines[ax, name].set_data(line[:, axis], line[:, 2])
            g1 = pts[k, KEY_POINTS.index("G1")]
            g1_dots[ax].set_data([g1[axis]], [g1[2]])
            for f_i, side in enumerate(("left", "right")):
                arr = arrows[ax, side]
                if ground is not None and ground[k, f_i, 9] > 0:
                    cop, force = ground[k, f_i, 6:9], ground[k, f_i, 0:3]
                    arr.set_offsets([[cop[axis], cop[2]]])
                    arr.set_UVC([force[axis] * scale], [force[2] * scale])
                    arr.set_visible(True)
                else:
                    arr.set_visible(False)
        x0 = pts[k, o1, 0]
        ax_side.set_xlim(x0 - side_window, x0 + side_window)
        title.set_text(f"{PHASES[int(phase[k])]}    t = {t[k]:5.2f} s")
        return []

    anim = FuncAnimation(fig, draw, frames=len(ticks), blit=False)
    callback = (lambda i, n: progress(i + 1, n)) if progress is not None else None
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=dpi, progress_callback=callback)
    plt.close(fig)
    return path
