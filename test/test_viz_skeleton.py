"""The skeleton the visualizer draws is the core's kinematics: link lengths, feet, key points."""
import numpy as np
import pytest

from humanoid_gait.model.names import KEY_POINTS
from humanoid_gait.model.phases import HEEL_POINT, PHASES, TOE_POINT
from humanoid_gait.sim import build_stages, tick_once
from humanoid_gait.viz import skeleton as sk


@pytest.fixture(scope="module")
def postures(cfg):
    """(phase, q, key points) at the first tick of every phase of a short run, and a few more ticks."""
    st = build_stages(cfg)
    seen, extra = {}, []
    for n in range(400):
        phase, pts, _, _, _, T = tick_once(st)
        if phase not in seen:
            seen[phase] = (phase, st.plant.q.copy(), pts.copy())
        elif n % 17 == 0:
            extra.append((phase, st.plant.q.copy(), pts.copy()))
        if len(seen) == 4 and len(extra) >= 4:
            break
        st.plant.step(T)
    assert sorted(seen) == [0, 1, 2, 3], f"phases reached: {[PHASES[p] for p in seen]}"
    return st.model, list(seen.values()) + extra


def test_segment_lengths_equal_the_model(postures):
    model, cases = postures
    lengths = sk.segment_lengths(model)
    for phase, q, pts in cases:
        segments = sk.skeleton_segments(model, phase, q, pts)
        assert [name for name, _, _ in segments] == list(lengths)
        for name, start, end in segments:
            assert np.linalg.norm(np.asarray(end) - start) == pytest.approx(lengths[name], abs=1e-12), \
                (PHASES[phase], name)


def test_skeleton_key_points_equal_the_plant(postures):
    model, cases = postures
    for phase, q, pts in cases:
        s = sk.skeleton(model, phase, q, pts)
        for name in ("O1", "G1"):
            np.testing.assert_allclose(s.joints[name], pts[KEY_POINTS.index(name)], atol=1e-12)
        for side in sk.SIDES:
            np.testing.assert_allclose(s.joints[f"{side}_heel"], pts[KEY_POINTS.index(HEEL_POINT[side])], atol=1e-12)
            np.testing.assert_allclose(s.joints[f"{side}_toe"], pts[KEY_POINTS.index(TOE_POINT[side])], atol=1e-12)
        # the pelvis is centred on O1, a1 wide along the HAT's y axis
        np.testing.assert_allclose(0.5 * (s.joints["left_hip"] + s.joints["right_hip"]), s.joints["O1"], atol=1e-12)
        assert (s.joints["left_hip"] - s.joints["right_hip"])[1] > 0.0      # left is +y (REP-103)


def test_feet_are_triangles_heel_toe_ankle(postures):
    model, cases = postures
    p = model.params
    for phase, q, pts in cases:
        for side in sk.SIDES:
            tri = sk.foot_outline(model, phase, q, pts, side)
            assert tri.shape == (3, 3)
            heel, toe, ankle = tri
            np.testing.assert_allclose(heel, pts[KEY_POINTS.index(HEEL_POINT[side])], atol=1e-12)
            np.testing.assert_allclose(toe, pts[KEY_POINTS.index(TOE_POINT[side])], atol=1e-12)
            assert np.linalg.norm(ankle - heel) == pytest.approx(p.a_ankle, abs=1e-12)
            assert np.linalg.norm(toe - heel) == pytest.approx(p.d_foot, abs=1e-12)
            # right angle at the heel: the sole is perpendicular to the heel-ankle line
            assert np.dot(toe - heel, ankle - heel) == pytest.approx(0.0, abs=1e-12)


def test_welded_foot_is_flat_on_the_ground(postures):
    model, cases = postures
    for phase, q, pts in cases:
        side = "left" if phase in (0, 1) else "right"
        heel, toe, ankle = sk.foot_outline(model, phase, q, pts, side)
        assert abs(toe[2] - heel[2]) < 1e-9 and ankle[2] - heel[2] == pytest.approx(model.params.a_ankle)


def test_foot_outline_rejects_unknown_side(postures):
    model, cases = postures
    phase, q, pts = cases[0]
    with pytest.raises(ValueError):
        sk.foot_outline(model, phase, q, pts, "middle")


def test_ground_arrow_scale():
    start, end = sk.ground_arrow([0.1, 0.08, 0.0], [10.0, 0.0, 500.0])
    np.testing.assert_allclose(start, [0.1, 0.08, 0.0])
    np.testing.assert_allclose(end, [0.11, 0.08, 0.5])
