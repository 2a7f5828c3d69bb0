"""Benchmark: writing the rollout recording of a 2,000-step run with 1,000 particles per step.

Ours (``blindsearch.viz.rollout_view.record_rollout``: columnar ``send_columns``, one call
per entity for the whole run) against its peer, the row-wise logging most Rerun examples
show (``set_time`` + ``log`` per entity per step), on the same data, in one process, BLAS
pinned to one thread. Reported: wall times, their ratio, the file size, and the time of
the decimated variants (``--particles-every`` / ``--max-particles``).

Run: ``python benchmarks/bench_viz.py [--steps 2000] [--particles 1000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

os.environ.setdefault("RERUN_ANALYTICS", "0")


def make_rollout(root: Path, steps: int, n_particles: int, k: int, rng: np.random.Generator
                 ) -> tuple[Path, object]:
    """A rollout directory like ``blindsearch rollout`` writes, and a K-component model."""
    from blindsearch.control.wam import WamArm
    from blindsearch.models.mixture import GaussianMixture
    from blindsearch.models.model import PolicyModel
    from blindsearch.scene import Scene

    scene = Scene.default()
    s = np.linspace(0, 1, steps)
    tip = np.column_stack([-0.2 + 0.3 * s, -0.3 + 0.5 * s, 0.03 + 0.05 * np.sin(6 * s)])
    arm = WamArm(scene)
    key = np.linspace(0, steps - 1, 9).astype(int)
    qk = []
    for i in key:
        arm.reset(tip[i])
        qk.append(arm.q.copy())
    qk = np.array(qk)
    q = np.column_stack([np.interp(np.arange(steps), key, qk[:, j]) for j in range(7)])
    bel = tip + rng.normal(0, 0.01, tip.shape)
    df = pd.DataFrame({"t": np.arange(steps) / 100.0, "x": tip[:, 0], "y": tip[:, 1],
                       "z": tip[:, 2], "bx": bel[:, 0], "by": bel[:, 1], "bz": bel[:, 2],
                       "err": np.linalg.norm(bel - tip, axis=1), "U": np.linspace(-3, -12, steps),
                       "H_lower": np.linspace(-4, -13, steps),
                       "sigma_max": np.linspace(0.1, 0.005, steps), "ess": 500.0,
                       "u_scaled": np.linspace(1, 0, steps), "reinit": False,
                       "s_corner": 0.0, "s_edge": 0.1, "s_surface": 0.9, "s_air": 0.0,
                       "vx": 0.02, "vy": 0.04, "vz": 0.0, "speed": 0.045,
                       "contact_force": rng.uniform(0, 2, steps),
                       "teleported": np.arange(steps) == steps // 2, "goal_touched": False})
    for j in range(7):
        df[f"q{j}"] = q[:, j]
    df["mode_weights"] = list(rng.dirichlet(np.full(k, 0.1), steps).astype(np.float32))
    run = root / "run_000"
    run.mkdir(parents=True)
    df.to_parquet(run / "trajectory.parquet", index=False)
    (run / "summary.json").write_text(json.dumps({"reached": False}))
    parts = (tip[:, None, :] + rng.normal(0, 0.02, (steps, n_particles, 3))).astype(np.float32)
    w = rng.dirichlet(np.ones(n_particles), steps).astype(np.float32)
    np.savez(run / "particles.npz", t=df["t"].to_numpy(), particles=parts, weights=w)
    means = np.column_stack([rng.standard_normal((k, 3)), rng.uniform(-0.2, 0.2, (k, 3)),
                             rng.uniform(0, 1, (k, 1))])
    cov = np.stack([np.eye(7) * 0.02 for _ in range(k)])
    model = PolicyModel(GaussianMixture(np.full(k, 1.0 / k), means, cov), u_bounds=(-13, 0))
    return root, model


def rowwise(data, out: Path) -> None:
    """The peer: the same entities, logged one step at a time."""
    import rerun as rr

    from blindsearch.viz.arm import ArmKinematics
    from blindsearch.viz.blueprints import rollout_blueprint
    from blindsearch.viz.scene import log_scene, weight_colors

    rec = rr.RecordingStream("bench-rowwise")
    rec.save(out, default_blueprint=rollout_blueprint())
    log_scene(rec, data.scene)
    arm = ArmKinematics(data.scene)
    pos, quat, _ = arm.poses(data.q)
    p = data.particles
    po = p.offsets
    m = data.modes
    mo = np.concatenate([[0], np.cumsum(m.lengths)])
    prow = {int(f): i for i, f in enumerate(p.frames)}
    for k in range(len(data.t)):
        rec.set_time("frame", sequence=k)
        rec.set_time("time", duration=float(data.t[k]))
        rec.log("world/tip", rr.Points3D([data.tip[k]], radii=0.008))
        rec.log("world/belief/x_hat", rr.Points3D([data.x_hat[k]], radii=0.008))
        rec.log("world/belief/error", rr.LineStrips3D([[data.x_hat[k], data.tip[k]]]))
        if k in prow:
            i = prow[k]
            rec.log("world/belief/particles", rr.Points3D(
                p.positions[po[i]:po[i + 1]], colors=weight_colors(p.weights[po[i]:po[i + 1]])))
        s = slice(mo[k], mo[k + 1])
        rec.log("world/policy/modes", rr.Arrows3D(origins=m.origins[s], vectors=m.vectors[s],
                                                  colors=weight_colors(m.weights[s])))
        rec.log("world/policy/command", rr.Arrows3D(origins=[data.tip[k]],
                                                    vectors=[data.command[k]]))
        for b, name in enumerate(arm.bodies):
            rec.log(f"world/arm/{name}", rr.Transform3D(translation=pos[k, b],
                                                       quaternion=quat[k, b]))
        for c in ("U", "H_lower", "err", "sigma_max", "contact_force", "speed"):
            rec.log(f"plots/{c}", rr.Scalars(float(data.columns[c][k])))
        for j in range(4):
            rec.log(f"plots/sensation/{j}", rr.Scalars(float(data.sensation[k, j])))
    rec.flush()
    rec.disconnect()


def measure(steps: int = 2000, particles: int = 1000, components: int = 80, repeat: int = 3
            ) -> dict:
    """Seconds of each repeat for ours and the peer, the decimated variants, file sizes."""
    from blindsearch.scene import Scene
    from blindsearch.viz.rollout_view import read_rollouts, record_rollout, rollout_data

    rng = np.random.default_rng(0)
    with threadpool_limits(1), tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        root, model = make_rollout(tmp / "roll", steps, particles, components, rng)
        # Warm-up (imports, MuJoCo model build) so that neither side pays it.
        record_rollout(root, tmp / "warm.rrd", model=model)
        ours, peer, dec = [], [], {}
        for _ in range(repeat):
            t0 = time.perf_counter()
            record_rollout(root, tmp / "ours.rrd", model=model)
            ours.append(time.perf_counter() - t0)
            runs, _ = read_rollouts(root)
            t0 = time.perf_counter()
            data = rollout_data(runs[0], Scene.default(), model=model)
            t_prep = time.perf_counter() - t0
            t0 = time.perf_counter()
            rowwise(data, tmp / "peer.rrd")
            peer.append(time.perf_counter() - t0 + t_prep)
        for name, kw in {"particles-every 10": {"particles_every": 10},
                         "max-particles 200": {"max_particles": 200}}.items():
            t0 = time.perf_counter()
            record_rollout(root, tmp / "dec.rrd", model=model, **kw)
            dec[name] = (time.perf_counter() - t0, (tmp / "dec.rrd").stat().st_size)
        size = (tmp / "ours.rrd").stat().st_size
        psize = (tmp / "peer.rrd").stat().st_size
    return {"ours": ours, "peer": peer, "decimated": dec, "size": size, "peer_size": psize,
            "ours_s": min(ours), "peer_s": min(peer), "size_mb": size / 1e6, "repeat": repeat}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--components", type=int, default=80)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    r = measure(args.steps, args.particles, args.components, args.repeat)
    ours, peer, dec, size, psize = r["ours"], r["peer"], r["decimated"], r["size"], \
        r["peer_size"]
    o, p = min(ours), min(peer)
    print(f"rollout recording: {args.steps} steps x {args.particles} particles, "
          f"K = {args.components} modes, WAM arm (9 bodies)")
    print(f"  ours (send_columns, incl. reading the run dir): best {o:.2f} s of "
          f"{args.repeat} ({', '.join(f'{x:.2f}' for x in ours)}), file {size / 1e6:.1f} MB")
    print(f"  peer (row-wise rr.log, prepared data given):    best {p:.2f} s "
          f"({', '.join(f'{x:.2f}' for x in peer)}), file {psize / 1e6:.1f} MB")
    print(f"  ratio peer / ours: {p / o:.1f}x")
    for name, (tt, sz) in dec.items():
        print(f"  ours, {name}: {tt:.2f} s, file {sz / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
