"""The synthetic protocol and the behaviour of its demonstrators, measured.

The behaviour tests run a sample of the *default* protocol's episodes: every fifth
episode of ``blindsearch synth``'s default plan (15 subjects x 10 trials, seed 0), each
seeded from (seed, episode index) only, so these 30 episodes are exactly episodes of the
default dataset (checked below against ``simulate``). The whole 150 are measured by
``benchmarks/bench_synth.py`` (docs/synth.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binomtest

from blindsearch.parallel import map_tasks
from blindsearch.scene import Scene
from blindsearch.synth.demonstrator import STRATEGIES
from blindsearch.synth.protocol import (
    ProtocolParams,
    _task,
    decimation,
    episode_rngs,
    plan_protocol,
    simulate,
)
from blindsearch.synth.summary import edge_time_fraction

SCENE = Scene.default()
DEFAULT = ProtocolParams()
SAMPLE = slice(0, None, 5)
#: The same sample (every fifth episode) of protocol seeds 0-39, measured on commit 750e079:
#: episodes that reached the goal, risk-averse trajectories with more than half of their
#: table time within 3 cm of the rim, and risk-prone ones with less.
REACHED_OF, AVERSE_NEAR_OF, PRONE_AWAY_OF = (1193, 1200), (765, 796), (322, 398)


def _not_below(count: int, n: int, measured: tuple[int, int]) -> bool:
    """``count`` of ``n`` is not below the measured rate: a one-sided binomial test at
    level 1e-3 against the Wilson 95 % lower bound of ``measured`` (successes, trials), so
    it fails for at most one seed in 1000 while the behaviour is unchanged."""
    p_low = binomtest(*measured).proportion_ci(0.95, method="wilson").low
    return binomtest(int(count), int(n), p_low, alternative="less").pvalue > 1e-3


@pytest.fixture(scope="module")
def sample():
    """(plans, [(frames, meta)]) of every fifth episode of the default protocol, seed 0."""
    plans = plan_protocol(SCENE, DEFAULT, seed=0)[SAMPLE]
    tasks = [(SCENE, p, 0, DEFAULT.fps, DEFAULT.time_limit, DEFAULT.belief_backend,
              DEFAULT.sim_rate) for p in plans]
    return plans, map_tasks(_task, tasks, workers=0, show_progress=False)


def test_default_plan_is_the_papers_protocol():
    plans = plan_protocol(SCENE, DEFAULT, seed=0)
    assert len(plans) == 150
    assert len({p.subject.name for p in plans}) == 15
    counts = pd.Series([p.region.name for p in plans]).value_counts()
    assert set(counts.index) == {"front", "left", "right", "above"}
    assert counts.max() - counts.min() <= 1  # rotating: every region equally often
    # Each subject visits every region (10 trials rotating through 4).
    for s in range(15):
        assert {p.region.name for p in plans[10 * s:10 * s + 10]} == set(counts.index)
    # The "above" region spans (almost) the whole table top: starts anywhere above it.
    above, t = SCENE.start_region("above").box, SCENE.table
    assert np.prod(above.size[:2]) >= 0.7 * np.prod(t.size[:2])
    assert above.lo[2] > t.hi[2]


def test_sample_is_the_default_datasets_episodes(sample):
    plans, eps = sample
    assert [p.index for p in plans] == list(range(0, 150, 5))
    (ref, ref_meta), = simulate(SCENE, ProtocolParams(subjects=1, trials=1), seed=0, workers=1)
    pd.testing.assert_frame_equal(ref, eps[0][0])
    assert ref_meta == eps[0][1]


def test_nearly_every_episode_reaches_the_goal(sample):
    """At least 27 of the 30 (the bound at the measured 1193 of 1200; the former ">= 95 %",
    29 of 30, failed for about 1 seed in 70 at that rate)."""
    plans, eps = sample
    reached = np.array([m["reached"] for _, m in eps])
    assert _not_below(reached.sum(), len(reached), REACHED_OF), [
        p.index for p, r in zip(plans, reached, strict=True) if not r]
    # A reached episode ends touching the goal; a failed one at the time limit.
    for f, m in eps:
        last = f[["x", "y", "z"]].to_numpy()[-1]
        assert bool(SCENE.goal_touched(last[None])[0]) == m["reached"]
        if not m["reached"]:
            assert f["t"].iloc[-1] >= DEFAULT.time_limit - 1e-9


def test_every_region_and_strategy_occurs(sample):
    plans, eps = sample
    assert {m["start_region"] for _, m in eps} == {"front", "left", "right", "above"}
    strategies = set(pd.concat([f["strategy"] for f, _ in eps]))
    assert strategies == set(STRATEGIES)
    assert {m["risk"] for _, m in eps} == {"averse", "prone"}
    assert {m["turn"] for _, m in eps} == {"cw", "ccw"}


def test_starts_above_the_table_cover_it(sample):
    """The default plan's "above" starts (drawn as ``simulate_episode`` draws them) fall
    in all four quadrants of the table top; the sample's starts are those draws."""
    plans, eps = sample
    starts = {}
    for p in plan_protocol(SCENE, DEFAULT, seed=0):
        if p.region.name == "above":
            starts[p.index] = p.region.sample(1, episode_rngs(0, p.index)[1])[0]
    assert len(starts) >= 35
    xy = np.array(list(starts.values()))[:, :2]
    assert len({(bool(x > 0), bool(y > 0)) for x, y in xy}) == 4
    t = SCENE.table
    assert np.all((xy > t.lo[:2]) & (xy < t.hi[:2]))
    for p, (_, m) in zip(plans, eps, strict=True):
        if p.index in starts:
            np.testing.assert_array_equal(starts[p.index],
                                          [m["start_x"], m["start_y"], m["start_z"]])


def test_risk_averse_stay_near_edges_risk_prone_do_not(sample):
    """Fraction of on-table time within 3 cm of the rim, per trajectory (true positions).
    Over seeds 0-39 of the sample: the risk-averse median 0.80 +- 0.02, the risk-prone one
    0.35 +- 0.06 (at most 0.47: a "< 0.5" bound on it would fail about 1 seed in 100), their
    difference 0.46 +- 0.06 (at least 0.31); trajectory by trajectory, binomial bounds."""
    plans, eps = sample
    frac = pd.DataFrame({"risk": [m["risk"] for _, m in eps],
                         "edge": [edge_time_fraction(f, SCENE, within=0.03) for f, _ in eps]})
    frac = frac.dropna()
    averse = frac.loc[frac.risk == "averse", "edge"].to_numpy()
    prone = frac.loc[frac.risk == "prone", "edge"].to_numpy()
    assert len(averse) >= 5 and len(prone) >= 5  # (6 to 24 of each in the seeds' samples)
    assert np.median(averse) > 0.6          # most of their table time near an edge
    assert np.median(averse) - np.median(prone) > 0.15  # the risk-prone far less
    # ... and trajectory by trajectory (here 15 of 16, 14 of 14)
    assert _not_below(np.sum(averse > 0.5), len(averse), AVERSE_NEAR_OF)
    assert _not_below(np.sum(prone < 0.5), len(prone), PRONE_AWAY_OF)


def test_edge_time_fraction_against_a_hand_computed_case():
    t = SCENE.table
    top = t.hi[2]
    f = pd.DataFrame({"x": [0.0, t.hi[0] - 0.01, 0.0, 0.0, 0.1],
                      "y": [0.0, 0.0, t.lo[1] + 0.02, t.lo[1] + 0.04, 0.0],
                      "z": [top, top, top, top, top + 0.2]})  # the last one is in the air
    assert edge_time_fraction(f, SCENE, within=0.03) == pytest.approx(2 / 4)
    assert np.isnan(edge_time_fraction(f.iloc[4:], SCENE))


def test_same_seed_same_episodes_any_workers_other_seed_differs():
    few = ProtocolParams(subjects=1, trials=3, time_limit=6.0)
    a = simulate(SCENE, few, seed=5, workers=1)
    b = simulate(SCENE, few, seed=5, workers=2)
    c = simulate(SCENE, few, seed=6, workers=1)
    for (fa, ma), (fb, mb) in zip(a, b, strict=True):
        pd.testing.assert_frame_equal(fa, fb)
        assert ma == mb
    assert not all(fa.shape == fc.shape and np.allclose(fa[["x", "y", "z"]], fc[["x", "y", "z"]])
                   for (fa, _), (fc, _) in zip(a, c, strict=True))


def test_decimation_and_frames():
    assert decimation(10, 10) == 1 and decimation(5, 20) == 4
    with pytest.raises(ValueError):
        decimation(3, 10)
    few = ProtocolParams(subjects=1, trials=1, fps=5.0, sim_rate=10.0, time_limit=6.0)
    (f, m), = simulate(SCENE, few, seed=2, workers=1)
    dt = np.diff(f["t"].to_numpy())
    np.testing.assert_allclose(dt[:-1], 0.2)  # every other step; the last step is kept
    assert 0 < dt[-1] <= 0.2 + 1e-9
    assert set(f["strategy"]) <= set(STRATEGIES)
    # belief columns: the demonstrator's own x̂, not the true position
    assert (np.linalg.norm(f[["belief_x", "belief_y", "belief_z"]].to_numpy()
                           - f[["x", "y", "z"]].to_numpy(), axis=1) > 1e-3).any()
