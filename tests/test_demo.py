"""``blindsearch demo`` end to end, at a tiny size (the full demo is minutes, not a test)."""

from __future__ import annotations

import json
import os

import pandas as pd
import pytest

from blindsearch.demo import DEMO_CONTROLLERS, DemoSettings, format_table, run_demo

REF = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "reference-models",
                   "chambrier2013", "model_full")


def test_demo_pipeline_tiny(tmp_path):
    tiny = DemoSettings(subjects=2, trials=2, particles=60, k_max=3, runs_per_region=1,
                        time_budget=1.5, belief_every=4)
    ref = REF if os.path.isdir(REF) else None
    lines: list[str] = []
    out = tmp_path / "demo"
    table = run_demo(out, settings=tiny, workers=1, arm="point", reference_model=ref,
                     seed=3, log=lines.append)
    expected = list(DEMO_CONTROLLERS) + (["gmr (authors' model)"] if ref else [])
    assert list(table["controller"]) == expected
    assert (table["runs"] == 4).all()  # one run per start region
    for sub in ("dataset/meta/info.json", "triples.parquet", "model/model.json",
                "summary.csv", "config.json"):
        assert (out / sub).exists(), sub
    for c in DEMO_CONTROLLERS:
        s = pd.read_parquet(out / "rollouts" / c / "summary.parquet")
        assert len(s) == 4 and set(s["start_region"]) == {"front", "left", "right", "above"}
        assert (out / "rollouts" / c / "trajectories.png").exists()
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["settings"]["subjects"] == 2 and cfg["seed"] == 3
    assert cfg["policy_components"] >= 1
    text = format_table(table)
    assert all(c in text for c in DEMO_CONTROLLERS)
    assert any(line.startswith("[4/4]") for line in lines)
    # nothing half-written beside the output
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]


def test_demo_rejects_a_bad_reference_folder(tmp_path):
    from blindsearch.cli import main

    assert main(["demo", "--out", str(tmp_path / "d"), "--reference-model",
                 str(tmp_path)]) == 2
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv", [["demo", "--help"]])
def test_demo_is_a_subcommand(argv, capsys):
    from blindsearch.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    assert "--reference-model" in capsys.readouterr().out
