"""Faults: a command killed midway (SIGKILL), a full disk, a read-only output directory.

Killed: each long command runs as ``python -m blindsearch ...`` with a test hook (a
``sitecustomize`` on ``PYTHONPATH``) that stops it, for good, at one chosen write: right
after a temporary output is complete on disk and before it is renamed. The test waits for
the hook's line on stderr, so it kills a process that is demonstrably writing, at the same
place every time, whatever the machine's speed. Then: nothing under the final name (or the
previous complete output, byte for byte), the killed run's temporary left beside it with
its process id in the name, and a rerun that removes it and gives the data of an
uninterrupted run with the same seed (timings and paths aside).

Full disk / read-only: one line on stderr naming the output and the system's reason, exit
code 1, no traceback, nothing partial left behind.
"""

from __future__ import annotations

import errno
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from blindsearch import outputs
from blindsearch.cli import main

ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg", "RERUN_ANALYTICS": "0"}
ENV.pop("BLINDSEARCH_DEBUG", None)
TIMEOUT = 180  # s: generous, for a loaded 2-core machine; never reached when all is well

SYNTH = ["--subjects", "1", "--trials", "2", "--time-limit", "10", "--workers", "1",
         "--no-plot", "--quiet", "--format", "motive-csv"]
BELIEF = ["--particles", "100", "--workers", "1"]
FIT = ["--k-max", "3", "--restarts", "1", "--workers", "1", "--max-iter", "20",
       "--patience", "1", "--segmentation", "none"]
ROLLOUT = ["--runs", "2", "--arm", "point", "--particles", "60", "--time-budget", "1.5",
           "--workers", "1", "--seed", "5"]

# Stops the command at the first temporary output whose name starts with ".NAME." for
# one of the names in $BLINDSEARCH_TEST_STALL_AT, once it is complete (outputs'
# _publish_mode runs on every temporary just before its rename), and says so on stderr.
HOOK = '''\
import os
import sys
import time

_names = os.environ.get("BLINDSEARCH_TEST_STALL_AT")
if _names:
    import blindsearch.outputs as _outputs

    _publish = _outputs._publish_mode

    def _stall(path, directory=False):
        _publish(path, directory)
        name = os.path.basename(os.fspath(path))
        if any(name.startswith("." + n + ".") for n in _names.split(",")):
            sys.stderr.write("STALLED " + os.fspath(path) + "\\n")
            sys.stderr.flush()
            while True:
                time.sleep(3600)

    _outputs._publish_mode = _stall
'''


@pytest.fixture(scope="module")
def hook_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("hook")
    (d / "sitecustomize.py").write_text(HOOK)
    return d


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """Uninterrupted reference outputs, one per command, chained (in this process)."""
    r = tmp_path_factory.mktemp("ref")
    assert main(["synth", "--out", str(r / "D"), *SYNTH, "--seed", "3"]) == 0
    csvs = sorted(str(p) for p in (r / "D" / "export" / "motive-csv").glob("*.csv"))
    assert len(csvs) == 2
    assert main(["ingest", *csvs, "--out", str(r / "I"), "-q", "--max-gap", "0"]) == 0
    assert main(["belief", str(r / "D"), "--out", str(r / "T.parquet"), *BELIEF,
                 "--seed", "0"]) == 0
    assert main(["fit", str(r / "T.parquet"), "--out", str(r / "M"), *FIT]) == 0
    assert main(["rollout", str(r / "M"), "--out", str(r / "R"), *ROLLOUT]) == 0
    return r


def cli(args, cwd, env=None, preexec_fn=None):
    return subprocess.run([sys.executable, "-m", "blindsearch", *map(str, args)], cwd=cwd,
                          env=env or ENV, capture_output=True, text=True, timeout=TIMEOUT,
                          preexec_fn=preexec_fn)


def children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux /proc)."""
    return [int(c) for t in os.listdir(f"/proc/{pid}/task")
            for c in Path(f"/proc/{pid}/task/{t}/children").read_text().split()]


def running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")  # a zombie has exited


def kill_at(args, cwd, hook_dir, stall_at, before_kill=None):
    """Run ``blindsearch ARGS`` until the hook stops it at ``stall_at``; SIGKILL it there.

    ``before_kill(pid)`` is called just before. Returns (pid, the temporary it was about
    to rename)."""
    env = {**ENV, "BLINDSEARCH_TEST_STALL_AT": stall_at,
           "PYTHONPATH": os.pathsep.join(filter(None, [str(hook_dir),
                                                       ENV.get("PYTHONPATH")]))}
    p = subprocess.Popen([sys.executable, "-m", "blindsearch", *map(str, args)], cwd=cwd,
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    guard = threading.Timer(TIMEOUT, p.kill)  # only if it never gets there
    guard.start()
    lines = []
    try:
        for line in p.stderr:
            lines.append(line)
            if line.startswith("STALLED "):
                if before_kill is not None:
                    before_kill(p.pid)
                os.kill(p.pid, signal.SIGKILL)
                break
        p.wait()
    finally:
        guard.cancel()
        p.stderr.close()
    assert lines and lines[-1].startswith("STALLED "), (
        f"blindsearch {args[0]} ended (rc {p.returncode}) before writing {stall_at}: "
        + "".join(lines))
    assert p.returncode == -signal.SIGKILL
    return p.pid, Path(lines[-1].split(" ", 1)[1].strip())


def snapshot(path: Path) -> dict[str, bytes]:
    """Every file under ``path`` (or ``path`` itself), by relative name, as bytes."""
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(f.relative_to(path)): f.read_bytes() for f in sorted(path.rglob("*"))
            if f.is_file()}


# Timings, and the source's commit (its "-dirty" can change between two runs of a checkout).
TIMING_KEYS = {"wall_s", "cpu_s", "cpu_ms_per_step", "wall_time", "timing", "seconds",
               "git_commit"}
TEMP_NAME = re.compile(r"/\.([^/]+)\.\d+\.[A-Za-z0-9_]+\.tmp(?=/|$)")


def normalise(obj, roots):
    """JSON without timings (and commit), with the run's own directories and temporary
    names masked."""
    if isinstance(obj, dict):
        return {k: normalise(v, roots) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [normalise(v, roots) for v in obj]
    if isinstance(obj, str):
        for r in roots:
            obj = obj.replace(str(r), "<root>")
        return TEMP_NAME.sub(r"/\1", obj)
    return obj


def assert_same_data(a: Path, b: Path, roots):
    """The same files with the same data: frames, arrays, JSON (timings and paths aside)."""
    fa, fb = snapshot(a), snapshot(b)
    assert sorted(fa) == sorted(fb)
    for rel in fa:
        pa, pb = (a / rel, b / rel) if rel else (a, b)
        if pa.suffix == ".parquet":
            x, y = pd.read_parquet(pa), pd.read_parquet(pb)
            drop = [c for c in x.columns if c == "wall_time" or c.startswith("timing_")]
            pd.testing.assert_frame_equal(x.drop(columns=drop), y.drop(columns=drop))
        elif pa.suffix == ".npz":
            with np.load(pa, allow_pickle=False) as x, np.load(pb, allow_pickle=False) as y:
                assert sorted(x.files) == sorted(y.files)
                for k in x.files:
                    np.testing.assert_array_equal(x[k], y[k])
        elif pa.suffix == ".json":
            assert normalise(json.loads(fa[rel]), roots) == normalise(json.loads(fb[rel]),
                                                                       roots), rel
        elif pa.suffix == ".png":
            assert fb[rel][:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert fa[rel] == fb[rel], rel


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def check_killed_temp(pid, temp, parent):
    """The killed run's temporary is what it left, beside the output, named with its pid."""
    assert temp.parent == parent and temp.exists()
    assert f".{pid}." in temp.name


# -- SIGKILL midway -------------------------------------------------------------------------

def test_killed_ingest_leaves_no_dataset_and_a_rerun_completes(tmp_path, ref, hook_dir):
    csvs = sorted((ref / "D" / "export" / "motive-csv").glob("*.csv"))
    args = ["ingest", *csvs, "--out", tmp_path / "I", "-q", "--max-gap", "0"]
    # Killed with the dataset half built: its data written, meta/info.json not yet.
    pid, temp = kill_at(args, tmp_path, hook_dir, "info.json")
    assert temp.name.startswith(".info.json.") and (temp.parent.parent / "data").is_dir()
    dataset_temp = temp.parent.parent
    check_killed_temp(pid, dataset_temp, tmp_path)
    assert not (tmp_path / "I").exists()
    assert listing(tmp_path) == [dataset_temp.name]
    assert main([str(a) for a in args]) == 0
    assert listing(tmp_path) == ["I"]  # the dead run's temporary went with the rerun
    assert_same_data(ref / "I", tmp_path / "I", [ref, tmp_path])


def test_killed_synth_keeps_the_previous_dataset(tmp_path, ref, hook_dir):
    out = tmp_path / "D"
    assert main(["synth", "--out", str(out), *SYNTH, "--seed", "4"]) == 0
    before = snapshot(out)
    args = ["synth", "--out", out, *SYNTH, "--seed", "3"]
    # Killed with the new dataset complete under its temporary name, about to replace it.
    pid, temp = kill_at(args, tmp_path, hook_dir, "D")
    check_killed_temp(pid, temp, tmp_path)
    assert (temp / "config.json").is_file()
    assert snapshot(out) == before  # the seed-4 dataset, byte for byte
    assert listing(tmp_path) == sorted(["D", temp.name])
    assert main([str(a) for a in args]) == 0
    assert listing(tmp_path) == ["D"]
    assert_same_data(ref / "D", out, [ref, tmp_path])


def test_killed_belief_keeps_the_previous_triples(tmp_path, ref, hook_dir):
    out = tmp_path / "T.parquet"
    assert main(["belief", str(ref / "D"), "--out", str(out), *BELIEF, "--seed", "1"]) == 0
    before = snapshot(out), snapshot(Path(f"{out}.config.json"))
    args = ["belief", ref / "D", "--out", out, *BELIEF, "--seed", "0"]
    pid, temp = kill_at(args, tmp_path, hook_dir, "T")
    check_killed_temp(pid, temp, tmp_path)
    assert temp.name.endswith(".tmp.parquet") and len(pd.read_parquet(temp)) > 0
    assert (snapshot(out), snapshot(Path(f"{out}.config.json"))) == before
    assert listing(tmp_path) == sorted(["T.parquet", "T.parquet.config.json", temp.name])
    assert main([str(a) for a in args]) == 0
    assert listing(tmp_path) == ["T.parquet", "T.parquet.config.json"]
    assert_same_data(ref / "T.parquet", out, [ref, tmp_path])
    assert_same_data(ref / "T.parquet.config.json", Path(f"{out}.config.json"),
                     [ref, tmp_path])


def test_killed_fit_leaves_no_model_and_a_rerun_completes(tmp_path, ref, hook_dir):
    args = ["fit", ref / "T.parquet", "--out", tmp_path / "M", *FIT]
    # Killed with the model's arrays and header written, its fit report not yet.
    pid, temp = kill_at(args, tmp_path, hook_dir, "fit_report.json")
    model_temp = temp.parent
    check_killed_temp(pid, model_temp, tmp_path)
    assert (model_temp / "model.json").is_file()
    assert not (tmp_path / "M").exists()
    assert main([str(a) for a in args]) == 0
    assert listing(tmp_path) == ["M"]
    assert_same_data(ref / "M", tmp_path / "M", [ref, tmp_path])


def test_killed_rollout_leaves_no_directory_and_a_rerun_completes(tmp_path, ref, hook_dir):
    shutil.copytree(ref / "M", tmp_path / "M")  # beside it, as in the reference
    args = ["rollout", tmp_path / "M", "--out", tmp_path / "R", *ROLLOUT]
    # Killed after its first run is written, with the second still to come.
    pid, temp = kill_at(args, tmp_path, hook_dir, "summary.json")
    run_dir = temp.parent
    check_killed_temp(pid, run_dir.parent, tmp_path)
    assert run_dir.name == "run_000" and (run_dir / "trajectory.parquet").is_file()
    assert not (run_dir.parent / "run_001").exists()
    assert not (tmp_path / "R").exists()
    assert main([str(a) for a in args]) == 0
    assert listing(tmp_path) == ["M", "R"]
    assert_same_data(ref / "R", tmp_path / "R", [ref, tmp_path])


@pytest.mark.skipif(not Path("/proc/thread-self/children").exists(),
                    reason="needs Linux /proc/PID/task/TID/children to find the workers")
def test_killed_rollout_takes_its_workers_with_it(tmp_path, hook_dir):
    # The worker processes of a pool outlive a SIGKILLed command unless they watch for it:
    # they would go on running its queued runs into its abandoned temporary, then idle.
    args = ["rollout", "--controller", "greedy", "--out", tmp_path / "R", "--runs", "4",
            "--arm", "point", "--particles", "60", "--time-budget", "1.5", "--workers", "2"]
    workers = []
    # A worker stops at its first run's summary; the command is killed meanwhile.
    pid, temp = kill_at(args, tmp_path, hook_dir, "summary.json",
                        before_kill=lambda p: workers.extend(children(p)))
    assert temp.parent.parent.name.startswith(f".R.{pid}.")
    assert len(workers) >= 2
    pause = threading.Event()
    try:
        for _ in range(240):  # up to 2 min; they watch for it every 0.5 s
            if not any(running(w) for w in workers):
                break
            pause.wait(0.5)
        assert not any(running(w) for w in workers), "workers still running"
    finally:
        for w in filter(running, workers):  # whatever the outcome, leave none behind
            os.kill(w, signal.SIGKILL)
    assert not (tmp_path / "R").exists()
    assert len(list(temp.parent.parent.glob("run_*"))) <= 2  # at most the in-flight ones


# -- temporaries of dead writers ------------------------------------------------------------

@pytest.fixture
def pids():
    """A process id that is no longer alive, and a live one (not this process)."""
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    with pytest.raises(ProcessLookupError):
        os.kill(dead.pid, 0)
    yield dead.pid, live.pid
    live.kill()
    live.wait()


def test_temporary_names_carry_the_writers_pid(tmp_path, monkeypatch):
    me = os.getpid()
    with outputs.atomic_path(tmp_path / "a.parquet") as t:
        assert t.name.startswith(f".a.{me}.") and t.name.endswith(".tmp.parquet")
    with outputs.atomic_directory(tmp_path / "d") as t:
        assert t.name.startswith(f".d.{me}.") and t.name.endswith(".tmp")
    seen = []
    real = os.replace

    def spy(src, dst):
        seen.append(Path(src).name)
        return real(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    outputs.atomic_write_text(tmp_path / "b.json", "{}")
    monkeypatch.undo()
    assert seen and seen[0].startswith(f".b.json.{me}.") and seen[0].endswith(".tmp")
    assert listing(tmp_path) == ["a.parquet", "b.json", "d"]


def test_next_write_removes_dead_writers_temporaries_only(tmp_path, pids):
    dead, live = pids
    stale = [f".b.json.{dead}.abcd1234.tmp", f".a.{dead}.abcd1234.tmp.parquet"]
    kept = [f".b.json.{live}.abcd1234.tmp",   # a live writer's
            ".b.json.abcd1234.tmp",           # no pid (an older version's)
            f".a.{dead}.abcd1234.tmp.csv",    # another output's (a.csv)
            f".c.json.{dead}.abcd1234.tmp",   # another output's
            f".b.json.{dead}.abcd1234.tmp~"]  # not a name we make
    for n in stale + kept:
        (tmp_path / n).write_text("partial")
    (tmp_path / f".d.{dead}.abcd1234.tmp").mkdir()
    (tmp_path / f".d.{dead}.abcd1234.tmp" / "f").write_text("partial")
    (tmp_path / f".d.{live}.abcd1234.tmp").mkdir()
    outputs.atomic_write_text(tmp_path / "b.json", "{}")
    with outputs.atomic_path(tmp_path / "a.parquet") as t:
        t.write_bytes(b"x")
    with outputs.atomic_directory(tmp_path / "d") as t:
        (t / "f").write_text("complete")
    assert listing(tmp_path) == sorted(["a.parquet", "b.json", "d", *kept,
                                        f".d.{live}.abcd1234.tmp"])
    assert (tmp_path / "d" / "f").read_text() == "complete"


def test_a_temporary_of_a_temporary_goes_too(tmp_path, pids):
    # synth writes its dataset inside its own temporary directory, and that write is
    # atomic too: killed there, it leaves a temporary of the temporary beside the output
    # (found by benchmarks/fault_injection.py).
    dead, live = pids
    nested = f"..D.{dead}.abcd1234.tmp.{dead}.efgh5678.tmp"
    live_nested = f"..D.{live}.abcd1234.tmp.{live}.efgh5678.tmp"
    for n in (nested, live_nested):
        (tmp_path / n).mkdir()
    with outputs.atomic_directory(tmp_path / "D") as t:
        (t / "f").write_text("complete")
    assert listing(tmp_path) == sorted(["D", live_nested])


def test_a_directory_moved_aside_by_a_killed_run_is_put_back(tmp_path, pids):
    # Without RENAME_EXCHANGE a killed run can stop between its two renames: the previous
    # output is in .d.PID.XXXXXXXX.old/x and d is missing. The next write puts it back
    # first, so that it is still there if that write fails too.
    dead, _ = pids
    old = tmp_path / f".d.{dead}.abcd1234.old"
    (old / "x").mkdir(parents=True)
    (old / "x" / "f").write_text("previous")
    with pytest.raises(RuntimeError), outputs.atomic_directory(tmp_path / "d"):
        raise RuntimeError("this run fails too")
    assert listing(tmp_path) == ["d"] and (tmp_path / "d" / "f").read_text() == "previous"


@pytest.mark.parametrize("exchange", [True, False])
def test_replacing_a_directory_with_and_without_exchange(tmp_path, monkeypatch, exchange):
    d = tmp_path / "d"
    with outputs.atomic_directory(d) as t:
        (t / "f").write_text("one")
    if not exchange:
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    with outputs.atomic_directory(d) as t:
        (t / "f").write_text("two")
    assert listing(tmp_path) == ["d"] and (d / "f").read_text() == "two"


# -- full disk, read-only ---------------------------------------------------------------------

def one_error_line(r, command, path, reason):
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines == [f"blindsearch {command}: error: cannot write {path}: {reason}"]


def fsize_limit(nbytes):
    def preexec():  # Python ignores SIGXFSZ, so a longer write fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return preexec


def test_file_size_limit_synth(tmp_path):
    out = tmp_path / "D"
    r = cli(["synth", "--out", out, *SYNTH, "--seed", "3"], tmp_path,
            preexec_fn=fsize_limit(8192))  # its data file is ~35 kB
    one_error_line(r, "synth", out, os.strerror(errno.EFBIG))
    assert listing(tmp_path) == []


def test_file_size_limit_belief_keeps_the_previous_triples(tmp_path, ref):
    out = tmp_path / "T.parquet"
    shutil.copy(ref / "T.parquet", out)
    before = snapshot(out)
    r = cli(["belief", ref / "D", "--out", out, *BELIEF, "--seed", "1"], tmp_path,
            preexec_fn=fsize_limit(8192))  # ~40 kB of triples
    one_error_line(r, "belief", out, os.strerror(errno.EFBIG))
    assert listing(tmp_path) == ["T.parquet"] and snapshot(out) == before


def _mount_tmpfs(d: Path, options: str) -> str | None:
    """Mount a tmpfs at ``d``; None, or why it cannot be done here."""
    if os.geteuid() != 0:
        return "needs root to mount a tmpfs"
    if shutil.which("mount") is None:
        return "no mount command"
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}"
    return None


@pytest.fixture
def mounted(tmp_path):
    """Mount a tmpfs with the given options at tmp_path/mnt (skips where impossible)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    done = []

    def mount(options):
        why = _mount_tmpfs(mnt, options)
        if why:
            pytest.skip(why)
        done.append(mnt)
        return mnt

    yield mount
    for m in done:
        subprocess.run(["umount", str(m)], check=True)


def test_full_disk_synth(mounted, tmp_path):
    mnt = mounted("size=16k")  # a tmpfs of four pages: the dataset does not fit
    out = mnt / "D"
    r = cli(["synth", "--out", out, *SYNTH, "--seed", "3"], tmp_path)
    one_error_line(r, "synth", out, os.strerror(errno.ENOSPC))
    assert listing(mnt) == []


@pytest.fixture
def read_only_dir(tmp_path, mounted):
    """A directory this process cannot write in: mode 0555, or (root ignores modes) a
    read-only tmpfs. Yields (directory, the errno a write there gives)."""
    if os.geteuid() == 0:
        yield mounted("ro,size=1m"), errno.EROFS
        return
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    yield d, errno.EACCES
    d.chmod(0o755)


@pytest.mark.parametrize("command", ["belief", "ingest"])
def test_read_only_output_directory(read_only_dir, tmp_path, ref, command):
    d, err = read_only_dir
    if command == "belief":
        out = d / "T.parquet"
        args = ["belief", ref / "D", "--out", out, *BELIEF]
    else:
        out = d / "sub" / "I"  # its directory cannot be made either
        csvs = sorted((ref / "D" / "export" / "motive-csv").glob("*.csv"))
        args = ["ingest", *csvs, "--out", out, "-q", "--max-gap", "0"]
    r = cli(args, tmp_path)
    one_error_line(r, command, out, os.strerror(err))
    assert listing(d) == []


def test_write_errors_name_the_outermost_output(tmp_path):
    # Inside a directory output, a failing nested file is reported as the directory.
    d = tmp_path / "d"
    with pytest.raises(outputs.CannotWrite) as e, outputs.atomic_directory(d) as t:
        with outputs.atomic_path(t / "f.parquet"):
            raise OSError(errno.ENOSPC, "pyarrow's long message about it")
    assert e.value.filename == str(d) and e.value.strerror == os.strerror(errno.ENOSPC)
    # A permission error on something the writer reads is not this output's.
    with pytest.raises(PermissionError) as e2, outputs.atomic_directory(d):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "input"))
    assert not isinstance(e2.value, outputs.CannotWrite)
    assert listing(tmp_path) == []


def test_triples_config_from_another_run_is_refused(tmp_path):
    """belief writes the triples, then their config: a kill between the two renames leaves
    new triples beside the previous run's config, which the recorded digest exposes."""
    import hashlib
    import json

    import pandas as pd

    from blindsearch.errors import BadInput
    from blindsearch.viz.belief_replay import read_triples_config

    triples = tmp_path / "t.parquet"
    pd.DataFrame({"x": [1.0, 2.0]}).to_parquet(triples)
    digest = hashlib.sha256(triples.read_bytes()).hexdigest()
    cfg = tmp_path / "t.parquet.config.json"
    cfg.write_text(json.dumps({"seed": 1, "params": {}, "output_sha256": digest}))
    assert read_triples_config(triples)["seed"] == 1
    pd.DataFrame({"x": [3.0]}).to_parquet(triples)  # the next run's triples, old config
    with pytest.raises(BadInput, match="output_sha256"):
        read_triples_config(triples)


def test_a_half_deleted_previous_output_is_never_moved_back(tmp_path, pids):
    # After the new output is in place the old one leaves its restorable name (x) before
    # it is deleted: a kill during the deletion leaves 'gone', which is only removed.
    dead, _ = pids
    old = tmp_path / f".d.{dead}.abcd1234.old"
    (old / "gone").mkdir(parents=True)
    (old / "gone" / "f").write_text("half deleted")
    with pytest.raises(RuntimeError), outputs.atomic_directory(tmp_path / "d"):
        raise RuntimeError("this run fails")
    assert listing(tmp_path) == []


def test_tasks_run_in_the_command_itself_when_there_is_no_pool(tmp_path):
    # joblib falls back to running tasks in the calling process (JOBLIB_MULTIPROCESSING=0,
    # a daemonic caller): the parent watch must not take that for a dead parent.
    code = ("from blindsearch.parallel import map_tasks\n"
            "print(map_tasks(abs, [(-1,), (-2,), (-3,)], workers=2))\n")
    r = subprocess.run([sys.executable, "-c", code], env={**ENV, "JOBLIB_MULTIPROCESSING": "0"},
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0 and r.stdout.strip() == "[1, 2, 3]", r.stderr


def test_an_unreadable_input_is_bad_input_not_a_write_failure(tmp_path, monkeypatch, capsys):
    import blindsearch.ingest.files as files

    src = tmp_path / "take.csv"
    src.write_text("t,x,y,z\n0,0,0,0\n")

    def denied(path, *a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(files, "read_recording", denied)
    assert main(["ingest", str(src), "--out", str(tmp_path / "I"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"blindsearch ingest: error: {src}: Permission denied"]
    assert not (tmp_path / "I").exists()
