"""SIGKILL every long command at every write, and at random times: the counts the README quotes.

For each of ``ingest``, ``synth``, ``belief``, ``fit``, ``rollout`` and ``export``, with no
earlier output and over an earlier complete one (another seed), the command runs as
``python -m blindsearch`` and is killed

* at each of its atomic writes in turn (a ``sitecustomize`` hook stops it at the k-th
  temporary output, complete and about to be renamed), and
* ``--random`` times at a uniformly random moment of its uninterrupted run time.

After each kill: under the final name there is nothing or the earlier output, byte for byte;
nothing else but hidden temporaries beside it; and a rerun exits 0, removes the dead run's
temporaries and gives the data of an uninterrupted run (``tests/test_faults.py``'s
comparison: frames, arrays, JSON, timings and paths aside). Each kill counts as *clean*
when all of that holds, else *other*.

Usage::

    python benchmarks/fault_injection.py [--random 5] [--seed 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("RERUN_ANALYTICS", "0")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

# Stop at the N-th completed temporary ($BLINDSEARCH_FAULT_AT), or count them into
# $BLINDSEARCH_FAULT_COUNT: outputs._publish_mode runs on each just before its rename.
HOOK = '''\
import os, sys, time
_at = os.environ.get("BLINDSEARCH_FAULT_AT")
_count = os.environ.get("BLINDSEARCH_FAULT_COUNT")
if _at or _count:
    import blindsearch.outputs as _o
    _publish = _o._publish_mode
    _n = [0]
    def _hook(path, directory=False):
        _publish(path, directory)
        _n[0] += 1
        if _count:
            with open(_count, "a") as f:
                f.write(os.fspath(path) + "\\n")
        if _at and _n[0] == int(_at):
            sys.stderr.write("STALLED\\n"); sys.stderr.flush()
            while True:
                time.sleep(3600)
    _o._publish_mode = _hook
'''


def quiet_main(args: list[str]) -> int:
    from blindsearch.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main([str(a) for a in args])


def commands(ref: Path) -> dict[str, tuple]:
    """name -> (args for OUT and seed, output name, the files it writes beside OUT)."""
    from test_faults import BELIEF, FIT, ROLLOUT, SYNTH

    csvs = sorted((ref / "D" / "export" / "motive-csv").glob("*.csv"))
    return {
        "ingest": (lambda out, s: ["ingest", *csvs[s % 2:], "--out", out, "-q",
                                   "--max-gap", "0"], "I", ()),
        "synth": (lambda out, s: ["synth", "--out", out, *SYNTH, "--seed", s], "D", ()),
        "belief": (lambda out, s: ["belief", ref / "D", "--out", out, *BELIEF, "--seed", s],
                   "T.parquet", ("T.parquet.config.json",)),
        "fit": (lambda out, s: ["fit", ref / ("T.parquet" if s == 3 else "T4.parquet"),
                                "--out", out, *FIT], "M", ()),
        "rollout": (lambda out, s: ["rollout", ref / "M", "--out", out, *ROLLOUT[:-1], s],
                    "R", ()),
        "export": (lambda out, s: ["export", ref / ("D" if s == 3 else "D4"), "--format",
                                   "mcap", "--out", out], "X", ()),
    }


def build_ref(ref: Path) -> None:
    from test_faults import BELIEF, FIT, SYNTH

    for seed, d in ((3, "D"), (4, "D4")):
        assert quiet_main(["synth", "--out", ref / d, *SYNTH, "--seed", seed]) == 0
    assert quiet_main(["belief", ref / "D", "--out", ref / "T.parquet", *BELIEF,
                       "--seed", "3"]) == 0
    assert quiet_main(["belief", ref / "D", "--out", ref / "T4.parquet", *BELIEF,
                       "--seed", "4"]) == 0
    assert quiet_main(["fit", ref / "T.parquet", "--out", ref / "M", *FIT]) == 0


def mixed_refused(name: str, case: Path) -> bool:
    """A kill between a two-file output's renames (belief: triples, then their config)
    leaves a mixed pair; the reader must refuse it rather than use the wrong settings."""
    if name != "T.parquet":
        return False
    from blindsearch.errors import BadInput
    from blindsearch.viz.belief_replay import read_triples_config

    try:
        read_triples_config(case / name)
    except BadInput:
        return True
    return False


def one_kill(spec, ref: Path, hook: Path, work: Path, prior: bool, at: int | None,
             delay: float | None) -> tuple[str, str]:
    from test_faults import assert_same_data, snapshot

    make, name, beside = spec
    case = Path(tempfile.mkdtemp(dir=work))
    out = case / name
    if prior:
        assert quiet_main(make(out, 4)) == 0
    before = {n: snapshot(case / n) for n in (name, *beside) if (case / n).exists()}
    env = {**os.environ, "PYTHONPATH": str(hook)}
    if at is not None:
        env["BLINDSEARCH_FAULT_AT"] = str(at)
    p = subprocess.Popen([sys.executable, "-m", "blindsearch", *map(str, make(out, 3))],
                         cwd=case, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    try:
        if at is not None:
            for line in p.stderr:
                if line.startswith("STALLED"):
                    break
        else:
            time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
    finally:
        p.stderr.close()
    if p.returncode != -signal.SIGKILL:
        shutil.rmtree(case)
        return "finished first", ""  # not a fault: the run ended before the kill
    try:
        states = {}
        for n in (name, *beside):
            now = snapshot(case / n) if (case / n).exists() else None
            if now == before.get(n):
                states[n] = "old"
                continue
            try:  # a complete new output under its final name is fine too
                assert_same_data(ref / "uninterrupted" / n, case / n,
                                 [ref / "uninterrupted", case, ref])
                states[n] = "new"
            except (AssertionError, FileNotFoundError, ValueError, OSError):
                return "other", f"{n} is neither the old output nor a complete new one"
        if len(set(states.values())) > 1 and not mixed_refused(name, case):
            return "other", f"a mix of old and new files is not detected: {states}"
        visible = sorted(x.name for x in case.iterdir() if not x.name.startswith("."))
        if not set(visible) <= {name, *beside}:
            return "other", f"visible after the kill: {visible}"
        if quiet_main(make(out, 3)) != 0:
            return "other", "rerun failed"
        left = sorted(x.name for x in case.iterdir() if x.name.startswith("."))
        if left:
            return "other", f"left after the rerun: {left}"
        for n in (name, *beside):
            assert_same_data(ref / "uninterrupted" / n, case / n,
                             [ref / "uninterrupted", case, ref])
        return "clean", ""
    except AssertionError as e:
        return "other", f"rerun differs: {str(e)[:200]}"
    finally:
        shutil.rmtree(case, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=5, help="random-time kills per scenario")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", nargs="*", help="commands to run (default: all)")
    ap.add_argument("--json", type=Path, help="write the counts here")
    args = ap.parse_args()
    import numpy as np

    rng = np.random.default_rng(args.seed)
    root = Path(tempfile.mkdtemp(prefix="faults-"))
    ref, hook, work = root / "ref", root / "hook", root / "work"
    for d in (ref, hook, work):
        d.mkdir()
    (hook / "sitecustomize.py").write_text(HOOK)
    build_ref(ref)
    rows = []
    for cmd, spec in commands(ref).items():
        if args.only and cmd not in args.only:
            continue
        make, name, beside = spec
        # The uninterrupted run: its writes counted, its time measured, its data kept.
        (ref / "uninterrupted").mkdir(exist_ok=True)
        counter = root / f"{cmd}.writes"
        env = {**os.environ, "PYTHONPATH": str(hook), "BLINDSEARCH_FAULT_COUNT": str(counter)}
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "blindsearch",
                        *map(str, make(ref / "uninterrupted" / name, 3))],
                       env=env, check=True, capture_output=True, cwd=ref / "uninterrupted")
        wall = time.perf_counter() - t0
        writes = len(counter.read_text().splitlines())
        counts = {"clean": 0, "other": 0, "finished first": 0}
        others = []
        for prior in (False, True):
            cases = [(k, None) for k in range(1, writes + 1)]
            cases += [(None, float(rng.uniform(0.2, wall))) for _ in range(args.random)]
            for at, delay in cases:
                outcome, detail = one_kill(spec, ref, hook, work, prior, at, delay)
                counts[outcome] += 1
                if outcome == "other":
                    others.append({"prior": prior, "at_write": at, "delay_s": delay,
                                   "detail": detail})
        rows.append({"command": cmd, "writes": writes, "run_s": round(wall, 1), **counts,
                     "others": others})
        print(f"{cmd}: {writes} writes, {wall:.1f} s; {counts}", flush=True)
        for o in others[:5]:
            print("   OTHER", o, flush=True)
    print("| command | writes | kills (at each write + random times, x2: fresh and over an "
          "earlier output) | clean | other |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        n = r["clean"] + r["other"]
        print(f"| {r['command']} | {r['writes']} | {n} | {r['clean']} | {r['other']} |")
    if args.json:
        from blindsearch.outputs import write_json

        write_json(args.json, {"seed": args.seed, "random_per_scenario": args.random,
                               "machine": platform.platform(), "commands": rows})
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
