"""``python -m benchmarks [--quick] [--only G,...] [--skip G,...] [--baseline REV] [--list]``:
run the benchmark groups and regenerate ``benchmarks/RESULTS.md`` (see
:mod:`benchmarks.suite`)."""

from __future__ import annotations

import os

# One BLAS thread in every benchmark, set before numpy is first imported (lessons.md).
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("RERUN_ANALYTICS", "0")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

from benchmarks import suite  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    ap.add_argument("--quick", action="store_true",
                    help="every group at a reduced size (its figures are kept apart)")
    ap.add_argument("--only", default=None, metavar="G,...", help="run only these groups")
    ap.add_argument("--skip", default="", metavar="G,...", help="leave these groups out")
    ap.add_argument("--list", action="store_true", help="list the groups and their bars")
    ap.add_argument("--results", type=Path, default=suite.HERE / "results.json",
                    help="the measurements (default benchmarks/results.json)")
    ap.add_argument("--markdown", type=Path, default=suite.HERE / "RESULTS.md",
                    help="the table regenerated from them (default benchmarks/RESULTS.md)")
    ap.add_argument("--log-dir", type=Path, default=None,
                    help="each group's full output (default: a temporary directory)")
    ap.add_argument("--render", action="store_true",
                    help="only regenerate the markdown from the results")
    ap.add_argument("--baseline", default=None, metavar="REV",
                    help="also run the reconstruction and fit benchmarks on commit REV's "
                         "code, alternated with this commit's (the ratio rows)")
    args = ap.parse_args()
    if args.list:
        for g in suite.GROUPS.values():
            print(f"{g.name:18s} {g.minutes[0]:>5g} / {g.minutes[1]:<5g} min  {g.what}")
            for b in suite.bars_of(g.name):
                print(f"{'':18s} - {b}: {suite.BARS[b].target}")
        return 0
    names = list(suite.GROUPS) if args.only is None else [
        n.strip() for n in args.only.split(",") if n.strip()]
    skip = {n.strip() for n in args.skip.split(",") if n.strip()}
    bad = [n for n in [*names, *skip] if n not in suite.GROUPS]
    if bad:
        print(f"python -m benchmarks: unknown group '{bad[0]}' (known: "
              f"{', '.join(suite.GROUPS)})", file=sys.stderr)
        return 2
    names = [n for n in names if n not in skip]
    results = suite.load_results(args.results)
    with contextlib.ExitStack() as stack:
        if args.baseline is not None and not args.render:
            try:
                suite.BASELINE = stack.enter_context(suite.baseline_tree(args.baseline))
            except ValueError as e:
                print(f"python -m benchmarks: {e}", file=sys.stderr)
                return 2
        _run(args, names, results)
    suite.write_atomic(args.markdown, suite.render(results))
    print(f"wrote {args.markdown}", file=sys.stderr)
    return 0


def _run(args: argparse.Namespace, names: list[str], results: dict) -> None:
    if not args.render:
        log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="benchmarks-"))
        log_dir.mkdir(parents=True, exist_ok=True)
        est = sum(suite.GROUPS[n].minutes[0 if args.quick else 1] for n in names)
        print(f"# {len(names)} groups{' (quick)' if args.quick else ''}, about {est:g} min on "
              f"2 cores; logs in {log_dir}", file=sys.stderr)
        for i, name in enumerate(names, 1):
            g = suite.GROUPS[name]
            print(f"[{i}/{len(names)}] {name}: {g.what} ...", file=sys.stderr, flush=True)
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            try:
                measured = g.run(args.quick, log_dir / f"{name}.log")
            except Exception as e:  # noqa: BLE001 - a failed group is a row, not a stop
                with (log_dir / f"{name}.log").open("a") as f:
                    f.write(traceback.format_exc())
                suite.error_entry(results, name, args.quick, f"{type(e).__name__}: {e}")
                print(f"    failed: {type(e).__name__}: {e}", file=sys.stderr)
            else:
                sec = time.perf_counter() - t0
                suite.record(results, name, args.quick, measured, sec,
                             (load0, os.getloadavg()[0]))
                for bar_id, m in measured.items():
                    met = suite.BARS[bar_id].met(m.value) if m.judged else None
                    verdict = {True: "met", False: "NOT met", None: "-"}[met]
                    print(f"    {bar_id}: {m.shown} ({suite.BARS[bar_id].target}: {verdict})",
                          file=sys.stderr)
                print(f"    {sec:.0f} s", file=sys.stderr, flush=True)
            # after every group: an interrupted run keeps what it measured
            suite.write_atomic(args.results, suite.dump(results))
            suite.write_atomic(args.markdown, suite.render(results))


if __name__ == "__main__":
    sys.exit(main())
