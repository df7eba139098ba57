"""Figures 5.1-5.18 (+ CoP) are written, non-trivial images; the stick figure has the model's
segment lengths and meets the recorded key points; the GIF has duration x fps frames."""
import io
import math

import numpy as np
import pytest
from PIL import Image

from humanoid_gait.analysis.animation import frame_ticks, write_gif
from humanoid_gait.analysis.figures import skeleton, write_figures
from humanoid_gait.analysis.progress import ProgressLine
from humanoid_gait.model.names import KEY_POINTS
from humanoid_gait.sim import Simulation


@pytest.fixture(scope="module")
def run(cfg):
    rec = Simulation(cfg).run(cycles=2)
    assert rec.status == "ok", rec.message
    return rec


@pytest.mark.slow
def test_all_figures_written_and_not_blank(run, model, tmp_path):
    calls = []
    paths = write_figures(run.rows, model, tmp_path, progress=lambda d, n: calls.append((d, n)))
    expected = {f"fig5_{n:02d}" for n in range(1, 19)} | {"fig_contact"}
    assert {name[:7] if name.startswith("fig5_") else name for name in paths} == expected
    assert calls[-1] == (len(paths), len(paths))
    for name, path in paths.items():
        assert path.stat().st_size > 20_000, name
        img = np.asarray(Image.open(path).convert("L"), float)
        assert img.shape[0] > 300 and img.shape[1] > 400, name
        ink = np.mean(img < 200)                    # share of non-background pixels
        assert 0.01 < ink < 0.6, (name, ink)
        assert img.std() > 10, name


@pytest.mark.parametrize("tick", [0, 25, 60, 130, 200])
def test_skeleton_lengths_and_key_points(run, model, tick):
    p = model.params
    ph, q, pts = int(run["phase"][tick]), run["q"][tick], run["points"][tick]
    seg = skeleton(model, ph, q, pts)
    length = lambda a: np.linalg.norm(a[1] - a[0])  # noqa: E731
    assert length(seg["pelvis"]) == pytest.approx(p.a1)
    for side, heel_name, toe_name in (("left", "A10", "O12"), ("right", "A11", "O13")):
        assert length(seg[f"{side}_thigh"]) == pytest.approx(p.a_thigh)
        assert length(seg[f"{side}_shank"]) == pytest.approx(p.a_shank)
        ankle, heel, toe, back = seg[f"{side}_foot"]
        np.testing.assert_allclose(back, ankle)
        assert np.linalg.norm(ankle - heel) == pytest.approx(p.a_ankle)
        assert np.linalg.norm(toe - heel) == pytest.approx(p.d_foot)
        np.testing.assert_allclose(heel, pts[KEY_POINTS.index(heel_name)], atol=1e-9)
        np.testing.assert_allclose(toe, pts[KEY_POINTS.index(toe_name)], atol=1e-9)
    np.testing.assert_allclose(seg["hat"][0], pts[KEY_POINTS.index("O1")], atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("fps,ticks_per_frame", [(20, 5), (10, 3)])
def test_gif_frame_count(run, model, tmp_path, fps, ticks_per_frame):
    rows = {k: v[:60] for k, v in run.rows.items()}      # 0.6 s keeps the test quick
    seen = []
    path = write_gif(rows, model, tmp_path / "gait.gif", fps=fps, ticks_per_frame=ticks_per_frame,
                     progress=lambda d, n: seen.append((d, n)), dpi=50)
    n_frames = math.ceil(60 / ticks_per_frame)
    assert len(frame_ticks(60, ticks_per_frame)) == n_frames
    with Image.open(path) as im:
        assert im.n_frames == n_frames
        assert im.info["duration"] == pytest.approx(1000 / fps, abs=1)
    assert seen[-1] == (n_frames, n_frames)
    if (fps, ticks_per_frame) == (20, 5):                # real time: duration x fps frames
        duration = 60 * (run["t"][1] - run["t"][0])
        assert n_frames == round(duration * fps)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_line_rewrites_one_line_on_a_terminal():
    buf = _Terminal()
    bar = ProgressLine("work", stream=buf, min_interval=0.0)
    for i in range(1, 5):
        bar(i, 4)
    text = buf.getvalue()
    assert text.count("\n") == 1 and text.count("\r") == 4 and "4/4" in text and "#" * 30 in text


def test_progress_into_a_pipe_is_plain_lines():
    buf = io.StringIO()                   # no terminal: a pipe or a log file
    bar = ProgressLine("work", stream=buf, min_interval=0.0)
    for i in range(1, 5):
        bar(i, 4)
    bar.close()
    assert "\r" not in buf.getvalue() and buf.getvalue().splitlines() == [buf.getvalue().strip()]
    assert "4/4" in buf.getvalue()
