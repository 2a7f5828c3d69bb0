"""Rollout view: arm FK against the simulated arm, recording read back and verified."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from blindsearch.scene import Scene
from blindsearch.viz.blueprints import rollout_blueprint
from blindsearch.viz.recording import read_index, read_summary
from blindsearch.viz.rollout_view import policy_modes, read_rollouts, record_rollout

try:
    from viz_helpers import assert_blueprint_shows, assert_verified, rerun_cli  # noqa: F401
except ImportError:  # tests/ as a package
    from tests.viz_helpers import (  # noqa: F401
        assert_blueprint_shows,
        assert_verified,
        rerun_cli,
    )

N = 40
TELEPORT_AT = 25


def _wam_q(tips: np.ndarray) -> np.ndarray:
    from blindsearch.control.wam import WamArm

    arm = WamArm(Scene.default())
    qs = []
    for p in tips:
        arm.reset(p)
        assert np.allclose(arm.tip_position(), p, atol=1e-4)
        qs.append(arm.q.copy())
    return np.array(qs)


def _trajectory(rng: np.random.Generator, with_q: bool) -> pd.DataFrame:
    t = np.arange(N) / 100.0
    tip = np.column_stack([np.linspace(-0.2, -0.1, N), np.linspace(-0.1, 0.1, N),
                           np.full(N, 0.03)])
    tip[TELEPORT_AT + 1:] += np.array([0.1, 0.05, 0.0])  # the jump
    bel = tip.copy()
    bel[TELEPORT_AT + 1:] -= np.array([0.1, 0.05, 0.0])  # the belief does not know
    df = pd.DataFrame({"t": t, "x": tip[:, 0], "y": tip[:, 1], "z": tip[:, 2],
                       "bx": bel[:, 0], "by": bel[:, 1], "bz": bel[:, 2],
                       "err": np.linalg.norm(bel - tip, axis=1),
                       "U": np.linspace(-3, -10, N), "H_lower": np.linspace(-4, -11, N),
                       "sigma_max": np.linspace(0.1, 0.005, N), "ess": 500.0,
                       "u_scaled": np.linspace(1, 0, N), "reinit": False,
                       "s_corner": 0.0, "s_edge": 0.0, "s_surface": 1.0, "s_air": 0.0,
                       "vx": 0.02, "vy": 0.04, "vz": 0.0, "speed": 0.045,
                       "contact_force": rng.uniform(0, 2, N),
                       "teleported": np.arange(N) == TELEPORT_AT, "goal_touched": False})
    qs = _wam_q(tip[[0, N // 2, -1]]) if with_q else np.full((3, 7), np.nan)
    q = qs[np.minimum(np.arange(N) * 3 // N, 2)]
    for i in range(7):
        df[f"q{i}"] = q[:, i]
    df["mode_weights"] = [np.array([0.7, 0.3, 0.0]) if i % 2 else np.zeros(0) for i in range(N)]
    return df


def _model():
    from blindsearch.models.mixture import GaussianMixture
    from blindsearch.models.model import PolicyModel

    rng = np.random.default_rng(5)
    means = np.column_stack([rng.standard_normal((3, 3)), rng.uniform(-0.2, 0.2, (3, 3)),
                             rng.uniform(0, 1, (3, 1))])
    cov = np.stack([np.eye(7) * 0.05 + 0.01 for _ in range(3)])
    return PolicyModel(GaussianMixture(np.array([0.5, 0.3, 0.2]), means, cov),
                       u_bounds=(-12.0, 2.0))


@pytest.fixture(scope="module")
def rollout_dir(tmp_path_factory):
    rng = np.random.default_rng(0)
    d = tmp_path_factory.mktemp("rollouts") / "gmr"
    for r, with_q in enumerate((True, False)):
        run = d / f"run_{r:03d}"
        run.mkdir(parents=True)
        _trajectory(rng, with_q).to_parquet(run / "trajectory.parquet", index=False)
        (run / "summary.json").write_text(json.dumps({"reached": r == 0}))
    # Particles recorded every 5th step, 200 of them.
    pt = np.arange(0, N, 5) / 100.0
    parts = rng.normal(0, 0.05, (len(pt), 200, 3)).astype(np.float32)
    w = rng.dirichlet(np.ones(200), len(pt)).astype(np.float32)
    np.savez(d / "run_000" / "particles.npz", t=pt, particles=parts, weights=w)
    (d / "config.json").write_text(json.dumps({"controller": "gmr"}))
    return d


def test_arm_fk_matches_simulated_tip():
    from blindsearch.control.wam import WamArm
    from blindsearch.viz.arm import ArmKinematics

    scene = Scene.default()
    arm = WamArm(scene)
    kin = ArmKinematics(scene)
    for p in ([-0.15, 0.1, 0.04], [0.0, -0.2, 0.1]):
        arm.reset(np.array(p))
        _, _, tip = kin.poses(arm.q)
        np.testing.assert_allclose(tip[0], arm.tip_position(), atol=1e-9)


def test_rollout_recording(rollout_dir, tmp_path, rerun_cli):
    out = tmp_path / "rollout.rrd"
    model = _model()
    record_rollout(rollout_dir, out, run=0, model=model, max_particles=50, particles_every=2)
    s = read_summary(out)
    for ent in ("/world/tip", "/world/belief/x_hat", "/world/belief/error",
                "/plots/belief/entropy/U", "/plots/contact/force", "/plots/belief/error/err",
                "/world/policy/command", "/plots/sensation/surface"):
        assert s.rows[ent] == N, ent
        assert s.timelines[ent] == {"frame", "time"}, ent
    t = np.arange(N) / 100.0
    np.testing.assert_allclose(read_index(out, "/world/arm/link3", "time"), t, atol=1e-9)
    np.testing.assert_array_equal(read_index(out, "/plots/contact/force", "frame"),
                                  np.arange(N))
    # 8 recorded clouds, every 2nd kept -> 4 rows of 50 particles, at the clouds' own times.
    assert s.rows["/world/belief/particles"] == 4
    assert s.instances[("/world/belief/particles", "Points3D:positions")] == 200
    np.testing.assert_allclose(read_index(out, "/world/belief/particles", "time"),
                               np.arange(0, N, 10) / 100.0, atol=1e-9)
    # Arm: one pose per step for each moving body, static geoms below them.
    for body in ("link1", "link7", "probe"):
        assert s.rows[f"/world/arm/{body}"] == N
    assert any(e.startswith("/world/arm/probe/geom_") for e in s.static_rows)
    # Modes: one row per step; instances = weights >= 0.05 (logged ones where K=3 given).
    assert s.rows["/world/policy/modes"] == N
    tr = read_rollouts(rollout_dir)[0][0].trajectory
    ref = policy_modes(model, tr[["bx", "by", "bz"]].to_numpy(), tr["u_scaled"].to_numpy(),
                       [np.asarray(w) for w in tr["mode_weights"]])
    odd = np.arange(N) % 2 == 1
    assert np.all(ref.lengths[odd] == 2)  # the logged weights (0.7, 0.3, 0) are used
    assert s.instances[("/world/policy/modes", "Arrows3D:vectors")] == ref.lengths.sum()
    # The teleport: one arrow, one marker on U, one warning among the events.
    assert s.rows["/world/events/teleport"] == 1
    assert s.rows["/plots/belief/entropy/teleport"] == 1
    assert s.rows["/log/events"] == 2  # teleport + goal reached
    assert s.instances[("/world/runs", "LineStrips3D:strips")] == 2
    assert_blueprint_shows(rollout_blueprint(), s)
    assert_verified(rerun_cli, out)


def test_point_probe_run_has_no_arm(rollout_dir, tmp_path, rerun_cli):
    out = tmp_path / "probe.rrd"
    record_rollout(rollout_dir, out, run=1)
    s = read_summary(out)
    assert not any(e.startswith("/world/arm") for e in s.entities)
    assert "/world/policy/modes" not in s.entities  # no model: no modes
    assert "/world/belief/particles" not in s.entities
    assert s.rows["/world/tip"] == N
    assert s.rows["/log/events"] == 1  # teleport only (not reached)
    assert_verified(rerun_cli, out)


def test_bad_rollout_inputs(tmp_path):
    from blindsearch.errors import BadInput

    with pytest.raises(BadInput, match="not a rollout directory"):
        record_rollout(tmp_path, tmp_path / "x.rrd")
    (tmp_path / "run_000").mkdir()
    (tmp_path / "run_000" / "trajectory.parquet").write_text("not parquet")
    with pytest.raises(BadInput, match="cannot read trajectory"):
        record_rollout(tmp_path, tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()


def test_view_of_a_real_rollout_directory(tmp_path, rerun_cli):
    """The control loop's own output (run_rollouts, point probe) opens in the rollout view."""
    from blindsearch.control import run_rollouts

    out = tmp_path / "greedy"
    run_rollouts(None, "greedy", 1, out, start_region="front", seed=3, arm="point",
                 teleport={"target": (-0.1, 0.1, 0.04), "at_time": 0.5},
                 episode={"time_budget": 1.5, "n_particles": 200, "record_particles": 50},
                 plot=False)
    runs, config = read_rollouts(out)
    tr = runs[0].trajectory
    n = len(tr)
    rrd = tmp_path / "real.rrd"
    record_rollout(out, rrd, max_particles=20)
    s = read_summary(rrd)
    assert s.rows["/world/tip"] == n
    assert s.rows["/plots/belief/entropy/U"] == n
    assert not any(e.startswith("/world/arm") for e in s.entities)  # the point probe
    assert s.rows["/world/events/teleport"] == int(tr["teleported"].sum()) == 1
    m = len(runs[0].particles["t"])  # every 10th belief step (the loop's default)
    assert m > 0
    assert s.rows["/world/belief/particles"] == m
    assert s.instances[("/world/belief/particles", "Points3D:positions")] == 20 * m
    assert_verified(rerun_cli, rrd)


def test_record_demo_writes_every_view(rollout_dir, tmp_path, rerun_cli):
    """The demo's entry point: one recording (and PNG) per view it is given."""
    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.ingest.dataset import EpisodeRecord, write_dataset
    from blindsearch.viz import record_demo

    try:
        from blindsearch.models import save
    except ImportError:
        from blindsearch.models.files import save
    t = np.arange(30) / 20.0
    frames = pd.DataFrame({"t": t, "x": -0.2 + 0.05 * t, "y": 0.0 * t,
                           "z": np.maximum(0.1 - 0.1 * t, 0.03)})
    ds = write_dataset(tmp_path / "ds", [EpisodeRecord(frames, {"start_region": "front"})],
                       fps=20.0, scene=Scene.default())
    triples = tmp_path / "triples.parquet"
    reconstruct_dataset(ds, triples, n_particles=100, seed=0)
    model = save(_model(), tmp_path / "model")
    out = tmp_path / "viz"
    paths = record_demo(out, dataset=ds, triples=triples, model=model,
                        rollout_dirs=[rollout_dir], max_particles=30)
    assert [p.name for p in paths] == ["dataset.rrd", "model.rrd", "rollout_gmr.rrd"]
    for p in paths:
        assert p.with_suffix(".png").is_file()
        assert read_summary(p).n_blueprints == 1
        assert_verified(rerun_cli, p)
    s = read_summary(out / "dataset.rrd")
    assert s.rows["/world/belief/particles"] == 30
    # The rollout's modes come from the demo's model.
    assert "/world/policy/modes" in read_summary(out / "rollout_gmr.rrd").entities
