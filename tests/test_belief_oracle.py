"""The default belief (BeliefTracker at its defaults, 1000 particles) against the exact
grid Bayes filter (GridFilter, 5 mm cells over the whole workspace) on the six scripted
searches of ``blindsearch.belief.scripted_searches``, all from a belief uniform over the
workspace: where the exact posterior ends concentrated (corner, edge end, after a false
belief) the heaviest modes agree within 1 cm; where it ends broad (mid-surface, air, and
with the windowed regeneration after a slow first contact) the spread within 20 % and the
mean within 2 cm (unbiased, and as a rate over seeds). Rates over filter seeds against
binomial bounds: the particle filter's outcome is random, the grid's is not.

The slow first contact is where the default falls short: it tests each step's surprise
alone (``regenerate_window=1``), no step of a contact that rises over several frames
surprises it enough, the few particles that happened to be low become the belief, and 20
seeds gave spread ratios 0.53 to 1.16 (15 within 20 %) and no mean within 2 cm (3 to 21
cm off; 21 Dec). With ``regenerate_window=5`` (tested here) 40 seeds gave spread ratios
0.94 to 1.03, the mean within 2 cm in 31, the seeds' average within 5 mm; it is not the
default because it made the closed loop's recovery from false beliefs worse
(docs/belief.md, "Gradual contact"). ``settle_steps=3`` (tested here too) regenerates once
when the contact has settled: 40 seeds gave spread ratios 0.90 to 1.06, the mean within 2
cm in 27, the seeds' average within 5 mm.

Measured on these paths (10 to 40 seeds each): the concentrated ones agree in every seed
(largest distance 4 mm); the broad ones' spread (sqrt of the trace of the covariance)
within 20 % in every seed (ratios 0.93 to 1.08), their mean within 2 cm in 58 %
(mid-surface) and 62 % (air) of 40 seeds: the Monte Carlo error of 1000 particles on a
posterior ~25 cm wide, not a bias (the seeds' average is tested for that).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from blindsearch.belief import BeliefTracker
from blindsearch.belief.gmm import fit_belief_mixture
from blindsearch.belief.grid import GridFilter
from blindsearch.belief.scripted import scripted_searches
from blindsearch.scene import Scene

NOISE = 0.002  # the motion noise both filters are told (m per 1 cm step)
SEEDS = 10
SCENE = Scene.default()
SEARCHES = {s.name: s for s in scripted_searches(SCENE)}


@pytest.fixture(scope="module")
def grid():
    """The exact posterior at the end of every search: the GridFilter and its heaviest
    belief-GMM component (the same summary as the tracker's x̂)."""
    out = {}
    for name, s in SEARCHES.items():
        g = GridFilter(SCENE, 0.005)
        z = SCENE.sensation(s.truth)
        g.update(z[0])
        for d, n, zi in zip(s.displacements, _noise(s), z[1:], strict=True):
            g.step(d, n, zi)
        pts, w = g.representative(4000)
        out[name] = (g, fit_belief_mixture(pts, w, 0.03).means[0])
    return out


def _noise(s):
    """The motion noise both filters are told at each step: NOISE, and on the slow
    contact's short frames the same 20 % of the step (2 mm a 1 cm frame)."""
    n = np.full(len(s.displacements), NOISE)
    if s.name == "slow contact":
        n = np.maximum(0.2 * np.linalg.norm(s.displacements, axis=1), 1e-5)
    return n


def _track(s, seed, **params):
    tr = BeliefTracker(SCENE, 1000, np.random.default_rng(seed), **params)
    z = SCENE.sensation(s.truth)
    for d, n, zi in zip(s.displacements, _noise(s), z[1:], strict=True):
        summary = tr.step(d, zi, noise_std=n)
    return tr, summary


def _at_least(k, n, p):
    """P(X >= k), X ~ Binomial(n, p)."""
    return float(binom.sf(k - 1, n, p))


@pytest.mark.parametrize("name", ["corner", "edge end", "after a teleport"])
def test_concentrated_posteriors_have_the_grids_heaviest_mode(grid, name):
    g, mode = grid[name]
    s = SEARCHES[name]
    # The exact posterior is concentrated, at the truth.
    assert g.mass_within(s.truth[-1], 0.02) > 0.9
    assert np.linalg.norm(mode - s.truth[-1]) < 0.01
    ok = sum(np.linalg.norm(_track(s, seed)[1].x_hat - mode) < 0.01 for seed in range(SEEDS))
    # 40 of 40 seeds measured; a filter agreeing in only 80 % of seeds passes 9 of 10
    # with probability 0.38, a filter agreeing in 50 % with probability 0.011.
    assert ok >= 9, ok
    assert _at_least(9, SEEDS, 0.5) < 0.02


@pytest.mark.parametrize("name", ["mid-surface", "air"])
def test_broad_posteriors_have_the_grids_mean_and_spread(grid, name):
    _check_broad(grid, name)


def test_a_slow_first_contact_with_the_windowed_regeneration(grid):
    # Not the default's behaviour (see the module docstring): the option is tested here.
    _check_broad(grid, "slow contact", regenerate_window=5)


def test_a_slow_first_contact_with_the_settled_regeneration(grid):
    # The option ``settle_steps``: one regeneration once the contact has built up. 40 seeds
    # measured (21 Dec): spread ratios 0.90-1.06, the mean within 2 cm in 27, the seeds'
    # average 5 mm from the exact mean, one settle regeneration in each.
    _check_broad(grid, "slow contact", settle_steps=3)


def _false_belief_slow_contact():
    """A belief that is right (started at the hand, in the air over the table) while the
    hand moves 10 cm through the air; the hand is then moved unseen into the air 2 cm
    over the table near the -x-y corner and comes down slowly (0.4 mm a frame, as the WAM
    slows onto the table), then slides 10 cm +x: the teleport study's failing case.
    Returns the path, the displacements and noise the filters are told, and the index of
    the first point after the move."""
    from blindsearch.belief.scripted import polyline

    z = SCENE.table_top + 0.004
    before = polyline([0.05, 0.10, 0.15], [0.15, 0.10, 0.15], step=0.01)
    after = np.vstack([polyline([-0.20, -0.28, z + 0.02], [-0.20, -0.28, z], step=0.0004),
                       polyline([-0.20, -0.28, z], [-0.10, -0.28, z], step=0.01)[1:]])
    truth = np.vstack([before, after])
    d = np.diff(truth, axis=0)
    d[len(before) - 1] = 0.0  # the move the filter is not told about
    noise = np.maximum(0.2 * np.linalg.norm(d, axis=1), 1e-5)
    noise[len(before) - 1] = 1e-5
    return truth, d, noise, len(before)


@pytest.fixture(scope="module")
def false_belief_grid():
    """The exact posterior at the end of the false-belief path (the same start box)."""
    truth, d, noise, _ = _false_belief_slow_contact()
    z = SCENE.sensation(truth)
    g = GridFilter(SCENE, 0.005, init=_start_box(truth))
    g.update(z[0])
    for di, n, zi in zip(d, noise, z[1:], strict=True):
        g.step(di, n, zi)
    return g


def _start_box(truth):
    """A belief that is right at the path's first point: a 1 cm box there."""
    from blindsearch.scene import Box

    return Box(tuple(truth[0]), (0.01, 0.01, 0.01))


def _false_belief_filters(g, **params):
    """Each seed's particle filter at the end of the false-belief path (``params`` to the
    tracker), and against the grid filter ``g``: the spread ratios, the distances of the
    means and the means."""
    truth, d, noise, _ = _false_belief_slow_contact()
    z = SCENE.sensation(truth)
    g_mean, g_spread = g.mean(), np.sqrt(np.trace(g.covariance()))
    pfs, err, ratio, means = [], [], [], []
    for seed in range(SEEDS):
        tr = BeliefTracker(SCENE, 1000, np.random.default_rng(seed),
                           init=_start_box(truth), **params)
        tr.filter.update(z[0])
        for di, n, zi in zip(d, noise, z[1:], strict=True):
            tr.filter.step(di, n, zi)
        pf = tr.filter
        pfs.append(pf)
        means.append(pf.mean())
        err.append(np.linalg.norm(pf.mean() - g_mean))
        ratio.append(np.sqrt(np.trace(pf.covariance())) / g_spread)
    return pfs, np.array(ratio), np.array(err), np.array(means)


def test_a_false_belief_found_by_a_slow_contact_with_the_jump_trigger(false_belief_grid):
    """The option the false-belief study measured (docs/belief.md, "The jump test"):
    regenerate once the last 10 steps favour "the hand jumped" 20 to 1. Against the exact
    grid filter from the same start box, whose posterior at the end is broad (the whole
    top, 23 cm spread). Measured over 20 seeds (21 Dec): with the trigger the spread ratio
    0.95-1.05, the mean a median 1.7 cm from the exact one (12 within 2 cm), the seeds'
    average 6 mm from it; at the defaults 0.39-1.06 (9 within 20 %) and 13.0 cm (none
    within 2 cm): the few re-drawn particles that happened to lie low became the belief."""
    g = false_belief_grid
    truth = _false_belief_slow_contact()[0]
    g_spread = np.sqrt(np.trace(g.covariance()))
    assert g_spread > 0.1 and g.mass_within(truth[-1], 0.05) < 0.2  # broad: a real search
    pfs, ratio, err, means = _false_belief_filters(g, jump_bayes_factor=20.0)
    assert all(pf.n_regenerate > 0 for pf in pfs)  # by one trigger or the other
    fired = sum(pf.n_jump > 0 for pf in pfs)
    assert fired >= SEEDS // 2, fired  # 8 of 10 (the predictive trigger in the others)
    # As broad as the exact posterior: within 20 % in 9 of 10 seeds (20 of 20 measured);
    # at the default's 45 % that happens with probability 0.002.
    assert int(np.sum(np.abs(ratio - 1.0) < 0.2)) >= 9, ratio
    assert binom.sf(8, SEEDS, 0.45) < 0.01
    # Centred on it: a seed's mean within 2 cm in at least 3 of 10 (60 % measured; the
    # default: none of 20) and the seeds' average within 1.5 cm (unbiased).
    assert int(np.sum(err < 0.02)) >= 3, err
    assert np.linalg.norm(np.mean(means, axis=0) - g.mean()) < 0.015


def test_a_false_belief_found_by_a_slow_contact_with_the_settled_regeneration(
        false_belief_grid):
    """The same false belief and slow contact with ``settle_steps=3`` instead: after the
    contact has built up (the felt feature changed, then the sensation steady for 3 steps)
    the belief is regenerated once from the remembered history. Measured over 40 seeds (21
    Dec): spread ratio 0.94-1.10 (40 within 20 %), the mean a median 1.8 cm from the exact
    one (25 within 2 cm), the seeds' average 5 mm from it; one settle regeneration in 38
    seeds, and in the other two none, the last of four regenerations by surprise having
    come from the settled sensation already (``_settled``)."""
    g = false_belief_grid
    pfs, ratio, err, means = _false_belief_filters(g, settle_steps=3)
    assert all(pf.n_regenerate >= 1 for pf in pfs), [pf.n_regenerate for pf in pfs]
    # A settle regeneration in at least 8 of 10 (38 of 40 measured; at 95 % fewer than 8
    # has probability 0.012).
    assert sum(pf.n_settle >= 1 for pf in pfs) >= 8, [pf.n_settle for pf in pfs]
    # As broad as the exact posterior in 9 of 10 seeds (40 of 40 measured; the default's
    # 45 % passes with probability 0.002, as above).
    assert int(np.sum(np.abs(ratio - 1.0) < 0.2)) >= 9, ratio
    # Centred: a seed's mean within 2 cm in at least 3 of 10 (62 % measured, the default
    # none of 20; at 62 % fewer than 3 of 10 has probability 0.009) and unbiased.
    assert int(np.sum(err < 0.02)) >= 3, err
    assert binom.cdf(2, SEEDS, 0.62) < 0.01
    assert np.linalg.norm(np.mean(means, axis=0) - g.mean()) < 0.015


def test_the_settled_regeneration_keeps_a_belief_that_was_right():
    # A right belief through the same slow contact: it fires (the feature changed, air to
    # surface) and, its proposal holding the old particles, keeps the belief (40 of 40
    # seeds measured within 2.4 mm).
    for seed in range(SEEDS):
        tr, summary, truth, _ = _right_belief_after_slow_contact(seed, settle_steps=3)
        assert tr.filter.n_settle == 1, seed
        assert np.linalg.norm(summary.x_hat - truth) < 0.01, seed


def test_the_settled_regeneration_fires_once_a_feature_change_and_only_when_steady():
    from blindsearch.belief.filter import ParticleFilter

    pf = ParticleFilter(SCENE, 200, np.random.default_rng(0), settle_steps=3)
    air, top = np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0, 0.0])
    # air, then a contact rising over four steps (the feature changes at the second), then
    # steady contact: one settle regeneration, 3 steps after the sensation stops changing
    path = [air, air, air, 0.8 * air + 0.2 * top, 0.4 * air + 0.6 * top,
            0.1 * air + 0.9 * top, top, top, top, top, top, top]
    fired = [pf._settled(z) for z in path]
    assert fired == [False] * 9 + [True, False, False]
    with pytest.raises(ValueError, match="settle_steps"):
        ParticleFilter(SCENE, 100, np.random.default_rng(0), settle_steps=-1)
    with pytest.raises(ValueError, match="settle_tol"):
        ParticleFilter(SCENE, 100, np.random.default_rng(0), settle_steps=2, settle_tol=0.0)


def test_the_settled_regeneration_is_not_repeated_after_a_contact_felt_at_once():
    # A tracked hand meets the table between two frames (1 cm a frame): the contact is
    # felt in full at once and surprises the belief, which is regenerated from that very
    # sensation; once it has stayed steady, a settle regeneration would draw again from
    # the same posterior, so none follows (5 of 5 seeds: one regeneration, none settled).
    # The slow contact of the tests above still fires one.
    from blindsearch.belief.filter import ParticleFilter
    from blindsearch.belief.scripted import polyline

    top = SCENE.table_top
    path = np.vstack([polyline([0.0, 0.0, top + 0.06], [0.0, 0.0, top], step=0.01),
                      polyline([0.0, 0.0, top], [0.06, 0.0, top], step=0.01)[1:]])
    z = SCENE.sensation(path)
    for seed in range(5):
        pf = ParticleFilter(SCENE, 1000, np.random.default_rng(seed), settle_steps=3)
        pf.update(z[0])
        at = []
        for i in range(1, len(path)):
            pf.step(path[i] - path[i - 1], 0.0005, z[i])
            at += [i] if pf.regenerated else []
        assert len(at) == 1 and z[at[0]][2] > 0.99, (seed, at)  # at full contact
        assert at[0] + 3 < len(path) - 1  # steady long enough to have fired
        assert pf.n_settle == 0, seed


def _right_belief_after_slow_contact(seed, **params):
    """The part after the teleport from a belief that is right (the start box at its first
    point): the same slow contact and slide, with the jump trigger on (or ``params``)."""
    truth, d, noise, k = _false_belief_slow_contact()
    truth, d, noise = truth[k:], d[k:], noise[k:]
    z = SCENE.sensation(truth)
    tr = BeliefTracker(SCENE, 1000, np.random.default_rng(seed),
                       init=_start_box(truth),
                       **(params or {"jump_bayes_factor": 20.0}))
    for di, n, zi in zip(d, noise, z[1:], strict=True):
        summary = tr.step(di, zi, noise_std=n)
    return tr, summary, truth[-1], z[-1]


def test_the_jump_trigger_stays_quiet_while_the_belief_is_right():
    # 20 of 20 seeds measured: no jump regeneration, x̂ within 2 mm.
    for seed in range(SEEDS):
        tr, summary, truth, _ = _right_belief_after_slow_contact(seed)
        assert tr.filter.n_jump == 0, seed
        assert np.linalg.norm(summary.x_hat - truth) < 0.01, seed


def test_a_jump_regeneration_keeps_a_belief_that_was_right():
    # The regeneration's proposal includes the old particles: a belief that was right is
    # concentrated where the feature pool's candidates are thin (a 1 cm blob), and without
    # them its "no jump" term is lost. Measured, regenerating a right belief at the end of
    # the path above (20 seeds): with them the mean within 2 mm in every seed; from the
    # pool alone within 1 cm in 12 of 20 (up to 32 cm off).
    for seed in range(SEEDS):
        tr, _, truth, z = _right_belief_after_slow_contact(seed)
        tr.filter._regenerate(z, cloud=True)
        assert np.linalg.norm(tr.filter.mean() - truth) < 0.01, seed


def test_the_jump_option_is_validated():
    for bad in (0.5, 1.0, -2.0):
        with pytest.raises(ValueError, match="jump_bayes_factor"):
            BeliefTracker(SCENE, 100, np.random.default_rng(0), jump_bayes_factor=bad)


def _check_broad(grid, name, **params):
    g, _ = grid[name]
    s = SEARCHES[name]
    g_mean, g_spread = g.mean(), np.sqrt(np.trace(g.covariance()))
    assert g_spread > 0.1  # broad indeed
    means, spread_ok = [], 0
    for seed in range(SEEDS):
        pf = _track(s, seed, **params)[0].filter
        means.append(pf.mean())
        spread_ok += abs(np.sqrt(np.trace(pf.covariance())) / g_spread - 1.0) < 0.2
    err = np.linalg.norm(np.array(means) - g_mean, axis=1)
    # The spread within 20 % in every seed (40 of 40 measured, ratios 0.93 to 1.08).
    assert spread_ok == SEEDS, spread_ok
    # Unbiased: the seeds' average mean within 1 cm of the exact one (the standard error
    # of one seed's mean is ~1 cm an axis, of the average of 10 ~3 mm).
    assert np.linalg.norm(np.mean(means, axis=0) - g_mean) < 0.01
    # One seed's mean within 2 cm: 58 % and 62 % of 40 seeds measured (Monte Carlo error
    # of 1000 particles on a posterior ~25 cm wide, median 1.5 cm); at 60 % the chance of
    # fewer than 3 of 10 is 0.012, a filter biased by 2 cm would pass about half.
    assert int(np.sum(err < 0.02)) >= 3, err
    assert binom.cdf(2, SEEDS, 0.6) < 0.02


def test_the_grid_filter_is_exact_on_a_small_box():
    """The GridFilter's bookkeeping (whole-cell moves with the remainder carried, the noise
    accumulated into one blur, the uniform mixing) against a direct computation: on a
    one-dimensional corridor of cells a step's predicted mass is the convolution of the old
    one with the motion, shifted by the whole cells moved."""
    from blindsearch.scene import Box

    scene = SCENE.with_params(workspace=Box.from_bounds([-0.2, -0.01, 0.15], [0.2, 0.01, 0.17]))
    g = GridFilter(scene, (0.01, 0.02, 0.02), uniform_fraction=0.0)
    assert g.shape == (40, 1, 1)
    p0 = np.zeros(40)
    p0[20] = 1.0
    g._p = p0.reshape(40, 1, 1).copy()
    g.predict([0.004, 0.0, 0.0], 0.0)  # less than half a cell: carried, nothing moves
    assert np.argmax(g.probabilities[:, 0, 0]) == 20
    assert g.mean()[0] == pytest.approx(g.axes[0][20] + 0.004)
    g.predict([0.004, 0.0, 0.0], 0.0)  # 8 mm carried: one cell moved, -2 mm remains
    assert np.argmax(g.probabilities[:, 0, 0]) == 21
    assert g.mean()[0] == pytest.approx(g.axes[0][20] + 0.008)
    g.predict([0.0, 0.0, 0.0], 0.02)  # a 2-cell blur: the Gaussian's moments
    x = g.axes[0] + g.offset[0]
    p = g.probabilities[:, 0, 0]
    assert p.sum() == pytest.approx(1.0)
    assert p @ x == pytest.approx(g.axes[0][20] + 0.008, abs=1e-9)
    assert np.sqrt(p @ (x - p @ x) ** 2) == pytest.approx(0.02, rel=0.02)


def test_the_grid_filter_is_selectable_on_the_command_line(tmp_path, capsys):
    """``belief --filter grid`` and ``rollout --filter grid`` run the exact filter: the
    choice is recorded in the outputs' configurations, and the reconstruction follows a
    scripted episode as the particle filter does (x̂ within 2 cm at its end)."""
    import json

    from blindsearch.belief.scripted import scripted_dataset
    from blindsearch.cli import main

    data = scripted_dataset(tmp_path / "d", 1, seed=5, fps=10.0, speed=(0.2, 0.2))
    out = tmp_path / "t.parquet"
    assert main(["belief", str(data), "--out", str(out), "--filter", "grid",
                 "--workers", "1"]) == 0
    cfg = json.loads(out.with_name(out.name + ".config.json").read_text())
    assert cfg["params"]["filter"] == "grid"
    import pandas as pd

    df = pd.read_parquet(out)
    assert df["err"].iloc[-1] < 0.02
    ro = tmp_path / "r"
    assert main(["rollout", "--controller", "greedy", "--runs", "1", "--out", str(ro),
                 "--arm", "point", "--time-budget", "0.5", "--start", "0,0,0.1",
                 "--filter", "grid"]) == 0
    rcfg = json.loads((ro / "config.json").read_text())
    assert "grid" in json.dumps(rcfg)
    capsys.readouterr()


def test_the_cloud_proposal_density_is_the_mixture_by_brute_force():
    # _with_cloud's log density (the regenerations' proposal with the old particles) against
    # the mixture summed over every centre, no neighbour search: pool density and Gaussian
    # kernels of CLOUD_SIGMA around the resampled centres, equal counts.
    from blindsearch.belief.filter import CLOUD_SIGMA, ParticleFilter
    from blindsearch.belief.proposal import feature_pool

    pf = ParticleFilter(SCENE, 200, np.random.default_rng(3))
    z = SCENE.sensation(np.array([[0.1, 0.05, SCENE.table_top + 0.004]]))[0]
    pf._x = np.array([0.1, 0.05, SCENE.table_top + 0.004]) + np.random.default_rng(4).normal(
        0.0, 0.01, size=(200, 3))
    pool = feature_pool(SCENE, pf.pool_cell)
    cand, _ = pool.sample(z, 2000, pf.rng)
    state = pf.rng.bit_generator.state
    pts, log_q = pf._with_cloud(pool, z, cand)
    pf.rng.bit_generator.state = state
    idx = pf._resample(pf.weights, pf.rng, pf.n)  # the same centres _with_cloud drew
    s2 = CLOUD_SIGMA ** 2
    d2 = np.sum((pts[:, None, :] - pf._x[idx][None, :, :]) ** 2, axis=2)
    kern = np.where(d2 <= 25.0 * s2, np.exp(-0.5 * d2 / s2), 0.0)  # within 5 sigma, by design
    q_cloud = kern.sum(axis=1) * (2 * np.pi * s2) ** -1.5 / pf.n
    q_pool = np.exp(pool.log_density(pts, pool.mixture(z)))
    frac = len(cand) / len(pts)
    ref = np.log(frac * q_pool + (1 - frac) * q_cloud)
    fin = np.isfinite(ref)
    assert np.array_equal(fin, np.isfinite(log_q)) and fin.sum() > len(cand) // 2
    assert np.sum((1 - frac) * q_cloud > frac * q_pool) > 100  # the kernels matter
    np.testing.assert_allclose(log_q[fin], ref[fin], rtol=0, atol=1e-12)
