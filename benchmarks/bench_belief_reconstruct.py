"""Reconstruction throughput: 150 scripted demonstrations (~20,000 steps), N = 1000.

The issue's target: at most 60 s wall on this 2-core machine. The machine is shared with
other engineers, so the load average before and after is printed, and the CPU time per
step (which the load affects much less) is reported next to the wall time.

    python benchmarks/bench_belief_reconstruct.py [--workers 2] [--episodes 150] [--kernel gaussian]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from blindsearch.belief.gmm import DEFAULT_KERNEL, KERNELS
from blindsearch.belief.reconstruct import reconstruct_dataset
from blindsearch.belief.scripted import scripted_dataset


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=150)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--fps", type=float, default=20.0)
    ap.add_argument("--keep", type=Path, default=None, help="keep the dataset here")
    ap.add_argument("--kernel", default=DEFAULT_KERNEL, choices=KERNELS,
                    help=f"belief summary (default {DEFAULT_KERNEL})")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ds = args.keep or Path(tmp) / "scripted"
        if not (ds / "meta" / "info.json").exists():
            scripted_dataset(ds, args.episodes, seed=0, fps=args.fps, speed=(0.15, 0.25))
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        df = reconstruct_dataset(ds, Path(tmp) / "triples.parquet",
                                 n_particles=args.particles, seed=0, workers=args.workers,
                                 kernel=args.kernel)
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()
        cfg = json.loads((Path(tmp) / "triples.parquet.config.json").read_text())
    st = cfg["stats"]
    print(json.dumps({
        "episodes": st["episodes"], "steps": st["rows"], "triples": st["triples"],
        "workers": args.workers, "particles": args.particles, "kernel": cfg["params"]["kernel"],
        "wall_s": round(wall, 1), "cpu_s": round(st["cpu_s"], 1),
        "cpu_ms_per_step": round(st["cpu_ms_per_step"], 2),
        "median_err_cm": round(100 * float(df["err"].median()), 2),
        "final_err_cm_p90": round(100 * float(
            df.groupby("episode_index")["err"].last().quantile(0.9)), 2),
        "reinit": st["reinit"], "loadavg_before": load0, "loadavg_after": load1,
    }, indent=1))


if __name__ == "__main__":
    main()
