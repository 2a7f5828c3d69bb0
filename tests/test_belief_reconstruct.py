"""Reconstruction of demonstrations into training triples (``blindsearch belief``), and the
CLI."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from blindsearch.belief import BeliefTracker
from blindsearch.belief.models import MotionModel
from blindsearch.belief.reconstruct import (
    TRIPLE_COLUMNS,
    ReconstructionParams,
    reconstruct_dataset,
    reconstruct_episode,
)
from blindsearch.belief.scripted import scripted_dataset, scripted_episode, scripted_path
from blindsearch.cli import main
from blindsearch.errors import BadInput
from blindsearch.scene import Scene

INT_COLS = ("episode_index", "frame_index", "n_modes")
BOOL_COLS = ("resampled", "reinit", "moving")


@pytest.fixture(scope="module")
def scene():
    return Scene.default()


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("belief") / "ds"
    return scripted_dataset(path, 3, seed=5, fps=25.0, speed=(0.15, 0.2))


def test_a_search_into_a_corner_keeps_clear_of_the_goal(scene):
    # Starts above the table, where a straight descent or slide can meet the block: a path
    # through a solid is one no hand takes, and its touches contradict each other (the
    # localisation benchmark's misses from "above" were such paths).
    region = scene.start_region("above")
    met = 0
    for seed in range(400):
        rng = np.random.default_rng(seed)
        start = region.sample(1, rng)[0]
        path = scripted_path(scene, start, rng, step=0.01, until_corner=True)
        assert scene.feasible(path).all(), seed
        assert not scene.goal_touched(path).any(), seed
        corner = path[-1]
        assert np.allclose(np.abs(corner[:2]), scene.table.half[:2] - 0.002), seed
        # Would the plain straight-down route have met the block? Some of these must.
        foot = np.clip(start[:2], scene.table.lo[:2] + 0.02, scene.table.hi[:2] - 0.02)
        g = scene.goal
        met += bool(np.all((foot > g.lo[:2] - 0.015) & (foot < g.hi[:2] + 0.015)))
    assert met > 0


def test_episode_rows_columns_and_directions(scene):
    rng = np.random.default_rng(0)
    frames, meta = scripted_episode(scene, rng, fps=50.0, speed=0.15, region="above")
    frames.loc[5:7, "valid"] = False  # an occlusion
    frames.loc[5:7, ["x", "y", "z"]] = np.nan
    df = reconstruct_episode(frames, scene, np.random.default_rng(1),
                             init=scene.start_region("above"), episode_index=4,
                             n_particles=500)
    assert list(df.columns) == list(TRIPLE_COLUMNS)
    assert len(df) == len(frames) - 3
    assert not np.isin(df["frame_index"], [5, 6, 7]).any()
    for c in INT_COLS:
        assert df[c].dtype == np.int64
    for c in BOOL_COLS:
        assert df[c].dtype == bool
    assert (df["episode_index"] == 4).all()
    mv = df["moving"].to_numpy()
    d = df[["dx", "dy", "dz"]].to_numpy()
    assert np.allclose(np.linalg.norm(d[mv], axis=1), 1.0)
    assert np.isnan(d[~mv]).all()
    # The scripted pause at the corner is still but filtered.
    assert (~mv).sum() >= 5
    pos = df[["x", "y", "z"]].to_numpy()
    assert np.allclose(df["err"], np.linalg.norm(df[["bx", "by", "bz"]].to_numpy() - pos,
                                                 axis=1))
    assert np.allclose(df[["s_corner", "s_edge", "s_surface", "s_air"]].sum(axis=1), 1.0)
    assert (df["U"] == df["H_upper"]).all() and (df["H_lower"] <= df["H_upper"]).all()
    # Direction = where the hand goes next (forward difference over the window).
    i = int(np.flatnonzero(mv)[10])
    nxt = pos[i + 2] - pos[i]
    assert np.dot(d[i], nxt / np.linalg.norm(nxt)) > 0.99
    # The beliefs are a BeliefTracker's over the valid frames: the motion is the
    # displacement since the last valid frame (across the occlusion's gap), the sensation
    # the tracked hand's, the diffusion per frame interval. Driven by hand with the same
    # stream, the first 60 rows (the gap included) agree bit for bit. (Whether the belief
    # then localises is a rate over seeds: the final error here is under 3 cm for 38 of
    # filter seeds 0-39, see test_belief_localisation.py for the rate test.)
    p = ReconstructionParams()
    kept = frames[frames["valid"]]
    pos_k, t_k = kept[["x", "y", "z"]].to_numpy(), kept["t"].to_numpy()
    sens = scene.sensation(pos_k)
    tr = BeliefTracker(scene, 500, np.random.default_rng(1), init=scene.start_region("above"),
                       motion=MotionModel(p.motion_diffusion, p.motion_fraction),
                       bandwidth=p.bandwidth, covariance_floor=p.covariance_floor,
                       gmm={"kernel": p.kernel}, likelihood_floor=p.likelihood_floor,
                       jitter_cap=p.jitter_cap, n_moves=p.n_moves,
                       uniform_fraction=p.uniform_fraction,
                       resample_threshold=p.resample_threshold, resampler=p.resampler)
    ref = [tr.step(np.zeros(3), sens[0], noise_std=0.0).x_hat]
    for k in range(1, 60):
        tr.dt = float(t_k[k] - t_k[k - 1])
        ref.append(tr.step(pos_k[k] - pos_k[k - 1], sens[k]).x_hat)
    np.testing.assert_array_equal(df[["bx", "by", "bz"]].to_numpy()[:60], np.array(ref))


def test_bad_frames_are_bad_input(scene):
    frames = pd.DataFrame({"t": [0.0, 0.1, 0.2], "x": [0.0, np.nan, 0.0], "y": 0.0,
                           "z": 0.1, "valid": True})
    with pytest.raises(BadInput, match="frame 1"):
        reconstruct_episode(frames, scene, 0, n_particles=50)
    frames = pd.DataFrame({"t": [0.0, 0.0], "x": 0.0, "y": 0.0, "z": 0.1})
    with pytest.raises(BadInput, match="timestamps"):
        reconstruct_episode(frames, scene, 0, n_particles=50)


def test_dataset_reconstruction_is_seeded_and_worker_independent(tiny_dataset, tmp_path):
    a = reconstruct_dataset(tiny_dataset, tmp_path / "a.parquet", n_particles=200, seed=3,
                            workers=1)
    b = reconstruct_dataset(tiny_dataset, tmp_path / "b.parquet", n_particles=200, seed=3,
                            workers=2)
    pd.testing.assert_frame_equal(a, b)
    back = pd.read_parquet(tmp_path / "a.parquet")
    pd.testing.assert_frame_equal(back, a)
    assert sorted(back["episode_index"].unique()) == [0, 1, 2]
    cfg = json.loads((tmp_path / "a.parquet.config.json").read_text())
    assert cfg["seed"] == 3 and cfg["params"]["n_particles"] == 200
    assert cfg["stats"]["rows"] == len(a)
    c = reconstruct_dataset(tiny_dataset, tmp_path / "c.parquet", n_particles=200, seed=4,
                            workers=1)
    assert not np.allclose(a["bx"], c["bx"])


def test_cli(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "t.parquet"
    assert main(["belief", str(tiny_dataset), "--out", str(out), "--particles", "100",
                 "--workers", "1", "--seed", "1"]) == 0
    assert out.is_file() and (tmp_path / "t.parquet.config.json").is_file()
    assert main(["belief", str(tmp_path / "missing"), "--out", str(tmp_path / "x.parquet")]
                ) == 2
    assert main(["belief", str(tiny_dataset), "--out", str(tmp_path / "y.parquet"),
                 "--particles", "1"]) == 2
    err = capsys.readouterr().err
    assert "missing" in err and "--particles" in err
    assert not (tmp_path / "x.parquet").exists() and not (tmp_path / "y.parquet").exists()
    # the settled regeneration: on by default (3), recorded in the config, off with 0,
    # and a bad value is bad input
    cfg = json.loads((tmp_path / "t.parquet.config.json").read_text())
    assert cfg["params"]["settle_steps"] == 3
    s = tmp_path / "s.parquet"
    assert main(["belief", str(tiny_dataset), "--out", str(s), "--particles", "100",
                 "--workers", "1", "--seed", "1", "--settle-steps", "0"]) == 0
    cfg = json.loads((tmp_path / "s.parquet.config.json").read_text())
    assert cfg["params"]["settle_steps"] == 0
    assert not pd.read_parquet(s).equals(pd.read_parquet(out))  # another filter ran
    assert main(["belief", str(tiny_dataset), "--out", str(tmp_path / "z.parquet"),
                 "--settle-steps", "-1"]) == 2
    assert "--settle-steps" in capsys.readouterr().err and not (tmp_path / "z.parquet").exists()


def test_a_config_from_before_the_settle_option_reads_back_without_it():
    from blindsearch.belief.reconstruct import ReconstructionParams

    d = ReconstructionParams().as_dict()
    assert d["settle_steps"] == 3
    del d["settle_steps"]  # what a triples config written before the option holds
    assert ReconstructionParams.from_dict(d).settle_steps == 0


def test_params_from_a_file_are_type_checked():
    from blindsearch.belief.reconstruct import ReconstructionParams
    from blindsearch.errors import BadInput

    p = ReconstructionParams(n_particles=50, bandwidth=0.02)
    assert ReconstructionParams.from_dict(p.as_dict()) == p
    for bad, where in (({"motion_fraction": [1, 2]}, "params.motion_fraction"),
                       ({"n_particles": 10.5}, "params.n_particles"),
                       ({"n_particles": True}, "params.n_particles"),
                       ({"bandwidth": float("nan")}, "params.bandwidth"),
                       ({"kernel": 3}, "params.kernel"),
                       ({"nope": 1}, "params")):
        with pytest.raises(BadInput, match=f"field '{where}'"):
            ReconstructionParams.from_dict(bad, "cfg.json")
