"""Scene: the default map, loading, geometry queries and the sensation model.

Sensation is checked on points whose answer is known by construction (a corner, mid-edge,
mid-surface, a side face, far above, ...), with the exact value from the model's closed
form worked out by hand for each point, and by a property test that it is a valid
multinomial everywhere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from blindsearch.errors import BadInput
from blindsearch.scene import AIR, CORNER, EDGE, FEATURES, SURFACE, Scene

S = Scene.default()
TOP = 0.025
HX, HY = 0.25, 0.35


def sig(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def test_default_scene_is_the_original_experiment():
    assert FEATURES == ("corner", "edge", "surface", "air")
    np.testing.assert_allclose(S.table.lo, [-0.25, -0.35, -0.025])
    np.testing.assert_allclose(S.table.hi, [0.25, 0.35, 0.025])
    np.testing.assert_allclose(S.goal.lo, [0.15, 0.125, 0.025])
    np.testing.assert_allclose(S.goal.hi, [0.18, 0.185, 0.05])
    assert S.table_top == pytest.approx(0.025)
    assert [r.name for r in S.start_regions] == ["front", "left", "right", "above"]
    for r in S.start_regions:  # every start is in the air, feasible, not touching
        pts = r.sample(200, np.random.default_rng(0))
        assert r.contains(pts).all() and S.feasible(pts).all()
        assert (S.sensation(pts)[:, AIR] > 0.99).all()


def test_scene_round_trip_and_bad_files(tmp_path):
    assert Scene.from_dict(S.to_dict()) == S
    p = tmp_path / "s.toml"
    p.write_text("[table]\ncenter = [0, 0, 0]\nsize = [1, 1, -1]\n")
    with pytest.raises(BadInput, match="missing section"):
        Scene.load(p)
    p.write_text("name = [\n")
    with pytest.raises(BadInput, match="not valid TOML"):
        Scene.load(p)
    with pytest.raises(BadInput, match="no such scene file"):
        Scene.load(tmp_path / "nope.toml")
    with pytest.raises(BadInput, match="cannot read scene file"):
        Scene.load(tmp_path)  # a directory
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(BadInput):
        Scene.load(p)


# Contact is sig((cd - d) / cw) with d the distance to the box; b_a = sig((fr - s_a) / fw)
# with s_a the inward distance along axis a. cd = 1 cm, cw = 1 mm, fr = 5 mm, fw = 1 mm.
def expected(d: float, s: tuple[float, float, float]) -> np.ndarray:
    c = sig((0.01 - d) / 0.001)
    b = sorted((sig((0.005 - v) / 0.001) for v in s), reverse=True)
    return np.array([c * b[2], c * (b[1] - b[2]), c * (1 - b[1]), 1 - c])


KNOWN = [
    # name, point, expected feature, (distance to the table, inward distances)
    ("top corner", (HX, HY, TOP), CORNER, (0.0, (0.0, 0.0, 0.0))),
    ("top corner from above", (-HX, -HY, TOP + 0.004), CORNER, (0.004, (0.0, 0.0, -0.004))),
    ("mid top edge (x)", (HX, 0.0, TOP), EDGE, (0.0, (0.0, HY, 0.0))),
    ("mid top edge (y)", (0.0, -HY, TOP + 0.003), EDGE, (0.003, (HX, 0.0, -0.003))),
    ("mid surface", (0.0, 0.0, TOP + 0.003), SURFACE, (0.003, (HX, HY, -0.003))),
    ("surface off-centre", (-0.1, 0.2, TOP + 0.002), SURFACE, (0.002, (0.15, 0.15, -0.002))),
    ("side face", (HX + 0.004, 0.0, 0.0), SURFACE, (0.004, (-0.004, HY, TOP))),
    ("side face (y)", (0.1, -HY - 0.003, -0.01), SURFACE, (0.003, (0.15, -0.003, 0.015))),
    ("vertical edge", (HX + 0.003, HY + 0.003, 0.0), EDGE,
     (math.hypot(0.003, 0.003), (-0.003, -0.003, TOP))),
    ("bottom face", (0.0, 0.0, -TOP - 0.003), SURFACE, (0.003, (HX, HY, -0.003))),
    ("far above", (0.0, 0.0, 0.3), AIR, (0.3 - TOP, (HX, HY, TOP - 0.3))),
    ("far beside", (0.45, 0.0, 0.0), AIR, (0.2, (-0.2, HY, TOP))),
]


@pytest.mark.parametrize("name,point,feature,geom", KNOWN, ids=[k[0] for k in KNOWN])
def test_sensation_at_known_points(name, point, feature, geom):
    m = S.sensation(np.array([point]))[0]
    assert int(np.argmax(m)) == feature
    assert m[feature] > 0.9
    np.testing.assert_allclose(m, expected(*geom), atol=1e-12)


def test_sensation_is_flat_topped_inside_a_feature():
    # on the bare top surface, away from edges, the reading does not depend on position
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-0.2, 0.1, 500), rng.uniform(-0.3, 0.1, 500),
                           np.full(500, TOP + 0.002)])
    m = S.sensation(pts)
    assert (m[:, SURFACE] > 0.999).all()
    np.testing.assert_allclose(m, np.broadcast_to(m[0], m.shape), atol=1e-9)


def test_goal_block_and_geometry_queries():
    on_goal = np.array([[0.165, 0.155, 0.05 + 0.002]])
    assert S.goal_touched(on_goal).all()
    assert not S.goal_touched(np.array([[0.0, 0.0, TOP + 0.002]])).any()
    assert S.sensation(on_goal)[0, SURFACE] > 0.99  # the block's top is a surface too
    assert S.signed_distance(np.array([[0.0, 0.0, 0.0]]))[0] == pytest.approx(-TOP)
    assert S.signed_distance(np.array([[0.0, 0.0, 0.1]]))[0] == pytest.approx(0.1 - TOP)
    assert not S.feasible(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])).any()
    assert S.feasible(np.array([[0.0, 0.0, 0.1]])).all()
    with pytest.raises(BadInput, match="unknown start region"):
        S.start_region("behind")


def test_sensation_is_vectorised_consistently():
    rng = np.random.default_rng(2)
    pts = rng.uniform(S.workspace.lo, S.workspace.hi, size=(64, 3))
    batch = S.sensation(pts)
    one = np.array([S.sensation(p[None])[0] for p in pts])
    np.testing.assert_array_equal(batch, one)
    with pytest.raises(ValueError):
        S.sensation(np.zeros((3, 2)))


coords = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(pts=arrays(np.float64, st.tuples(st.integers(1, 40), st.just(3)), elements=coords),
       scale=st.sampled_from([1e-4, 1e-3, 1e-2, 1.0]))
def test_sensation_is_a_multinomial_everywhere(pts, scale):
    # points anywhere (near the table at several scales, inside it, far away)
    m = S.sensation(pts * scale)
    assert m.shape == (len(pts), 4)
    assert np.all(np.isfinite(m))
    assert np.all(m >= 0.0)
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(cd=st.floats(1e-3, 0.05), cw=st.floats(1e-4, 1e-2), fr=st.floats(1e-3, 0.05),
       fw=st.floats(1e-4, 1e-2),
       pts=arrays(np.float64, (16, 3), elements=st.floats(-0.6, 0.6)))
def test_multinomial_for_any_contact_parameters(cd, cw, fr, fw, pts):
    sc = S.with_params(contact_distance=cd, contact_width=cw, feature_radius=fr,
                       feature_width=fw)
    m = sc.sensation(pts)
    assert np.all(m >= 0.0) and np.all(np.isfinite(m))
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-12)


def test_scene_from_python_sequences_and_numbers_out_of_range():
    d = Scene.default().to_dict()
    d["start_regions"] = tuple(d["start_regions"])  # any sequence, as Python callers pass
    assert Scene.from_dict(d) == Scene.default()
    for key, value in (("feature_radius", 10**400), ("feature_radius", float("inf")),
                       ("contact_width", True), ("contact_width", "0.1")):
        d = Scene.default().to_dict()
        d["contact"][key] = value
        with pytest.raises(BadInput, match=f"'{key}' must be a positive number"):
            Scene.from_dict(d)
    for bad in ({"start_regions": 3}, {"contact": [1]}):
        with pytest.raises(BadInput):
            Scene.from_dict({**Scene.default().to_dict(), **bad})
    with pytest.raises(BadInput, match="must be 3 numbers"):
        d = Scene.default().to_dict()
        d["table"]["size"] = [10**400, 1, 1]
        Scene.from_dict(d)
