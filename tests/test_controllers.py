"""Controllers: speed law, greedy, the learned policy's plumbing and input transforms, hybrid
switching, infogain."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from blindsearch.control import CONTROLLER_NAMES, SpeedLaw, make_controller
from blindsearch.control.controllers import voxel_entropy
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
    assert set(CONTROLLER_NAMES) == {"gmr", "gmr-plain", "greedy", "hybrid", "infogain",
                                     "coastal"}
    with pytest.raises(BadInput):
        make_controller("nope", scene=SCENE)
    for name in ("gmr", "gmr-plain", "hybrid"):
        with pytest.raises(BadInput):
            make_controller(name, scene=SCENE)
    with pytest.raises(BadInput):
        make_controller("greedy", scene=SCENE, temperature=2.0)
    with pytest.raises(BadInput, match="reflex"):
        make_controller("greedy", scene=SCENE, reflexes=["nope"])
    with pytest.raises(BadInput):
        make_controller("greedy", scene=SCENE, reflexes="some")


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


def test_hybrid_auto_threshold_is_the_authors_belief_width_on_the_models_scale():
    from blindsearch.control.controllers import hybrid_threshold
    from blindsearch.models.chambrier import DEFAULT_U_BOUNDS

    lo, hi = DEFAULT_U_BOUNDS["H_upper"]
    # on the U map the authors' models get, the authors' own 0.062
    authors = _one_component_policy(np.array([1.0, 0.0, 0.0]), u_feature="H_upper",
                                    u_bounds=(lo, hi))
    assert hybrid_threshold(authors) == pytest.approx(0.062, abs=1e-12)
    # on another model's scale, the same raw U: -12.41 nats, a belief about 4 mm wide
    raw = lo + 0.062 * (hi - lo)
    assert raw == pytest.approx(-12.41, abs=0.01)
    sigma = np.exp((raw - 1.5 * np.log(2 * np.pi * np.e)) / 3)
    assert 0.0035 < sigma < 0.0045
    ours = _one_component_policy(np.array([1.0, 0.0, 0.0]), u_feature="H_upper",
                                 u_bounds=(-14.39, -0.65))
    assert hybrid_threshold(ours) == pytest.approx((raw + 14.39) / 13.74, abs=1e-9)
    c = make_controller("hybrid", model=ours, scene=SCENE, reflexes="none")
    assert c.threshold == pytest.approx(hybrid_threshold(ours))
    with pytest.raises(BadInput, match="threshold"):
        make_controller("hybrid", model=ours, scene=SCENE, threshold="high")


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
        assert c.u_scaled(s) == 0.0 and c.config()["u_floor"] == floor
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
