"""Dataset view: recordings written, read back with RrdReader, and verified by the rerun CLI."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from blindsearch.ingest.dataset import EpisodeRecord, write_dataset
from blindsearch.scene import Scene
from blindsearch.viz.blueprints import dataset_blueprint
from blindsearch.viz.dataset_view import load_episode, record_dataset
from blindsearch.viz.recording import read_index, read_summary
from blindsearch.viz.scene import scene_entities

try:
    from viz_helpers import assert_blueprint_shows, assert_verified, rerun_cli  # noqa: F401
except ImportError:  # tests/ as a package
    from tests.viz_helpers import (  # noqa: F401
        assert_blueprint_shows,
        assert_verified,
        rerun_cli,
    )

FPS = 50.0


def _episode(rng: np.random.Generator, n: int, synth: bool) -> pd.DataFrame:
    # A hand that descends onto the table near the front edge and slides along +y.
    t = np.arange(n) / FPS
    z = np.maximum(0.12 - 0.4 * t, 0.03)
    x = np.full(n, -0.2) + 0.001 * rng.standard_normal(n)
    y = -0.1 + 0.1 * t
    df = pd.DataFrame({"t": t, "x": x, "y": y, "z": z, "valid": True})
    df.loc[5:7, ["x", "y", "z"]] = np.nan  # an occlusion
    df.loc[5:7, "valid"] = False
    if synth:
        df["belief_x"] = x + 0.02
        df["belief_y"] = y
        df["belief_z"] = z
        df["strategy"] = np.where(t < 0.2, "descend", "follow-edge")
    return df


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory):
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("ds") / "demo"
    eps = [EpisodeRecord(_episode(rng, 40 + 10 * i, synth=True),
                         {"subject": "s1", "trial": i, "start_region": "front"})
           for i in range(3)]
    write_dataset(path, eps, fps=FPS, scene=Scene.default())
    return path


def _triples(dataset_df: pd.DataFrame, episode: int, still: int = 4) -> pd.DataFrame:
    ok = dataset_df["valid"].to_numpy()
    df = dataset_df[ok].copy()
    n = len(df)
    return pd.DataFrame({
        "episode_index": np.int64(episode), "frame_index": df["frame_index"].to_numpy(),
        "t": df["t"].to_numpy(), "bx": df["x"] + 0.01, "by": df["y"], "bz": df["z"],
        "U": np.linspace(-2, -10, n), "H_lower": np.linspace(-3, -11, n),
        "H_upper": np.linspace(-2, -10, n), "sigma_max": np.linspace(0.1, 0.01, n),
        "err": np.full(n, 0.01), "ess": np.linspace(1000, 20, n),
        "n_modes": np.ones(n, np.int64), "resampled": False,
        "reinit": np.arange(n) == 3, "moving": np.arange(n) >= still,
    })


def test_dataset_view_without_belief(dataset, tmp_path, rerun_cli):
    out = tmp_path / "ds.rrd"
    record_dataset(dataset, out, episode=1)
    s = read_summary(out)
    n, n_valid = 50, 47
    for ent in scene_entities():
        assert s.static_rows.get("/" + ent) == 1, ent
    assert s.rows["/world/hand"] == n_valid
    assert s.timelines["/world/hand"] == {"frame", "time"}
    # The timelines carry the dataset's frame indices and timestamps (seconds).
    from blindsearch.ingest.dataset import read_dataset

    ep = read_dataset(dataset).episode(1)
    ok = ep["valid"].to_numpy()
    np.testing.assert_array_equal(read_index(out, "/world/hand", "frame"),
                                  ep["frame_index"].to_numpy()[ok])
    np.testing.assert_allclose(read_index(out, "/world/hand", "time"), ep["t"].to_numpy()[ok],
                               atol=1e-9)
    for f in ("corner", "edge", "surface", "air"):
        assert s.rows[f"/plots/sensation/{f}"] == n_valid
    assert s.rows["/plots/hand/speed"] == n_valid
    # The synthetic ground truth: the demonstrator's belief on every frame, and the
    # strategy changes once (descend -> follow-edge) after the first label.
    assert s.rows["/world/demonstrator_belief"] == n
    assert s.rows["/log/strategy"] == 2
    assert s.static_rows["/world/episodes"] == 1
    # Three episodes in the overview, and the trajectory split at the occlusion.
    assert s.instances[("/world/episodes", "LineStrips3D:strips")] == 3
    assert s.instances[("/world/trajectory", "LineStrips3D:strips")] == 2
    assert "/world/belief/x_hat" not in s.entities
    assert s.n_blueprints == 1
    assert_blueprint_shows(dataset_blueprint(False), s)
    assert_verified(rerun_cli, out)


def test_dataset_view_with_triples(dataset, tmp_path, rerun_cli):
    from blindsearch.ingest.dataset import read_dataset

    frames = read_dataset(dataset).episode(2)
    trip = _triples(frames, 2)
    # A second episode in the file, which the view must not pick up.
    other = _triples(read_dataset(dataset).episode(0), 0)
    path = tmp_path / "triples.parquet"
    pd.concat([other, trip]).to_parquet(path, index=False)
    out = tmp_path / "belief.rrd"
    record_dataset(dataset, out, episode=2, triples=path, particles=False)
    s = read_summary(out)
    m = len(trip)
    assert s.rows["/world/belief/x_hat"] == m
    assert s.rows["/world/belief/error"] == m
    for ent in ("entropy/U", "entropy/H_lower", "ess/ess", "error/err", "error/sigma_max"):
        assert s.rows[f"/plots/belief/{ent}"] == m, ent
        assert s.timelines[f"/plots/belief/{ent}"] == {"frame", "time"}
    assert s.rows["/log/belief"] == 1  # one reinit flagged
    assert_blueprint_shows(dataset_blueprint(True), s)
    assert_verified(rerun_cli, out)


def test_load_episode_values(dataset):
    data = load_episode(dataset, 0)
    # The sensation shown is the scene's, at the valid positions.
    v = data.valid
    np.testing.assert_allclose(data.sensation[v], Scene.default().sensation(data.positions[v]))
    assert np.isnan(data.sensation[~v]).all()
    assert len(data.overview) == 3


def test_bad_episode_is_bad_input(dataset, tmp_path):
    from blindsearch.errors import BadInput

    with pytest.raises(BadInput, match="out of range"):
        record_dataset(dataset, tmp_path / "x.rrd", episode=7)
    assert not (tmp_path / "x.rrd").exists()


def test_cli_view_dataset_writes_rrd_png_and_config(dataset, tmp_path, capsys):
    import json

    import matplotlib.image as mpimg

    from blindsearch.cli import main

    out, png = tmp_path / "v.rrd", tmp_path / "v.png"
    assert main(["view", str(dataset), "--episode", "1", "--rrd", str(out),
                 "--png", str(png)]) == 0
    assert read_summary(out).rows["/world/hand"] == 47
    cfg = json.loads((tmp_path / "v.rrd.config.json").read_text())
    assert cfg["kind"] == "dataset" and cfg["episode"] == 1
    img = mpimg.imread(png)
    assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 0.01  # not blank
    assert main(["view", str(dataset), "--episode", "9", "--rrd", str(tmp_path / "b.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "out of range" in err[0]


def test_belief_replay_is_the_triples_run(dataset, tmp_path, rerun_cli):
    """Particles come from re-running the filter: the same run as `blindsearch belief`."""
    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.ingest.dataset import read_dataset
    from blindsearch.viz.belief_replay import replay_episode

    triples = tmp_path / "triples.parquet"
    df = reconstruct_dataset(dataset, triples, n_particles=150, seed=7)
    ds = read_dataset(dataset)
    ep = 1
    rows = df[df["episode_index"] == ep]
    parts, mixes, x_rep = replay_episode(ds.episode(ep), ds.scene, triples, ep,
                                         meta=ds.meta(ep), particles_every=3,
                                         max_particles=40)
    # Identical x̂ to the reconstruction's, frame by frame (same stream, same settings).
    np.testing.assert_array_equal(x_rep, rows[["bx", "by", "bz"]].to_numpy())
    np.testing.assert_array_equal(mixes.frames, rows["frame_index"].to_numpy())
    np.testing.assert_array_equal(mixes.lengths, rows["n_modes"].to_numpy())
    n = len(rows)
    assert len(parts) == (n + 2) // 3 and np.all(parts.lengths == 40)
    # Weights renormalised per step over the kept particles (float32).
    o = parts.offsets
    np.testing.assert_allclose(np.add.reduceat(parts.weights.astype(float), o[:-1]), 1.0,
                               rtol=1e-5)  # stored as float32

    out = tmp_path / "replay.rrd"
    record_dataset(dataset, out, episode=ep, triples=triples, particles_every=3,
                   max_particles=40)
    s = read_summary(out)
    assert s.rows["/world/belief/particles"] == len(parts)
    assert s.instances[("/world/belief/particles", "Points3D:positions")] == 40 * len(parts)
    assert s.instances[("/world/belief/particles", "Points3D:colors")] == 40 * len(parts)
    assert s.rows["/world/belief/gmm"] == n
    assert s.instances[("/world/belief/gmm", "Ellipsoids3D:centers")] == rows["n_modes"].sum()
    assert s.timelines["/world/belief/gmm"] == {"frame", "time"}
    assert_verified(rerun_cli, out)


def test_replay_needs_the_config(dataset, tmp_path):
    from blindsearch.errors import BadInput
    from blindsearch.ingest.dataset import read_dataset

    path = tmp_path / "t.parquet"
    _triples(read_dataset(dataset).episode(0), 0).to_parquet(path, index=False)
    with pytest.raises(BadInput, match="no configuration"):
        record_dataset(dataset, tmp_path / "x.rrd", episode=0, triples=path)
    assert not (tmp_path / "x.rrd").exists()
