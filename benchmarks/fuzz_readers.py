"""The long fuzz run of every reader: the counts the README quotes.

For each reader of ``tests/fuzzing.py`` (Motive CSV, plain CSV and Parquet tables, MCAP of
both channel kinds, C3D, scene and calibration TOML, dataset directories, the authors' ASCII
models, model directories, rollout directories): every systematic mutation plus
``--random`` random mutation programs drawn from a ``numpy.random.Generator`` seeded by
``--seed``, each run through the CLI and classified as *loaded* (exit 0, the output reads
back), *clean* (exit 2, one line naming the file, nothing written) or *other* (anything
else: what the test suite fails on). Readers run in parallel processes (``--workers``).

Usage::

    python benchmarks/fuzz_readers.py [--random 500] [--seed 1] [--workers 2] [--json OUT]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("RERUN_ANALYTICS", "0")
TESTS = str(Path(__file__).resolve().parents[1] / "tests")


def fuzz_reader(name: str, n_random: int, seed: int, timeout: float) -> dict:
    sys.path.insert(0, TESTS)  # in each worker: the mutations live beside the tests
    import fuzzing as fz
    import numpy as np

    target = {t.name: t for t in fz.targets()}[name]
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        base.mkdir()
        target.build(base)
        cases = list(fz.structured_cases(target, base))
        n_structured = len(cases)
        rng = np.random.default_rng([seed, sum(map(ord, name))])

        def draw(n: int) -> int:
            return int(rng.integers(n)) if n > 1 else 0

        cases += [(f"random {i}", fz.random_mutation(target, draw)) for i in range(n_random)]
        counts = {"loaded": 0, "clean": 0, "other": 0}
        others = []
        t0 = time.perf_counter()
        for desc, mutate in cases:
            what, res = fz.run_case(target, base, mutate, timeout=timeout)
            counts[res.outcome] += 1
            if res.outcome == "other":
                others.append({"case": desc, "mutation": what, "detail": res.detail,
                               "stderr": res.stderr.strip()[-300:]})
    return {"reader": name, "structured": n_structured, "random": n_random, **counts,
            "seconds": round(time.perf_counter() - t0, 1), "others": others}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=500, help="random cases per reader")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per case (a hang)")
    ap.add_argument("--only", nargs="*", help="readers whose name contains one of these")
    ap.add_argument("--json", type=Path, help="write the counts here")
    args = ap.parse_args()

    sys.path.insert(0, TESTS)
    import fuzzing as fz
    from joblib import Parallel, delayed

    names = [t.name for t in fz.targets()
             if not args.only or any(o in t.name for o in args.only)]
    rows = Parallel(n_jobs=args.workers)(
        delayed(fuzz_reader)(n, args.random, args.seed, args.timeout) for n in names)
    print("| reader | inputs tried | loaded | clean error (exit 2) | other |")
    print("|---|---:|---:|---:|---:|")
    tot = {"n": 0, "loaded": 0, "clean": 0, "other": 0}
    for r in rows:
        n = r["structured"] + r["random"]
        print(f"| {r['reader']} | {n} | {r['loaded']} | {r['clean']} | {r['other']} |")
        tot["n"] += n
        for k in ("loaded", "clean", "other"):
            tot[k] += r[k]
    print(f"| **all** | {tot['n']} | {tot['loaded']} | {tot['clean']} | {tot['other']} |")
    for r in rows:
        for o in r["others"][:5]:
            print(f"OTHER {r['reader']}: {o}")
    if args.json:
        from blindsearch.outputs import write_json

        write_json(args.json, {"seed": args.seed, "random_per_reader": args.random,
                               "machine": platform.platform(), "readers": rows,
                               "total": tot})


if __name__ == "__main__":
    main()
