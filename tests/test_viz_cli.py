"""`blindsearch view` dispatch and its bad-input contract (exit 2, one line, nothing written)."""

from __future__ import annotations

import json

import pytest

from blindsearch.cli import main
from blindsearch.errors import BadInput
from blindsearch.viz.commands import detect_kind


def test_detect_kind(tmp_path):
    (tmp_path / "ds" / "meta").mkdir(parents=True)
    (tmp_path / "ds" / "meta" / "info.json").write_text("{}")
    assert detect_kind(tmp_path / "ds") == "dataset"
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.json").write_text("{}")
    assert detect_kind(tmp_path / "m") == "model"
    (tmp_path / "m" / "gmm.npz").write_bytes(b"")
    assert detect_kind(tmp_path / "m" / "gmm.npz") == "model"
    (tmp_path / "pair.json").write_text(json.dumps({"format": "blindsearch-policy-model"}))
    (tmp_path / "pair.npz").write_bytes(b"")
    assert detect_kind(tmp_path / "pair.npz") == "model"
    (tmp_path / "r" / "run_000").mkdir(parents=True)
    (tmp_path / "r" / "run_000" / "trajectory.parquet").write_bytes(b"")
    assert detect_kind(tmp_path / "r") == "rollout"
    assert detect_kind(tmp_path / "r" / "run_000") == "rollout"
    (tmp_path / "other").mkdir()
    with pytest.raises(BadInput, match="not a dataset"):
        detect_kind(tmp_path / "other")
    with pytest.raises(BadInput, match="no such"):
        detect_kind(tmp_path / "missing")


@pytest.mark.parametrize("extra, msg", [
    ([], "--rrd"),
    (["--rrd", "X", "--particles-every", "0"], "particles-every"),
])
def test_view_bad_arguments_exit_2(tmp_path, capsys, extra, msg):
    extra = [str(tmp_path / "x.rrd") if a == "X" else a for a in extra]
    assert main(["view", str(tmp_path), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]
    assert not (tmp_path / "x.rrd").exists()


def test_view_unknown_path_exit_2(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--rrd", str(tmp_path / "x.rrd")]) == 2
    assert "not a dataset" in capsys.readouterr().err
    assert not (tmp_path / "x.rrd").exists()

