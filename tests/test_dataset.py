"""The canonical dataset: layout, round trip, one-episode reads, atomic replacement."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from blindsearch.errors import BadInput
from blindsearch.ingest import EpisodeRecord, read_dataset, write_dataset
from blindsearch.scene import Scene


def episodes(n_eps=5, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for e in range(n_eps):
        n = 10 + 3 * e
        f = pd.DataFrame({"t": np.arange(n) / 30.0, "x": rng.normal(size=n),
                          "y": rng.normal(size=n), "z": rng.normal(size=n),
                          "valid": rng.uniform(size=n) > 0.1,
                          "belief_x": rng.normal(size=n),
                          "strategy": rng.choice(["a", "b"], size=n)})
        out.append(EpisodeRecord(f, {"subject": f"s{e % 2}", "trial": e, "start_region": "front",
                                     "source_file": f"f{e}.csv", "reached": bool(e % 2),
                                     "style": json.dumps({"k": e})}))
    return out


def test_layout_and_round_trip(tmp_path):
    eps = episodes()
    path = write_dataset(tmp_path / "ds", eps, fps=30.0, scene=Scene.default(),
                         column_docs={"belief_x": {"unit": "m", "description": "belief"}},
                         episodes_per_file=2)
    info = json.loads((path / "meta" / "info.json").read_text())
    assert info["format"] == "blindsearch-dataset" and info["fps"] == 30.0
    assert info["total_episodes"] == 5 and info["total_frames"] == sum(len(e.frames)
                                                                       for e in eps)
    assert info["columns"]["belief_x"]["unit"] == "m"
    files = sorted(p.relative_to(path).as_posix() for p in (path / "data").rglob("*.parquet"))
    assert files == [f"data/chunk-000/file-{k:03d}.parquet" for k in range(3)]
    # one row group per episode
    assert pq.ParquetFile(path / files[0]).num_row_groups == 2
    ds = read_dataset(path)
    assert len(ds) == 5 and ds.fps == 30.0 and ds.scene == Scene.default()
    assert set(ds.extra_columns) == {"belief_x", "strategy"}
    for i, (ep, rec) in enumerate(zip(ds, eps, strict=True)):
        np.testing.assert_array_equal(ep["frame_index"], np.arange(len(rec.frames)))
        assert (ep["episode_index"] == i).all()
        for c in ("t", "x", "y", "z", "valid", "belief_x", "strategy"):
            np.testing.assert_array_equal(ep[c].to_numpy(), rec.frames[c].to_numpy())
        m = ds.meta(i)
        assert m["subject"] == rec.meta["subject"] and m["trial"] == i
        assert m["length"] == len(rec.frames)
        assert m["duration"] == pytest.approx(rec.frames["t"].iloc[-1])
        assert bool(m["reached"]) == rec.meta["reached"]
    assert ds.episode(-1)["episode_index"].iloc[0] == 4
    with pytest.raises(IndexError):
        ds.episode(5)
    assert len(ds.frames()) == info["total_frames"]


def test_reads_one_episode_without_the_others(tmp_path):
    path = write_dataset(tmp_path / "ds", episodes(), fps=30.0, scene=Scene.default(),
                         episodes_per_file=2)
    ds = read_dataset(path)
    # corrupt the file holding episodes 0 and 1: episode 4 (another file) still reads
    (path / "data" / "chunk-000" / "file-000.parquet").write_bytes(b"garbage")
    assert len(ds.episode(4)) == 22
    with pytest.raises(BadInput, match="file-000.parquet"):
        ds.episode(0)


def test_replacement_is_atomic(tmp_path):
    path = write_dataset(tmp_path / "ds", episodes(3), fps=30.0, scene=Scene.default())
    before = {p: p.read_bytes() for p in path.rglob("*") if p.is_file()}
    bad = episodes(2)
    bad[1].frames = bad[1].frames.drop(columns=["belief_x"])  # columns differ: refused
    with pytest.raises(ValueError, match="columns"):
        write_dataset(path, bad, fps=30.0, scene=Scene.default())
    assert {p: p.read_bytes() for p in path.rglob("*") if p.is_file()} == before
    write_dataset(path, episodes(2, seed=1), fps=60.0, scene=Scene.default(),
                  extra_files={"config.json": "{}\n"})
    ds = read_dataset(path)
    assert len(ds) == 2 and ds.fps == 60.0 and (path / "config.json").read_text() == "{}\n"
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]  # no temporary left behind


def test_not_a_dataset(tmp_path):
    with pytest.raises(BadInput, match="not a dataset directory"):
        read_dataset(tmp_path / "nope")
    (tmp_path / "d" / "meta").mkdir(parents=True)
    with pytest.raises(BadInput, match="no meta/info.json"):
        read_dataset(tmp_path / "d")
    (tmp_path / "d" / "meta" / "info.json").write_text("{\n  bad")
    with pytest.raises(BadInput, match="line 2"):
        read_dataset(tmp_path / "d")
    (tmp_path / "d" / "meta" / "info.json").write_text('{"format": "other"}')
    with pytest.raises(BadInput, match="format"):
        read_dataset(tmp_path / "d")
