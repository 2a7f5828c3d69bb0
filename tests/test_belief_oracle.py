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
(docs/belief.md, "Gradual contact").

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
