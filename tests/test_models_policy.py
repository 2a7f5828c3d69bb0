"""GMR controllers: direction consistency where it matters, switching, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blindsearch.models import (
    DirectionConsistentGMR,
    GaussianMixture,
    PlainGMR,
    PolicyModel,
    SampledGMR,
)

BASE_COV = np.diag([0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01])


def model_from(components: list[tuple[float, list[float]]], cov: np.ndarray = BASE_COV,
               u_bounds=(0.0, 1.0)) -> PolicyModel:
    w = np.array([c[0] for c in components])
    mu = np.array([c[1] for c in components], dtype=float)
    return PolicyModel(GaussianMixture(w, mu, np.array([cov] * len(components))),
                       u_bounds=u_bounds)


def opposite_modes() -> PolicyModel:
    # Same belief region, opposite strategies (+x and -x), equal weight.
    return model_from([(0.5, [1, 0, 0, 0, 0, 0.025, 0.5]), (0.5, [-1, 0, 0, 0, 0, 0.025, 0.5])])


def test_plain_gmr_averages_opposite_modes_to_zero():
    m = opposite_modes()
    p = PlainGMR(m)
    rng = np.random.default_rng(0)
    xs = rng.normal(scale=0.05, size=(200, 3)) + [0, 0, 0.025]
    e = p.expectation(xs, np.full(200, 0.5))
    assert np.abs(e).max() < 1e-12
    p.direction(xs[0], 0.5, np.array([1.0, 0, 0]))
    assert p.last_magnitude < 1e-12


def test_direction_consistent_keeps_its_heading_and_never_flips():
    m = opposite_modes()
    for seed in range(5):
        rng = np.random.default_rng(seed)
        pol = DirectionConsistentGMR(m, rng=np.random.default_rng(100 + seed))
        first = pol.direction(np.array([0, 0, 0.025]), 0.5, None)  # sampled strategy
        assert abs(abs(first[0]) - 1) < 1e-6
        x = np.array([0.0, 0.0, 0.025])
        heading = first
        for _ in range(1000):
            x = x + rng.normal(scale=0.01, size=3)  # the belief wanders about
            u = rng.uniform(0.2, 0.8)
            d = pol.direction(x, u, heading)
            assert np.sign(d[0]) == np.sign(first[0]) and abs(d[0]) > 0.95
            assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
            heading = d
        assert pol.n_switches == 0


def test_sampling_from_the_conditional_flips_between_opposite_modes():
    # The paper's reason not to sample: with equal opposite modes it dithers.
    pol = SampledGMR(opposite_modes(), rng=np.random.default_rng(1))
    signs = [np.sign(pol.direction(np.array([0, 0, 0.025]), 0.5)[0]) for _ in range(400)]
    assert pol.n_switches > 100
    assert 0.35 < np.mean(np.array(signs) > 0) < 0.65


def test_first_step_samples_a_strategy_by_conditional_weight():
    # Weights 0.8 / 0.2: over many fresh starts the first choice follows them.
    m = model_from([(0.8, [1, 0, 0, 0, 0, 0, 0.5]), (0.2, [0, 1, 0, 0, 0, 0, 0.5])])
    pol = DirectionConsistentGMR(m, rng=np.random.default_rng(2))
    picks = []
    for _ in range(2000):
        pol.reset()
        picks.append(pol.direction(np.zeros(3), 0.5)[0] > 0.9)
    assert np.mean(picks) == pytest.approx(0.8, abs=0.03)


def three_modes() -> PolicyModel:
    # Mode A (+x) lives at bx = -0.2 only; modes B (-x) and C (+y) at bx = +0.2.
    cov = np.diag([0.01, 0.01, 0.01, 0.003, 0.05, 0.05, 0.5])
    return model_from([(0.4, [1, 0, 0, -0.2, 0, 0, 0.5]),
                       (0.3, [-1, 0, 0, 0.2, 0, 0, 0.5]),
                       (0.3, [0, 1, 0, 0.2, 0, 0, 0.5])], cov=cov)


def run_jump(pol: DirectionConsistentGMR, n: int = 10) -> tuple[list, list]:
    # The belief jumps from A's region to B/C's (as when a corner collapses it).
    outs, conds = [], []
    heading = np.array([1.0, 0, 0])
    for bx in [-0.2] * n + [0.2] * n:
        d = pol.direction(np.array([bx, 0, 0]), 0.5, heading)
        outs.append(d)
        conds.append(pol.last_conditional_weights.copy())
        heading = d
    return outs, conds


def test_a_vanishing_mode_triggers_a_switch_to_a_present_mode():
    chosen = []
    for seed in range(16):
        pol = DirectionConsistentGMR(three_modes(), rng=np.random.default_rng(seed))
        outs, conds = run_jump(pol)
        assert all(o[0] > 0.99 for o in outs[:10])  # following A before the jump
        assert conds[10][0] < 1e-6  # A is gone after it
        assert pol.n_switches == 1
        # Right after the switch the output follows the sampled mode (within the
        # exp(-pi/2) ~ 1/4.8 pull of the orthogonal one: atan(0.21) = 11.8 degrees).
        d = outs[10]
        ang_b = np.degrees(np.arccos(np.clip(d @ [-1, 0, 0], -1, 1)))
        ang_c = np.degrees(np.arccos(np.clip(d @ [0, 1, 0], -1, 1)))
        if ang_b < 12.0:
            chosen.append("B")
        elif ang_c < 12.0:
            chosen.append("C")
        else:
            pytest.fail(f"output {d} follows neither present mode")
    assert set(chosen) == {"B", "C"}  # chosen at random, by weight


def test_without_the_switch_rule_the_output_blends_instead():
    # Control for the test above: with switching off, the heading factor alone
    # gives a blend of B and C (what the switch rule is there to avoid).
    pol = DirectionConsistentGMR(three_modes(), rng=np.random.default_rng(0),
                                 min_agree_weight=0.0, collapse_ratio=0.0)
    outs, _ = run_jump(pol)
    assert pol.n_switches == 0
    assert max(abs(outs[10][0]), abs(outs[10][1])) < 0.99


def test_a_gradually_fading_mode_turns_smoothly_towards_the_nearest_present_mode():
    # Eq. 9-10 without a switch: the heading rotates step by step towards the 90-degree
    # mode C rather than reversing onto B (then drifts towards the B/C bisector, see
    # test_two_orthogonal_modes_and_the_temperature), and no random switch is needed.
    pol = DirectionConsistentGMR(three_modes(), rng=np.random.default_rng(0))
    heading = np.array([1.0, 0, 0])
    turn = []
    for bx in np.linspace(-0.2, 0.2, 200):
        d = pol.direction(np.array([bx, 0, 0]), 0.5, heading)
        turn.append(np.degrees(np.arccos(np.clip(d @ heading, -1, 1))))
        heading = d
    assert heading[1] > 0.7 and heading[1] > -heading[0] and pol.n_switches == 0
    assert max(turn) < 45.0  # no step flips


@pytest.mark.parametrize(("tau", "final_deg"), [(1.0, 45.0), (0.5, 2.5)])
def test_two_orthogonal_modes_and_the_temperature(tau, final_deg):
    # A finding, kept as a test: with the paper's tau = 1 and two equal orthogonal modes,
    # the fixed point of eq. 9-10 fed its own output is the bisector (tan t = e^(2t - pi/2)
    # touches at t = pi/4), reached slowly; tau = 0.5 holds the followed mode within a few
    # degrees (tan t = e^((2t - pi/2) / tau): t = 0.0447 rad).
    m = model_from([(0.5, [1, 0, 0, 0, 0, 0, 0.5]), (0.5, [0, 1, 0, 0, 0, 0, 0.5])])
    pol = DirectionConsistentGMR(m, rng=np.random.default_rng(0), temperature=tau)
    h = np.array([1.0, 0, 0])
    for _ in range(1000 if tau == 1.0 else 200):
        h = pol.direction(np.zeros(3), 0.5, h)
    assert pol.n_switches == 0
    assert np.degrees(np.arctan2(h[1], h[0])) == pytest.approx(final_deg, abs=2.0)


def test_a_sudden_collapse_of_the_followed_mode_switches():
    # Two modes at the same x̂, apart in U: +x at U = 0.3, +y at U = 0.2 (U std 0.0316).
    # Stepping U to u1 drops the +x weight from ~1 to ~0.05 in one step: above
    # min_agree_weight (0.02), but below collapse_ratio (0.1) x its previous weight.
    cov = np.diag([0.01, 0.01, 0.01, 1.0, 1.0, 1.0, 0.001])
    m = model_from([(0.5, [1, 0, 0, 0, 0, 0, 0.3]), (0.5, [0, 1, 0, 0, 0, 0, 0.2])], cov=cov)
    # log(w_x / w_y) at U = u is ((u - 0.2)^2 - (u - 0.3)^2) / (2 * 0.001) = 50 (2u - 0.5).
    u1 = (np.log(0.05 / 0.95) / 50 + 0.5) / 2
    for ratio, switches in ((0.1, 1), (0.0, 0)):
        pol = DirectionConsistentGMR(m, rng=np.random.default_rng(0), collapse_ratio=ratio)
        pol.direction(np.zeros(3), 0.3, np.array([1.0, 0, 0]))
        w_before = pol.last_conditional_weights[0]
        assert w_before > 0.99
        pol.direction(np.zeros(3), u1, np.array([1.0, 0, 0]))
        w_after = pol.last_conditional_weights[0]
        assert w_after == pytest.approx(0.05, rel=1e-6)
        assert pol.n_switches == switches and pol.last_switched == bool(switches)


def test_temperature_infinity_is_plain_gmr_and_outputs_are_unit():
    rng = np.random.default_rng(3)
    k = 12
    w = rng.dirichlet(np.ones(k))
    mu = np.column_stack([rng.normal(size=(k, 3)), rng.uniform(-0.2, 0.2, (k, 3)),
                          rng.uniform(0, 1, k)])
    a = rng.normal(size=(k, 7, 7)) * 0.1
    m = PolicyModel(GaussianMixture(w, mu, a @ a.transpose(0, 2, 1) + 0.01 * np.eye(7)))
    plain = PlainGMR(m)
    hot = DirectionConsistentGMR(m, rng=np.random.default_rng(0), temperature=np.inf,
                                 min_agree_weight=0.0, collapse_ratio=0.0)
    cold = DirectionConsistentGMR(m, rng=np.random.default_rng(0), temperature=1e-3)
    for _ in range(50):
        x, u, h = rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.5, 1.5), rng.normal(size=3)
        np.testing.assert_allclose(hot.direction(x, u, h), plain.direction(x, u), atol=1e-12)
        d = cold.direction(x, u, h)
        assert np.all(np.isfinite(d)) and np.linalg.norm(d) == pytest.approx(1.0)
        assert cold.last_weights.sum() == pytest.approx(1.0)
        assert cold.last_weights.shape == (k,)


def test_the_policy_rescales_raw_u_with_the_models_bounds():
    # Two modes separated only in U: raw -10 nats -> U = 0 -> mode 0; raw -2 -> U = 1.
    cov = np.diag([0.01] * 6 + [0.01])
    m = model_from([(0.5, [1, 0, 0, 0, 0, 0, 0.0]), (0.5, [0, 1, 0, 0, 0, 0, 1.0])], cov=cov,
                   u_bounds=(-10.0, -2.0))
    p = PlainGMR(m)
    np.testing.assert_allclose(p.direction(np.zeros(3), -10.0), [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(p.direction(np.zeros(3), -2.0), [0, 1, 0], atol=1e-6)
    # Beyond the bounds the input is clipped to the trained range.
    np.testing.assert_allclose(p.direction(np.zeros(3), -50.0), [1, 0, 0], atol=1e-6)
    assert m.scale_u(-6.0) == pytest.approx(0.5)
    assert m.scale_u(-50.0, clip=False) == pytest.approx(-5.0)


def test_deterministic_given_the_generator_and_reset():
    m = three_modes()
    a = DirectionConsistentGMR(m, rng=np.random.default_rng(42))
    b = DirectionConsistentGMR(m, rng=np.random.default_rng(42))
    xs = np.random.default_rng(0).uniform(-0.25, 0.25, (100, 3))
    da = [a.direction(x, 0.5) for x in xs]
    db = [b.direction(x, 0.5) for x in xs]
    np.testing.assert_array_equal(np.array(da), np.array(db))
    assert a.n_switches == b.n_switches
    a.reset()
    assert a.n_switches == 0 and a.last_weights is None
    with pytest.raises(ValueError, match="Generator"):
        DirectionConsistentGMR(m)
    with pytest.raises(ValueError, match="non-finite"):
        a.direction(np.array([np.nan, 0, 0]), 0.5)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(1, 6),
       far=st.sampled_from([0.0, 1.0, 50.0]), raw_u=st.floats(-1e3, 1e3))
def test_outputs_are_always_finite_unit_vectors(seed, k, far, raw_u):
    # Any model, belief (also far outside the data) and heading: a finite unit direction.
    rng = np.random.default_rng(seed)
    mu = np.column_stack([rng.normal(size=(k, 3)), rng.uniform(-0.2, 0.2, (k, 3)),
                          rng.uniform(0, 1, k)])
    a = rng.normal(size=(k, 7, 7)) * 0.05
    m = PolicyModel(GaussianMixture(rng.dirichlet(np.ones(k)), mu,
                                    a @ a.transpose(0, 2, 1) + 1e-4 * np.eye(7)),
                    u_bounds=(-13.0, -1.0))
    x = rng.normal(size=3) * far
    pols = [DirectionConsistentGMR(m, rng=np.random.default_rng(seed)), PlainGMR(m),
            SampledGMR(m, rng=np.random.default_rng(seed))]
    for pol in pols:
        h = None
        for _ in range(3):
            d = pol.direction(x, raw_u, h)
            assert np.all(np.isfinite(d)) and np.linalg.norm(d) == pytest.approx(1.0)
            h = d
    plain = pols[1]
    e = m.gmm.regress([3, 4, 5, 6], m.inputs(x, raw_u))
    np.testing.assert_allclose(plain.direction(x, raw_u), e / np.linalg.norm(e), atol=1e-12)


def test_a_first_heading_nobody_agrees_with_is_a_first_choice_not_a_switch():
    m = model_from([(1.0, [1, 0, 0, 0, 0, 0, 0.5])])
    pol = DirectionConsistentGMR(m, rng=np.random.default_rng(0))
    d = pol.direction(np.zeros(3), 0.5, np.array([-1.0, 0, 0]))
    np.testing.assert_allclose(d, [1, 0, 0], atol=1e-12)
    assert pol.n_switches == 0 and pol.last_switched
    d = pol.direction(np.zeros(3), 0.5, np.array([0.0, -1.0, 0]))  # now it is one
    assert pol.n_switches == 1
