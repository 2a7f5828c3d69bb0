"""Controllers: speed law, greedy, the learned policy's plumbing, hybrid switching, infogain."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy.spatial.distance import jensenshannon

from blindsearch.control import CONTROLLER_NAMES, SpeedLaw, make_controller
from blindsearch.control.controllers import (
    jsd_likelihood,
    slide_points,
    voxel_entropy,
)
from blindsearch.control.kinematic import sweep
from blindsearch.errors import BadInput
from blindsearch.scene import Scene

SCENE = Scene.default()


@dataclass(frozen=True)
class FakeSummary:
    """Only the BeliefSummary fields the controllers read."""

    x_hat: np.ndarray
    U: float = 0.0
    H_upper: float = 0.0
    H_lower: float = 0.0
    sigma_max: float = 0.0
    weights: np.ndarray = field(default_factory=lambda: np.ones(1))
    means: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    covariances: np.ndarray = field(default_factory=lambda: 1e-6 * np.eye(3)[None])


def test_speed_law_closed_form():
    law = SpeedLaw(kp=0.5, beta_min=0.01, beta_max=0.05)
    g = np.zeros(3)
    assert law.speed(np.array([0.04, 0.0, 0.0]), g) == pytest.approx(0.02)
    assert law.speed(np.array([1.0, 0.0, 0.0]), g) == pytest.approx(0.05)
    assert law.speed(np.array([0.001, 0.0, 0.0]), g) == pytest.approx(0.01)
    with pytest.raises(ValueError):
        SpeedLaw(kp=1.0, beta_min=0.1, beta_max=0.05)


def test_greedy_points_at_goal_with_speed_law():
    c = make_controller("greedy", scene=SCENE, kp=0.4, beta_min=0.005, beta_max=0.08)
    c.reset(np.random.default_rng(0))
    x = np.array([-0.1, -0.2, 0.1])
    v = c.velocity(FakeSummary(x_hat=x), np.zeros(3))
    d = SCENE.goal_center - x
    np.testing.assert_allclose(v / np.linalg.norm(v), d / np.linalg.norm(d), atol=1e-12)
    assert np.linalg.norm(v) == pytest.approx(np.clip(0.4 * np.linalg.norm(d), 0.005, 0.08))


def test_factory_rejects_bad_names_and_missing_model():
    assert set(CONTROLLER_NAMES) == {"gmr", "gmr-plain", "greedy", "hybrid", "infogain"}
    with pytest.raises(BadInput):
        make_controller("nope", scene=SCENE)
    for name in ("gmr", "gmr-plain", "hybrid"):
        with pytest.raises(BadInput):
            make_controller(name, scene=SCENE)
    with pytest.raises(BadInput):
        make_controller("greedy", scene=SCENE, temperature=2.0)


def _one_component_policy(direction, u_feature="sigma_max", u_bounds=(0.0, 0.1)):
    from blindsearch.models import GaussianMixture, PolicyModel

    mean = np.concatenate([direction, [0.0, 0.0, 0.03, 0.5]])
    cov = np.diag([1e-3, 1e-3, 1e-3, 0.1, 0.1, 0.1, 0.2])
    gmm = GaussianMixture(np.ones(1), mean[None], cov[None])
    return PolicyModel(gmm, u_feature=u_feature, u_bounds=u_bounds)


def test_gmr_controllers_follow_a_one_component_policy():
    """One component: the conditional mean of the direction is the component's own, so
    gmr and gmr-plain must both command exactly that direction, at the speed law's speed."""
    d = np.array([0.6, -0.8, 0.0])
    model = _one_component_policy(d)
    for name in ("gmr", "gmr-plain"):
        c = make_controller(name, model=model, scene=SCENE)
        c.reset(np.random.default_rng(1))
        x = np.array([0.0, 0.0, 0.03])
        v = c.velocity(FakeSummary(x_hat=x, sigma_max=0.05), np.zeros(3))
        np.testing.assert_allclose(v / np.linalg.norm(v), d, atol=1e-9)
        assert np.linalg.norm(v) == pytest.approx(SpeedLaw().speed(x, SCENE.goal_center))
        assert c.last_weights is not None and len(c.last_weights) == 1


def test_hybrid_switches_on_the_models_scaled_u_and_back():
    d = np.array([-1.0, 0.0, 0.0])  # the policy says "go away from the goal" (+x)
    model = _one_component_policy(d, u_feature="sigma_max", u_bounds=(0.0, 0.1))
    c = make_controller("hybrid", model=model, scene=SCENE, threshold=0.062, hysteresis=0.05)
    c.reset(np.random.default_rng(2))
    x = np.array([0.0, 0.0, 0.03])
    to_goal = (SCENE.goal_center - x) / np.linalg.norm(SCENE.goal_center - x)
    # scaled U = 0.5: the policy acts
    v = c.velocity(FakeSummary(x_hat=x, sigma_max=0.05), np.zeros(3))
    np.testing.assert_allclose(v / np.linalg.norm(v), d, atol=1e-9)
    assert c.mode == "gmr"
    # scaled U = 0.05 < 0.062: greedy
    v = c.velocity(FakeSummary(x_hat=x, sigma_max=0.005), d)
    np.testing.assert_allclose(v / np.linalg.norm(v), to_goal, atol=1e-12)
    assert c.mode == "greedy" and c.n_switches == 1
    # 0.08 is inside the hysteresis band: stays greedy
    c.velocity(FakeSummary(x_hat=x, sigma_max=0.008), d)
    assert c.mode == "greedy"
    # 0.2 > 0.062 + 0.05: back to the policy (a false belief discovered)
    v = c.velocity(FakeSummary(x_hat=x, sigma_max=0.02), to_goal)
    np.testing.assert_allclose(v / np.linalg.norm(v), d, atol=1e-9)
    # two hand-overs, plus whatever strategy switch the policy itself made on re-entry
    assert c.mode == "gmr" and c.n_switches >= 2


def test_jsd_likelihood_matches_scipy():
    rng = np.random.default_rng(3)
    p = rng.dirichlet(np.ones(4), size=50)
    q = rng.dirichlet(np.ones(4), size=50)
    ref = 1.0 - np.array([jensenshannon(a, b, base=2) ** 2 for a, b in zip(p, q, strict=True)])
    np.testing.assert_allclose(jsd_likelihood(p, q, floor=0.0), ref, atol=1e-10)
    onehot = np.eye(4)
    assert jsd_likelihood(onehot[0], onehot[1], floor=1e-3) == pytest.approx(1e-3)


def test_voxel_entropy_closed_forms():
    v = 0.01
    pts = (np.arange(64)[:, None] * np.array([1.0, 0.0, 0.0]) + 0.5) * v  # one per voxel
    w = np.full(64, 1 / 64)
    assert voxel_entropy(pts, w, v) == pytest.approx(np.log(64) + 3 * np.log(v))
    # all weight in one voxel: the entropy of one voxel's volume
    w1 = np.zeros(64)
    w1[7] = 1.0
    assert voxel_entropy(pts, w1, v) == pytest.approx(3 * np.log(v))
    # batched rows
    out = voxel_entropy(pts, np.stack([w, w1]), v)
    np.testing.assert_allclose(out, [np.log(64) + 3 * np.log(v), 3 * np.log(v)])


def test_slide_points_agrees_with_the_probe_sweep():
    """The planner's vectorised one-contact slide and the probe's sweep give the same end
    point for single-contact moves onto the table top and against the goal block."""
    rng = np.random.default_rng(4)
    lo = np.array([b.lo for b in SCENE.boxes])
    hi = np.array([b.hi for b in SCENE.boxes])
    p = np.column_stack([rng.uniform(-0.2, 0.1, 200), rng.uniform(-0.3, 0.0, 200),
                         rng.uniform(0.03, 0.06, 200)])
    d = np.array([0.02, 0.01, -0.05])
    ends = slide_points(p, d, lo, hi)
    for i in range(len(p)):
        ref, _ = sweep(p[i], d, lo, hi)
        np.testing.assert_allclose(ends[i], ref, atol=1e-12)
    # closed form: everything started above the top and was pushed down through it
    hit = p[:, 2] + d[2] < SCENE.table_top
    np.testing.assert_allclose(ends[hit, 2], SCENE.table_top)
    np.testing.assert_allclose(ends[hit, :2], p[hit, :2] + d[:2])


def _infogain(**kw):
    c = make_controller("infogain", scene=SCENE, **kw)
    c.reset(np.random.default_rng(5))
    return c


def test_infogain_moves_down_when_only_touch_can_tell_hypotheses_apart():
    """Half the belief hovers 1.5 cm above the table, half 1.5 cm above the floor beside it:
    a horizontal move keeps both in the air (no information), a downward move makes one
    half touch the top (decisive). Without a distance cost the planner must go down."""
    rng = np.random.default_rng(6)
    top = SCENE.table_top
    a = np.column_stack([rng.uniform(-0.05, 0.05, 100), rng.uniform(-0.05, 0.05, 100),
                         np.full(100, top + 0.015)])
    b = a + np.array([0.0, 0.6, 0.0])  # beside the table (|y| > 0.35): nothing under it
    parts = np.vstack([a, b])
    w = np.full(len(parts), 1 / len(parts))
    c = _infogain(distance_cost=0.0, step=0.03, n_particles=200, n_hypotheses=20)
    x_hat = a.mean(axis=0)
    v = c.velocity(FakeSummary(x_hat=x_hat), np.zeros(3), belief=(parts, w))
    assert v[2] / np.linalg.norm(v) < -0.7
    # the scores agree: every purely horizontal candidate gains nothing
    assert np.max(np.abs(c.last_scores[:8])) < 0.01
    assert c.last_scores.max() > 0.5


def test_infogain_is_greedy_when_localised():
    """A belief concentrated in one voxel has nothing to gain: the distance cost decides, and
    the best candidate is the one pointing straight at the goal."""
    x = np.array([-0.1, -0.1, 0.1])
    parts = x + np.random.default_rng(7).normal(0.0, 1e-4, (150, 3))
    w = np.full(150, 1 / 150)
    c = _infogain()
    v = c.velocity(FakeSummary(x_hat=x), np.zeros(3), belief=(parts, w))
    to_goal = (SCENE.goal_center - x) / np.linalg.norm(SCENE.goal_center - x)
    np.testing.assert_allclose(v / np.linalg.norm(v), to_goal, atol=1e-12)


def test_infogain_holds_its_plan_until_the_replan_period():
    x = np.array([-0.1, -0.1, 0.1])
    parts = x + np.random.default_rng(8).normal(0.0, 1e-4, (150, 3))
    w = np.full(150, 1 / 150)
    c = _infogain(replan_period=0.25)
    v1 = c.velocity(FakeSummary(x_hat=x), np.zeros(3), belief=(parts, w))
    c.advance(0.1)
    far = np.array([0.2, -0.3, 0.1])  # x̂ jumped: a re-plan would point elsewhere
    v2 = c.velocity(FakeSummary(x_hat=far), np.zeros(3), belief=(parts + far - x, w))
    np.testing.assert_allclose(v2 / np.linalg.norm(v2), v1 / np.linalg.norm(v1))
    c.advance(0.2)
    v3 = c.velocity(FakeSummary(x_hat=far), np.zeros(3), belief=(parts + far - x, w))
    to_goal = (SCENE.goal_center - far) / np.linalg.norm(SCENE.goal_center - far)
    np.testing.assert_allclose(v3 / np.linalg.norm(v3), to_goal, atol=1e-12)


def test_infogain_two_plies_runs_and_samples_the_gmm_without_particles():
    c = _infogain(plies=2, n_particles=40, n_hypotheses=3, n_azimuth=4)
    x = np.array([0.0, 0.0, 0.08])
    s = FakeSummary(x_hat=x, weights=np.ones(1), means=x[None],
                    covariances=(0.02 ** 2) * np.eye(3)[None])
    v = c.velocity(s, np.zeros(3))
    assert np.all(np.isfinite(v)) and np.linalg.norm(v) > 0


def test_gmr_falls_back_to_the_goal_when_the_arm_is_held_back():
    """A policy that always says -x drives the point probe into the workspace wall (a limit
    no sensation reports). After ``blocked_after`` seconds held there the controller goes
    straight for the goal for ``blocked_hold`` seconds, then hands back to the policy."""
    from blindsearch.control import run_episode

    model = _one_component_policy(np.array([-1.0, 0.0, 0.0]))
    c = make_controller("gmr", model=model, scene=SCENE, blocked_after=0.5, blocked_hold=1.0)
    wall = SCENE.workspace.lo[0]
    start = [wall + 0.02, 0.0, 0.15]
    r = run_episode(c, SCENE, start, np.random.default_rng(0), init="perfect",
                    n_particles=50, time_budget=3.0, belief_every=1)
    tr = r.trajectory
    mode = tr["mode"].to_numpy()
    first = int(np.flatnonzero(mode == "blocked")[0])
    # 2 cm at 5 cm/s is 0.4 s of travel, then 0.5 s held at the wall
    t_wall = float(tr["t"].iloc[int(np.flatnonzero(tr["x"].to_numpy() <= wall + 1e-9)[0])])
    assert tr["t"].iloc[first] == pytest.approx(t_wall + 0.5, abs=0.03)
    held = tr.iloc[first:first + 95]  # the 1 s hold (minus the loop's one-period lag)
    assert (held["mode"] == "blocked").all()
    v = held[["vx", "vy", "vz"]].to_numpy()
    # towards the goal's footprint on the table's top (fallback_on_top, the default)
    target = np.r_[SCENE.goal_center[:2], SCENE.table_top]
    np.testing.assert_allclose(c.fallback_target, target)
    c1 = make_controller("gmr", model=model, scene=SCENE, fallback_on_top=False)
    np.testing.assert_allclose(c1.fallback_target, SCENE.goal_center)
    assert c1.config()["fallback_on_top"] is False
    to_goal = target - held[["bx", "by", "bz"]].to_numpy()
    cos = np.sum(v * to_goal, axis=1) / np.linalg.norm(v, axis=1) / np.linalg.norm(
        to_goal, axis=1)
    assert np.all(cos > 0.999)
    # handed back: the policy's -x again, into the wall again
    assert (tr["mode"].iloc[first + 110:first + 130] == "gmr").all()
    assert r.summary["n_blocked"] >= 1
    # disabled: never blocked
    c0 = make_controller("gmr", model=model, scene=SCENE, blocked_after=0.0)
    r0 = run_episode(c0, SCENE, start, np.random.default_rng(0), init="perfect",
                     n_particles=50, time_budget=2.0, belief_every=1)
    assert (r0.trajectory["mode"] == "gmr").all() and r0.summary["n_blocked"] == 0


def test_frame_offset_shifts_where_the_model_is_conditioned():
    """Two components, "+x on the top" (z = 0.03) and "down in the air" (z = 0.06): the
    offset moves x̂ before conditioning, so the same believed position reads as the other
    component's place."""
    from blindsearch.models import GaussianMixture, PolicyModel

    means = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.03, 0.5],
                      [0.0, 0.0, -1.0, 0.0, 0.0, 0.06, 0.5]])
    cov = np.diag([1e-3, 1e-3, 1e-3, 0.1, 0.1, 1e-5, 0.2])
    model = PolicyModel(GaussianMixture(np.full(2, 0.5), means, np.stack([cov, cov])),
                        u_feature="sigma_max", u_bounds=(0.0, 0.1))
    s = FakeSummary(x_hat=np.array([0.0, 0.0, 0.03]), sigma_max=0.05)
    for offset, want in (((0.0, 0.0, 0.0), [1.0, 0.0, 0.0]), ((0.0, 0.0, 0.03), [0, 0, -1.0])):
        c = make_controller("gmr-plain", model=model, scene=SCENE, frame_offset=offset)
        c.reset(np.random.default_rng(0))
        v = c.velocity(s, np.zeros(3))
        np.testing.assert_allclose(v / np.linalg.norm(v), want, atol=1e-4)
        assert c.config()["frame_offset"] == list(offset)


def test_pressed_sideways_predicate():
    from blindsearch.control.loop import pressed_sideways

    v = np.array([0.05, 0.0, 0.0])
    assert pressed_sideways(v, 0.001, 5.0)  # pushing +x into a side face, not moving
    assert not pressed_sideways(v, 0.04, 5.0)  # sliding: moving
    assert not pressed_sideways(v, 0.001, 0.0)  # no contact: the reach (notify_blocked)
    assert not pressed_sideways(np.array([0.01, 0.0, -0.05]), 0.001, 5.0)  # pressing down
    assert not pressed_sideways(np.zeros(3), 0.0, 5.0)  # not commanded


def test_gmr_lifts_when_pushed_against_a_side_face_then_hands_back():
    """The policy says +x; the tip is hooked under the table's top edge. After
    ``lift_after`` seconds pressed, the controller goes straight up for ``lift_hold``
    seconds, then follows the policy again; disabled, it never lifts."""
    d = np.array([1.0, 0.0, 0.0])
    model = _one_component_policy(d)
    c = make_controller("gmr", model=model, scene=SCENE, lift_after=0.5, lift_hold=1.0)
    c.reset(np.random.default_rng(0))
    s = FakeSummary(x_hat=np.array([-0.255, 0.34, 0.022]), sigma_max=0.05)
    dirs = []
    for k in range(300):  # 100 Hz, 3 s, pressed the whole time it is not lifting
        c.advance(0.01)
        c.notify_pressed(0.01 * (k + 1) if c.mode != "lift" else 0.0)
        v = c.velocity(s, np.zeros(3))
        dirs.append((c.mode, v / np.linalg.norm(v)))
    modes = np.array([m for m, _ in dirs])
    first = int(np.flatnonzero(modes == "lift")[0])
    assert 45 <= first <= 55  # 0.5 s
    lifted = [u for m, u in dirs if m == "lift"]
    assert len(lifted) >= 95 and all(np.allclose(u, [0, 0, 1]) for u in lifted)
    after = first + len(lifted[:100])
    assert modes[after] == "gmr" and np.allclose(dirs[after][1], d, atol=1e-9)
    assert c.n_lifts >= 1
    c0 = make_controller("gmr", model=model, scene=SCENE, lift_after=0.0)
    c0.reset(np.random.default_rng(0))
    c0.notify_pressed(10.0)
    c0.velocity(s, np.zeros(3))
    assert c0.mode == "gmr" and c0.n_lifts == 0


def test_against_wall_predicate():
    from blindsearch.control.loop import against_wall

    np.testing.assert_allclose(against_wall([-4.0, 0.0, 1.0]), [-1.0, 0.0, 0.0])  # near face
    np.testing.assert_allclose(against_wall([3.0, 4.0, 0.0]), [0.6, 0.8, 0.0])
    assert against_wall([0.3, 0.0, 1.0]) is None  # the top: normal + friction 0.3
    assert against_wall([1.0, 0.0, 0.6]) is None  # 31 degrees above horizontal: not a wall
    assert against_wall([0.2, 0.0, 0.0]) is None  # below min_force: a graze
    assert against_wall(None) is None and against_wall(np.zeros(3)) is None


def test_gmr_lifts_up_and_over_when_against_a_side_face_then_hands_back():
    """Against the near side face (outward normal -x) for ``wall_after`` seconds, the
    controller lifts for ``lift_hold`` seconds up and towards the face (+x, over the rim),
    whatever the policy says, then follows the policy again; disabled, it never does."""
    d = np.array([0.0, 1.0, 0.0])  # the policy slides along the face
    model = _one_component_policy(d)
    normal = np.array([-1.0, 0.0, 0.0])
    c = make_controller("gmr", model=model, scene=SCENE, wall_after=0.5, lift_hold=1.0,
                        over_rim=0.5)
    c.reset(np.random.default_rng(0))
    s = FakeSummary(x_hat=np.array([-0.255, 0.30, 0.022]), sigma_max=0.05)
    dirs = []
    for k in range(300):
        c.advance(0.01)
        c.notify_wall(0.01 * (k + 1) if c.mode != "lift" else 0.0,
                      normal if c.mode != "lift" else None)
        v = c.velocity(s, np.zeros(3))
        dirs.append((c.mode, v / np.linalg.norm(v)))
    modes = np.array([m for m, _ in dirs])
    first = int(np.flatnonzero(modes == "lift")[0])
    assert 45 <= first <= 55  # 0.5 s
    lifted = [u for m, u in dirs[first:first + 100] if m == "lift"]
    want = np.array([0.5, 0.0, 1.0]) / np.sqrt(1.25)
    assert len(lifted) >= 95 and all(np.allclose(u, want) for u in lifted)
    assert modes[first + 100] == "gmr" and np.allclose(dirs[first + 100][1], d, atol=1e-9)
    assert c.n_wall_lifts >= 1 and c.n_lifts == c.n_wall_lifts
    assert c.config()["wall_after"] == 0.5
    # Touching a wall but not for long enough, or disabled: the policy.
    for kw, secs in (({"wall_after": 0.5}, 0.3), ({"wall_after": 0.0}, 10.0)):
        c0 = make_controller("gmr", model=model, scene=SCENE, **kw)
        c0.reset(np.random.default_rng(0))
        c0.notify_wall(secs, normal)
        v = c0.velocity(s, np.zeros(3))
        assert c0.mode == "gmr" and c0.n_lifts == 0 and np.allclose(v / np.linalg.norm(v), d)
    with pytest.raises(ValueError):
        make_controller("gmr", model=model, scene=SCENE, wall_after=-1.0)


def test_gmr_goes_down_after_feeling_nothing_for_air_after_seconds_over_the_table():
    """The policy says up; nothing felt for ``air_after`` seconds with x̂ over the table:
    straight down until something is felt, counted once per descent; not with x̂ beside
    the table, nor below its top, nor when disabled."""
    d = np.array([0.0, 0.0, 1.0])
    model = _one_component_policy(d)
    c = make_controller("gmr", model=model, scene=SCENE, air_after=5.0)
    c.reset(np.random.default_rng(0))
    over = FakeSummary(x_hat=np.array([-0.2, -0.05, 0.05]), sigma_max=0.05)
    modes = []
    for k in range(800):  # 8 s in the air, then a touch at 6 s and air again
        c.advance(0.01)
        c.notify_air(0.01 * (k + 1) if k < 600 else 0.01 * (k - 600))
        v = c.velocity(over, np.zeros(3))
        modes.append(c.mode)
        if c.mode == "descend":
            np.testing.assert_allclose(v / np.linalg.norm(v), [0.0, 0.0, -1.0])
        else:
            np.testing.assert_allclose(v / np.linalg.norm(v), d, atol=1e-9)
    modes = np.array(modes)
    assert np.all(modes[:499] == "gmr") and np.all(modes[499:600] == "descend")
    assert np.all(modes[600:] == "gmr")  # touched: back to the policy (and 2 s of air < 5)
    assert c.n_descents == 1 and c.config()["air_after"] == 5.0
    beside = FakeSummary(x_hat=np.array([-0.30, 0.0, 0.05]), sigma_max=0.05)
    below = FakeSummary(x_hat=np.array([-0.2, 0.0, 0.02]), sigma_max=0.05)
    for s, kw in ((beside, {}), (below, {}), (over, {"air_after": 0.0})):
        c0 = make_controller("gmr", model=model, scene=SCENE, return_below=None, **kw)
        c0.reset(np.random.default_rng(0))
        c0.notify_air(60.0)
        c0.velocity(s, np.zeros(3))
        assert c0.mode == "gmr" and c0.n_descents == 0


def test_gmr_heads_back_to_the_table_when_believed_beside_it_below_the_top():
    """x̂ beside the table and below its top: the policy (here: straight down) would take
    the tip to the floor; the controller heads for the goal instead. Over the table, or
    beside it but at the top's height, the policy is followed."""
    down = np.array([0.0, 0.0, -1.0])
    model = _one_component_policy(down)
    c = make_controller("gmr", model=model, scene=SCENE)
    c.reset(np.random.default_rng(0))
    top = SCENE.table_top
    beside_low = np.array([0.02, SCENE.table.lo[1] - 0.05, top - 0.03])
    v = c.velocity(FakeSummary(x_hat=beside_low, sigma_max=0.05), np.zeros(3))
    want = SCENE.goal_center - beside_low  # the block's centre: over the rim
    np.testing.assert_allclose(v / np.linalg.norm(v), want / np.linalg.norm(want), atol=1e-9)
    assert c.mode == "return" and c.n_returns == 1
    for x in (np.array([0.0, 0.0, top - 0.03]),  # over the footprint (under the table)
              np.array([0.02, SCENE.table.lo[1] - 0.05, top + 0.01])):  # beside, high
        v = c.velocity(FakeSummary(x_hat=x, sigma_max=0.05), np.zeros(3))
        np.testing.assert_allclose(v / np.linalg.norm(v), down, atol=1e-9)
        assert c.mode == "gmr"
    off = make_controller("gmr", model=model, scene=SCENE, return_below=None)
    off.reset(np.random.default_rng(0))
    v = off.velocity(FakeSummary(x_hat=beside_low, sigma_max=0.05), np.zeros(3))
    np.testing.assert_allclose(v / np.linalg.norm(v), down, atol=1e-9)


def test_return_guard_margin_and_hysteresis():
    """It starts 1 cm beyond the footprint (a tip touching the side face is not beside the
    table) and holds until x̂ is back over the footprint or above the top, so a belief
    wandering along a threshold does not switch it on and off."""
    down = np.array([0.0, 0.0, -1.0])
    c = make_controller("gmr", model=_one_component_policy(down), scene=SCENE)
    c.reset(np.random.default_rng(0))
    top, lo_y = SCENE.table_top, SCENE.table.lo[1]

    def mode_at(y_out, z):
        c.velocity(FakeSummary(x_hat=np.array([0.02, lo_y - y_out, z]), sigma_max=0.05),
                   np.zeros(3))
        return c.mode

    assert mode_at(0.007, top - 0.03) == "gmr"  # touching the side face: not beside it
    assert mode_at(0.015, top - 0.005) == "gmr"  # beside, but not yet 1 cm below the top
    assert mode_at(0.015, top - 0.03) == "return"
    # Back within the trigger's thresholds, still beside and below the top: holds.
    assert mode_at(0.005, top - 0.005) == "return"
    assert mode_at(-0.01, top - 0.005) == "gmr"  # over the footprint: released
    assert c.n_returns == 1
    assert mode_at(0.015, top - 0.03) == "return"
    assert mode_at(0.015, top + 0.002) == "gmr"  # above the top: released
    assert c.n_returns == 2
    with pytest.raises(ValueError, match="return_margin"):
        make_controller("gmr", model=_one_component_policy(down), scene=SCENE,
                        return_margin=-0.01)


def test_u_floor_conditions_the_policy_above_the_robots_u_only():
    """Two components that differ only in U and direction: a localised robot (scaled U 0)
    gets the low-U component's direction; with ``u_floor`` 0.6 the policy is conditioned
    at U = 0.6 and follows the other. The logged (scaled) U does not change."""
    from blindsearch.models import GaussianMixture, PolicyModel

    d_lo, d_hi = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    means = np.array([np.concatenate([d_lo, [0.0, 0.0, 0.03, 0.1]]),
                      np.concatenate([d_hi, [0.0, 0.0, 0.03, 0.6]])])
    cov = np.diag([1e-3, 1e-3, 1e-3, 0.1, 0.1, 0.1, 0.01])
    model = PolicyModel(GaussianMixture(np.array([0.5, 0.5]), means, np.stack([cov, cov])),
                        u_feature="sigma_max", u_bounds=(0.0, 0.1))
    s = FakeSummary(x_hat=np.array([0.0, 0.0, 0.03]), sigma_max=0.0)  # scaled U 0
    for floor, want in ((None, d_lo), (0.6, d_hi)):
        c = make_controller("gmr-plain", model=model, scene=SCENE, u_floor=floor)
        c.reset(np.random.default_rng(0))
        v = c.velocity(s, np.zeros(3))
        np.testing.assert_allclose(v / np.linalg.norm(v), want, atol=1e-4)
        assert c.scaled_u(s) == 0.0 and c.config()["u_floor"] == floor
    # "auto" (the default) takes the model's recorded floor; a model without one: none.
    for recorded, want in ((0.6, d_hi), (None, d_lo)):
        model.u_floor = recorded
        for kw in ({}, {"u_floor": "auto"}):
            c = make_controller("gmr-plain", model=model, scene=SCENE, **kw)
            c.reset(np.random.default_rng(0))
            v = c.velocity(s, np.zeros(3))
            np.testing.assert_allclose(v / np.linalg.norm(v), want, atol=1e-4)
            assert c.config()["u_floor"] == recorded
    with pytest.raises(ValueError, match="u_floor"):
        make_controller("gmr", model=model, scene=SCENE, u_floor=1.5)
    with pytest.raises(ValueError, match="u_floor"):
        make_controller("gmr", model=model, scene=SCENE, u_floor="max")
