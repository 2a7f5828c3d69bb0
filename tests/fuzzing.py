"""Fuzzing every reader through the CLI: valid fixtures, mutations of them, and the contract.

The contract (``blindsearch.cli``): an input either **loads** (exit 0, and the output reads
back as valid) or fails **cleanly** (exit 2, exactly one line on stderr,
``blindsearch CMD: error: ...`` naming the file at fault, and nothing left under the
output's name, not even a hidden temporary sibling). Anything else (a traceback, exit 1, a
multi-line message, an exception escaping ``main``, a hang, an output left behind by a
failure, an output that does not read back) is **other**, and a test failure.

A *target* is one reader as a user meets it: how to build a valid input (:meth:`Target.build`,
a directory of files), the command that reads it, the files a mutation may touch and how
(text lines, CSV cells, JSON trees, Parquet tables, ``.npz`` arrays, raw bytes), and how to
check a loaded output. A *mutation* is a function ``(data, draw) -> data`` where
``draw(n)`` returns an integer in ``[0, n)``: the same mutators run under Hypothesis
(``draw`` from ``st.integers``, so failures shrink) in the test suite and under a seeded
``numpy.random.Generator`` in ``benchmarks/fuzz_readers.py``, the longer run whose counts
the README quotes. :func:`structured_cases` adds the systematic ones: truncation after every
line of a text file, every JSON key deleted, every Parquet column dropped or made text.

Cases run in-process (``cli.main``), with warnings recorded rather than printed and a
per-case limit (``SIGALRM``, 120 s: a case takes milliseconds, so only a hang reaches it)
that counts a hang as *other*.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import signal
import tempfile
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

Draw = Callable[[int], int]
Mutator = Callable[[bytes, Draw], bytes]

FIXTURES = Path(__file__).parent / "fixtures"
SHARED = Path(__file__).resolve().parents[2] / "shared"

#: Cell and field values a user's file can hold by accident (or on purpose).
WEIRD_TEXT = ("", " ", "nan", "NaN", "inf", "-inf", "1e308", "1e309", "-1", "0", "-0",
              "1e-320", "abc", "1,5", "\u00fc\u540d", "../../etc/passwd", "/etc/passwd",
              "9" * 400, "0x10", "true", "\x00", "\"", "1e12")
WEIRD_JSON: tuple[Any, ...] = (None, -1, 0, 1.5, 1e308, float("nan"), float("inf"), "", "x",
                               "../../etc/passwd", "/etc/passwd", [], {}, True, "\u00fc\u540d",
                               10**12, -(10**12), [1, 2, 3], {"a": 1})
WEIRD_FLOAT = (np.nan, np.inf, -np.inf, 1e308, -1e308, -1.0, 0.0, 1e12, 1e-320)


def pick(seq: Any, draw: Draw) -> Any:
    return seq[draw(len(seq))]


# ----------------------------------------------------------------------------- bytes
def truncate(data: bytes, draw: Draw) -> bytes:
    return data[:draw(len(data) + 1)]


def flip_bytes(data: bytes, draw: Draw) -> bytes:
    if not data:
        return data
    b = bytearray(data)
    for _ in range(1 + draw(8)):
        b[draw(len(b))] ^= 1 + draw(255)
    return bytes(b)


def zero_run(data: bytes, draw: Draw) -> bytes:
    if not data:
        return data
    i = draw(len(data))
    n = 1 + draw(64)
    return data[:i] + bytes(min(n, len(data) - i)) + data[i + n:]


def delete_run(data: bytes, draw: Draw) -> bytes:
    i = draw(len(data) + 1)
    return data[:i] + data[i + 1 + draw(64):]


def duplicate_run(data: bytes, draw: Draw) -> bytes:
    i = draw(len(data) + 1)
    j = min(len(data), i + 1 + draw(256))
    return data[:j] + data[i:j] + data[j:]


def insert_garbage(data: bytes, draw: Draw) -> bytes:
    i = draw(len(data) + 1)
    return data[:i] + bytes(draw(256) for _ in range(1 + draw(16))) + data[i:]


def empty(data: bytes, draw: Draw) -> bytes:
    return b""


BYTE_MUTATORS: tuple[Mutator, ...] = (truncate, flip_bytes, zero_run, delete_run,
                                      duplicate_run, insert_garbage, empty)


# ----------------------------------------------------------------------------- text lines
def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def drop_line(data: bytes, draw: Draw) -> bytes:
    ls = _lines(data)
    if ls:
        del ls[draw(len(ls))]
    return b"".join(ls)


def duplicate_line(data: bytes, draw: Draw) -> bytes:
    ls = _lines(data)
    if ls:
        i = draw(len(ls))
        ls.insert(i, ls[i])
    return b"".join(ls)


def swap_lines(data: bytes, draw: Draw) -> bytes:
    ls = _lines(data)
    if len(ls) > 1:
        i, j = draw(len(ls)), draw(len(ls))
        ls[i], ls[j] = ls[j], ls[i]
    return b"".join(ls)


def truncate_at_line(data: bytes, draw: Draw) -> bytes:
    ls = _lines(data)
    return b"".join(ls[:draw(len(ls) + 1)])


def mix_line_endings(data: bytes, draw: Draw) -> bytes:
    ls = [ln.rstrip(b"\r\n") for ln in _lines(data)]
    ends = (b"\n", b"\r\n", b"\r")
    return b"".join(ln + pick(ends, draw) for ln in ls)


def add_bom(data: bytes, draw: Draw) -> bytes:
    return pick((b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff"), draw) + data


def latin1_name(data: bytes, draw: Draw) -> bytes:
    # A name written by a tool that does not speak UTF-8.
    ls = _lines(data)
    if ls:
        i = draw(len(ls))
        ls[i] = ls[i].rstrip(b"\r\n") + b"\xe9\xfc" + ls[i][len(ls[i].rstrip(b"\r\n")):]
    return b"".join(ls)


def _split(line: bytes, sep: bytes) -> tuple[list[bytes], bytes]:
    body = line.rstrip(b"\r\n")
    return body.split(sep), line[len(body):]


def edit_cell(data: bytes, draw: Draw, sep: bytes = b",") -> bytes:
    ls = _lines(data)
    if not ls:
        return data
    i = draw(len(ls))
    cells, end = _split(ls[i], sep)
    cells[draw(len(cells))] = pick(WEIRD_TEXT, draw).encode("utf-8")
    ls[i] = sep.join(cells) + end
    return b"".join(ls)


def edit_value(data: bytes, draw: Draw) -> bytes:
    """``key = value`` (TOML) or whitespace-separated numbers (ASCII matrices)."""
    ls = _lines(data)
    if not ls:
        return data
    i = draw(len(ls))
    line = ls[i].rstrip(b"\r\n")
    end = ls[i][len(line):]
    new = pick(WEIRD_TEXT, draw).encode("utf-8")
    if b"=" in line:
        key = line.split(b"=", 1)[0]
        ls[i] = key + b"= " + pick((new, b'"' + new + b'"', b"[" + new + b"]"), draw) + end
    else:
        cells = line.split()
        if cells:
            cells[draw(len(cells))] = new
        ls[i] = b" ".join(cells) + end
    return b"".join(ls)


def _width(data: bytes, sep: bytes) -> int:
    return max((len(_split(ln, sep)[0]) for ln in _lines(data)), default=0)


def _each_row(data: bytes, sep: bytes, change: Callable[[list[bytes]], None]) -> bytes:
    """``change`` applied to the cells of every line, in place."""
    out = []
    for ln in _lines(data):
        cells, end = _split(ln, sep)
        change(cells)
        out.append(sep.join(cells) + end)
    return b"".join(out)


def swap_columns(data: bytes, draw: Draw, sep: bytes = b",") -> bytes:
    width = _width(data, sep)
    if width < 2:
        return data
    j, k = draw(width), draw(width)

    def swap(cells: list[bytes]) -> None:
        if max(j, k) < len(cells):
            cells[j], cells[k] = cells[k], cells[j]
    return _each_row(data, sep, swap)


def drop_column(data: bytes, draw: Draw, sep: bytes = b",") -> bytes:
    width = _width(data, sep)
    if width < 1:
        return data
    j = draw(width)

    def drop(cells: list[bytes]) -> None:
        if j < len(cells):
            del cells[j]
    return _each_row(data, sep, drop)


def reverse_rows(data: bytes, draw: Draw) -> bytes:
    """Rows after the first ``k`` in reverse: non-monotonic timestamps."""
    ls = _lines(data)
    k = draw(len(ls) + 1)
    return b"".join(ls[:k] + ls[k:][::-1])


TEXT_MUTATORS: tuple[Mutator, ...] = (drop_line, duplicate_line, swap_lines, truncate_at_line,
                                      mix_line_endings, add_bom, latin1_name, edit_value)
CSV_MUTATORS: tuple[Mutator, ...] = TEXT_MUTATORS + (edit_cell, swap_columns, drop_column,
                                                     reverse_rows)


# ----------------------------------------------------------------------------- JSON
def _json_paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _json_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:8]):
            out += _json_paths(v, prefix + (i,))
    return out


def _json_set(obj: Any, path: tuple, value: Any, delete: bool = False) -> Any:
    if not path:
        return value
    parent = obj
    for p in path[:-1]:
        parent = parent[p]
    if delete:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return obj


def mutate_json(data: bytes, draw: Draw) -> bytes:
    try:
        obj = json.loads(data)
    except ValueError:
        return flip_bytes(data, draw)
    paths = _json_paths(obj)
    path = pick(paths, draw)
    op = draw(3)
    if op == 0 and path:
        obj = _json_set(obj, path, None, delete=True)
    elif op == 1 and path and isinstance(_json_get(obj, path), list) and _json_get(obj, path):
        lst = _json_get(obj, path)
        lst.append(lst[draw(len(lst))])
    else:
        obj = _json_set(obj, path, pick(WEIRD_JSON, draw))
    return json.dumps(obj).encode("utf-8")


def _json_get(obj: Any, path: tuple) -> Any:
    for p in path:
        obj = obj[p]
    return obj


JSON_MUTATORS: tuple[Mutator, ...] = (mutate_json, mutate_json, mutate_json, truncate, flip_bytes)


# ----------------------------------------------------------------------------- Parquet
def _read_parquet(data: bytes) -> pd.DataFrame | None:
    try:
        return pd.read_parquet(io.BytesIO(data))
    except Exception:  # noqa: BLE001 - a mutated file: fall back to byte mutations
        return None


def _write_parquet(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def mutate_table(data: bytes, draw: Draw) -> bytes:
    df = _read_parquet(data)
    if df is None or df.shape[1] == 0:
        return flip_bytes(data, draw)
    col = df.columns[draw(df.shape[1])]
    op = draw(9)
    if op == 0:
        df = df.drop(columns=[col])
    elif op == 1:
        df = df.rename(columns={col: pick(("t", "x", "timestamp", "valid", "X", "",
                                           "episode_index", "\u00fc"), draw)})
    elif op == 2:
        df[col] = df[col].astype(str)
    elif op == 3 and len(df):
        vals = df[col].to_numpy(copy=True)
        i = draw(len(df))
        try:
            vals = vals.astype(float)
            vals[i] = pick(WEIRD_FLOAT, draw)
        except (TypeError, ValueError):
            vals = vals.astype(object)
            vals[i] = pick(WEIRD_TEXT, draw)
        df[col] = vals
    elif op == 4:
        df = df.iloc[::-1].reset_index(drop=True)
    elif op == 5 and len(df):
        i = draw(len(df))
        df = pd.concat([df.iloc[:i + 1], df.iloc[i:]], ignore_index=True)
    elif op == 6:
        df = df.iloc[:draw(len(df) + 1)]
    elif op == 7 and len(df):
        vals = df[col].to_numpy(copy=True).astype(object)
        vals[draw(len(df))] = pick(("a", None, 1.5, True), draw)
        df[col] = vals.astype(str) if draw(2) else vals
    else:
        try:
            df[col] = -df[col] if draw(2) else df[col] * pick((1000.0, 1e-3, 1e12), draw)
        except TypeError:
            df = df.drop(columns=[col])
    try:
        return _write_parquet(df)
    except Exception:  # noqa: BLE001 - pyarrow cannot store it: another mutation
        return truncate(data, draw)


PARQUET_MUTATORS: tuple[Mutator, ...] = (mutate_table, mutate_table, mutate_table, truncate,
                                         flip_bytes)


# ----------------------------------------------------------------------------- npz
def mutate_npz(data: bytes, draw: Draw) -> bytes:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001
        return flip_bytes(data, draw)
    if not arrays:
        return data
    key = pick(sorted(arrays), draw)
    a = arrays[key]
    op = draw(7)
    if op == 0:
        del arrays[key]
    elif op == 1 and a.size:
        a = a.astype(float).copy()
        a.flat[draw(a.size)] = pick(WEIRD_FLOAT, draw)
        arrays[key] = a
    elif op == 2:
        arrays[key] = a.reshape(-1)
    elif op == 3:
        arrays[key] = np.array([{"x": 1}, "a"], dtype=object)  # needs pickle to read
    elif op == 4:
        arrays[key] = a[: draw(max(1, a.shape[0]) + 1)] if a.ndim else a
    elif op == 5:
        arrays[key] = a.astype(str)
    else:
        arrays[key] = np.swapaxes(a, 0, -1) if a.ndim > 1 else -a
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


NPZ_MUTATORS: tuple[Mutator, ...] = (mutate_npz, mutate_npz, mutate_npz, truncate, flip_bytes)


# ----------------------------------------------------------------------------- frames
def mutate_frames(frames: pd.DataFrame, draw: Draw) -> pd.DataFrame:
    """What a recording can hold: NaN/inf/huge samples, time going back or standing still,
    a handful of frames, a jump of a kilometre."""
    f = frames.copy()
    n = len(f)
    i = draw(n)
    op = draw(6)
    if op == 0:
        f.loc[i, pick(("x", "y", "z", "t"), draw)] = pick(WEIRD_FLOAT, draw)
    elif op == 1:
        f.loc[i, "t"] = f["t"].iloc[max(i - 1 - draw(3), 0)]
    elif op == 2:
        f = f.iloc[:draw(4)].reset_index(drop=True)
    elif op == 3:
        f.loc[i:, "x"] += 1000.0
    elif op == 4:
        f["t"] = f["t"] * pick((1e-6, 1e6, -1.0), draw)
    else:
        f = f.iloc[::-1].reset_index(drop=True)
    return f


def frames_mutator(write: Callable[[Path, pd.DataFrame], None]) -> Mutator:
    """A mutator that writes mutated frames with a format's own writer (valid syntax,
    bad content), so that validation past the container is exercised too."""
    def mutate(data: bytes, draw: Draw) -> bytes:
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "f"
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the writer's own NaN casts
                    write(p, mutate_frames(_frames(), draw))
            except Exception:  # noqa: BLE001 - the writer refuses: keep the file
                return data
            return p.read_bytes()
    mutate.__name__ = "mutate_frames"
    return mutate


def _write_mcap(kind: str) -> Callable[[Path, pd.DataFrame], None]:
    def write(p: Path, f: pd.DataFrame) -> None:
        from blindsearch.ingest.mcap_io import write_mcap

        write_mcap(p, f, 100.0, kind=kind)
    return write


def _write_c3d(p: Path, f: pd.DataFrame) -> None:
    from blindsearch.ingest.c3d_io import write_c3d

    write_c3d(p, f, 100.0)


# ----------------------------------------------------------------------------- targets
@dataclass
class Target:
    """One reader as a user meets it.

    Parameters
    ----------
    name : str
        Short name (the README's row).
    build : callable
        ``build(directory)`` writes a valid input under ``directory``.
    argv : callable
        ``argv(case_dir, out)`` returns the command line reading the input in ``case_dir``
        and writing to ``out`` (ignored by commands that write nothing).
    files : dict
        ``{relative path: mutators}``: which files of the input a mutation may touch.
    names : tuple
        Substrings of which one must appear in a clean error (the file or folder at fault).
    check : callable, optional
        ``check(out)`` raises if a loaded output is not valid.
    writes : bool
        Whether the command writes ``out``.
    after : callable, optional
        ``after(case_dir, path)`` repairs what a mutation made unreachable on purpose
        (e.g. a model's checksum), so that deeper validation is exercised too.
    """

    name: str
    build: Callable[[Path], None]
    argv: Callable[[Path, Path], list[str]]
    files: dict[str, tuple[Mutator, ...]]
    names: tuple[str, ...] = ()
    check: Callable[[Path], None] | None = None
    writes: bool = True
    after: Callable[[Path, str, Draw], None] | None = None


@dataclass
class Result:
    outcome: str          # "loaded" | "clean" | "other"
    rc: int | None
    stderr: str
    detail: str = ""
    warnings: list[str] = field(default_factory=list)


class _Timeout(BaseException):
    pass


def _on_alarm(signum: int, frame: Any) -> None:
    raise _Timeout


def run_cli(argv: list[str], *, names: tuple[str, ...], out: Path | None,
            check: Callable[[Path], None] | None = None, timeout: float = 120.0) -> Result:
    """Run ``blindsearch ARGV`` in-process and classify the outcome (see the module doc)."""
    from blindsearch.cli import main

    err, sink = io.StringIO(), io.StringIO()
    alarm = hasattr(signal, "SIGALRM")  # POSIX; elsewhere a hang hangs the run
    if alarm:
        old = signal.signal(signal.SIGALRM, _on_alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout)
    rc: int | None = None
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught, \
                contextlib.redirect_stderr(err), contextlib.redirect_stdout(sink):
            warnings.simplefilter("always")
            rc = main(argv)
    except _Timeout:
        return Result("other", None, err.getvalue(), f"hang (> {timeout:g} s)")
    except SystemExit as e:  # argparse
        rc = e.code if isinstance(e.code, int) else 1
    except BaseException as e:  # noqa: BLE001 - escaping main() breaks the contract
        return Result("other", None, err.getvalue(), f"escaped main: {type(e).__name__}: {e}")
    finally:
        if alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    text = err.getvalue()
    warned = [str(w.message) for w in caught]
    lines = text.strip().splitlines()
    command = argv[0]
    if rc == 0:
        if out is not None and not out.exists():
            return Result("other", rc, text, "exit 0 but no output", warned)
        if check is not None and out is not None:
            try:
                check(out)
            except Exception as e:  # noqa: BLE001
                return Result("other", rc, text, f"output does not read back: {e}", warned)
        return Result("loaded", rc, text, "", warned)
    if rc != 2:
        return Result("other", rc, text, f"exit {rc}", warned)
    if len(lines) != 1:
        return Result("other", rc, text, f"{len(lines)} lines on stderr", warned)
    head = f"blindsearch {command}: error: "
    if not lines[0].startswith(head):
        return Result("other", rc, text, "not the one-line error format", warned)
    if names and not any(n in lines[0] for n in names):
        return Result("other", rc, text, f"names none of {names}", warned)
    if out is not None:
        left = [p.name for p in out.parent.iterdir()
                if p.name == out.name or p.name.startswith(f".{out.name}.")]
        if left:
            return Result("other", rc, text, f"left behind: {left}", warned)
    return Result("clean", rc, text, "", warned)


@contextlib.contextmanager
def case_directory(base: Path) -> Iterator[Path]:
    """A fresh copy of a target's valid input, removed afterwards."""
    tmp = Path(tempfile.mkdtemp(prefix="case-", dir=base.parent))
    case = tmp / "in"
    shutil.copytree(base, case)
    try:
        yield case
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_case(target: Target, base: Path, mutate: Callable[[Path], str],
             timeout: float = 120.0) -> tuple[str, Result]:
    """Copy ``base``, apply ``mutate(case_dir) -> description``, run the target's command."""
    with case_directory(base) as case:
        what = mutate(case)
        out = case.parent / "out"
        res = run_cli(target.argv(case, out), names=target.names,
                      out=out if target.writes else None, check=target.check, timeout=timeout)
        return what, res


def random_mutation(target: Target, draw: Draw, rounds: int | None = None
                    ) -> Callable[[Path], str]:
    """A mutation program: 1 to 3 mutators on files of ``target``, chosen by ``draw``."""
    def mutate(case: Path) -> str:
        steps = []
        for _ in range(rounds if rounds is not None else 1 + draw(3)):
            rel = pick(sorted(target.files), draw)
            mutators = target.files[rel]
            m = pick(mutators, draw)
            p = case / rel
            p.write_bytes(m(p.read_bytes(), draw))
            if target.after is not None:
                target.after(case, rel, draw)
            steps.append(f"{m.__name__}({rel})")
        return " + ".join(steps)
    return mutate


def structured_cases(target: Target, base: Path) -> Iterator[tuple[str, Callable[[Path], str]]]:
    """Systematic mutations: every line cut, every JSON key deleted, every column dropped."""
    for rel in sorted(target.files):
        data = (base / rel).read_bytes()
        muts = target.files[rel]
        if any(m in TEXT_MUTATORS for m in muts):
            n = len(_lines(data))
            for k in range(min(n, 40)):  # truncation at every section (headers first)
                yield f"cut after line {k} of {rel}", _setter(rel, b"".join(_lines(data)[:k]))
        if mutate_json in muts:
            obj = json.loads(data)
            for p in _json_paths(obj)[1:]:
                o = json.loads(data)
                yield (f"delete {'/'.join(map(str, p))} in {rel}",
                       _setter(rel, json.dumps(_json_set(o, p, None, True)).encode(), target))
        if mutate_table in muts:
            df = pd.read_parquet(io.BytesIO(data))
            for c in df.columns:
                yield f"drop column {c} of {rel}", _setter(
                    rel, _write_parquet(df.drop(columns=[c])), target)
                yield f"column {c} of {rel} as text", _setter(
                    rel, _write_parquet(df.assign(**{c: df[c].astype(str)})), target)
            yield f"no rows in {rel}", _setter(rel, _write_parquet(df.iloc[:0]), target)
        for k in (0, 1, len(data) // 3, len(data) // 2, len(data) - 1):
            yield f"{rel} cut at byte {k}", _setter(rel, data[:k], target)


def _setter(rel: str, data: bytes, target: Target | None = None) -> Callable[[Path], str]:
    def mutate(case: Path) -> str:
        (case / rel).write_bytes(data)
        if target is not None and target.after is not None:
            target.after(case, rel, lambda n: 0)
        return rel
    return mutate


# ----------------------------------------------------------------------------- fixtures
def _frames(n: int = 40, quat: bool = True, seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    f = pd.DataFrame({"t": np.arange(n) / 100.0})
    start = (0.1, -0.1, 0.15)
    for c, s in zip("xyz", start, strict=True):
        f[c] = s + np.cumsum(rng.normal(0, 0.002, n))
    if quat:
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        for j, c in enumerate(("qx", "qy", "qz", "qw")):
            f[c] = q[:, j]
    f["valid"] = True
    f.loc[[5, 6], "valid"] = False
    return f


def _check_dataset(out: Path) -> None:
    from blindsearch.ingest import read_dataset

    ds = read_dataset(out)
    for i in range(len(ds)):
        fr = ds.episode(i)
        v = fr["valid"].to_numpy(bool)
        xyz = fr[["x", "y", "z"]].to_numpy(float)[v]
        if not np.isfinite(xyz).all():
            raise AssertionError(f"episode {i}: a valid frame is not finite")
        t = fr["t"].to_numpy(float)
        if not (np.isfinite(t).all() and (np.diff(t) > 0).all()):
            raise AssertionError(f"episode {i}: timestamps not increasing")


def _check_exported(out: Path) -> None:
    from blindsearch.ingest.mcap_io import read_mcap

    files = sorted(out.glob("*.mcap"))
    if not files:
        raise AssertionError("no files exported")
    for f in files:
        read_mcap(f)


def _check_file(out: Path) -> None:
    if out.stat().st_size == 0:
        raise AssertionError("empty output")


def _check_model(out: Path) -> None:
    from blindsearch.models import load

    gmm = load(out).gmm
    w = np.asarray(gmm.weights)
    if not (np.isfinite(w).all() and abs(w.sum() - 1) < 1e-6):
        raise AssertionError("weights")
    if not np.isfinite(np.asarray(gmm.covariances)).all():
        raise AssertionError("covariances")


def build_motive(d: Path) -> None:
    shutil.copy(FIXTURES / "motive_v123_quat_m.csv", d / "take.csv")


def build_table_csv(d: Path) -> None:
    _frames(quat=False).to_csv(d / "track.csv", index=False)


def build_table_parquet(d: Path) -> None:
    _frames().to_parquet(d / "track.parquet", index=False)


def build_mcap(kind: str) -> Callable[[Path], None]:
    def build(d: Path) -> None:
        from blindsearch.ingest.mcap_io import write_mcap

        write_mcap(d / "take.mcap", _frames(), 100.0, kind=kind)
    return build


def build_c3d(d: Path) -> None:
    from blindsearch.ingest.c3d_io import write_c3d

    write_c3d(d / "take.c3d", _frames(), 100.0)


def build_sidecar(d: Path) -> None:
    build_table_csv(d)
    (d / "track.csv.meta.json").write_text(json.dumps(
        {"subject": "s01", "trial": 3, "start_region": "left", "note": "blindfolded"}))


def build_scene(d: Path) -> None:
    from importlib import resources

    (d / "scene.toml").write_bytes(
        (resources.files("blindsearch") / "scenes" / "default.toml").read_bytes())
    build_table_csv(d)


def build_transform(d: Path) -> None:
    (d / "calib.toml").write_text(
        "# capture frame -> table frame\n"
        "translation = [0.01, -0.02, 0.0]\n"
        "quaternion = [0.0, 0.0, 0.0087265, 0.9999619]\n")
    build_table_csv(d)


def build_dataset(d: Path) -> None:
    from blindsearch.ingest import EpisodeRecord, write_dataset
    from blindsearch.scene import Scene

    eps = [EpisodeRecord(frames=_frames(30 + 5 * i, seed=i),
                         meta={"subject": f"s{i % 2}", "trial": i, "start_region": "above",
                               "source_file": f"take{i}.csv"}) for i in range(3)]
    write_dataset(d / "ds", eps, fps=100.0, scene=Scene.default())


def _ascii_model(d: Path, k: int = 3, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(k))
    mu = np.vstack([rng.normal(0, 0.03, (3, k)), rng.uniform(-0.3, 0.3, (3, k)),
                    rng.uniform(0, 1, (1, k))])
    sig = []
    for _ in range(k):
        a = rng.normal(size=(7, 7))
        sig.append(a @ a.T * 1e-3 + np.eye(7) * 2e-5)
    np.savetxt(d / "pi.txt", pi[None])
    np.savetxt(d / "mu.txt", mu)
    np.savetxt(d / "sigma.txt", np.hstack(sig))


def build_ascii_model(d: Path) -> None:
    _ascii_model(d)


def build_model(d: Path) -> None:
    from blindsearch.models import save
    from blindsearch.models.chambrier import import_chambrier

    src = d / "ascii"
    src.mkdir()
    _ascii_model(src)
    save(import_chambrier(src), d / "model")
    shutil.rmtree(src)


def _rehash_model(case: Path, rel: str, draw: Draw) -> None:
    """Half the time, make a mutated ``gmm.npz`` pass the header's checksum."""
    import hashlib

    if not rel.endswith(".npz") or draw(2):
        return
    header_path = case / "model" / "model.json"
    try:
        header = json.loads(header_path.read_text())
        digest = hashlib.sha256((case / rel).read_bytes()).hexdigest()
        arrays = header.get("arrays") if isinstance(header, dict) else None
        if isinstance(arrays, dict) and "sha256" in arrays:
            arrays["sha256"] = digest
        elif isinstance(header, dict) and "arrays_sha256" in header:
            header["arrays_sha256"] = digest
        header_path.write_text(json.dumps(header))
    except (ValueError, OSError):
        pass


def build_triples(d: Path, keep_dataset: bool = False) -> None:
    """A small triples file as ``belief`` writes it (a synthetic dataset, 100 particles)."""
    from blindsearch.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["synth", "--out", str(d / "D"), "--subjects", "1", "--trials", "2",
                   "--time-limit", "10", "--workers", "1", "--no-plot", "--quiet"])
        rc = rc or main(["belief", str(d / "D"), "--out", str(d / "T.parquet"),
                         "--particles", "100", "--workers", "1"])
    if rc != 0:
        raise RuntimeError("could not build the triples fixture")
    if not keep_dataset:
        shutil.rmtree(d / "D")


def build_triples_with_dataset(d: Path) -> None:
    build_triples(d, keep_dataset=True)


def build_rollout(d: Path) -> None:
    from blindsearch.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["rollout", "--controller", "greedy", "--arm", "point", "--runs", "1",
                   "--time-budget", "2", "--seed", "1", "--out", str(d / "roll")])
    if rc != 0:
        raise RuntimeError("could not build the rollout fixture")


#: A fit small enough to run per case (K <= 3, one restart, 20 EM iterations).
FIT_FAST = ["--k-max", "3", "--restarts", "1", "--workers", "1", "--max-iter", "20",
            "--patience", "1", "--segmentation", "none"]


def targets() -> list[Target]:
    """Every reader: the test suite and ``benchmarks/fuzz_readers.py`` run these."""
    def ingest(rel: str) -> Callable[[Path, Path], list[str]]:
        return lambda case, out: ["ingest", str(case / rel), "--out", str(out), "-q"]

    return [
        Target("Motive CSV", build_motive, ingest("take.csv"),
               {"take.csv": CSV_MUTATORS + BYTE_MUTATORS}, ("take.csv",), _check_dataset),
        Target("plain CSV table", build_table_csv, ingest("track.csv"),
               {"track.csv": CSV_MUTATORS + BYTE_MUTATORS}, ("track.csv",), _check_dataset),
        Target("Parquet table", build_table_parquet, ingest("track.parquet"),
               {"track.parquet": PARQUET_MUTATORS + BYTE_MUTATORS}, ("track.parquet",),
               _check_dataset),
        Target("MCAP (JSON PoseInFrame)", build_mcap("json"), ingest("take.mcap"),
               {"take.mcap": BYTE_MUTATORS + (frames_mutator(_write_mcap("json")),) * 3},
               ("take.mcap",), _check_dataset),
        Target("MCAP (ROS 2 PoseStamped)", build_mcap("ros2"), ingest("take.mcap"),
               {"take.mcap": BYTE_MUTATORS + (frames_mutator(_write_mcap("ros2")),) * 3},
               ("take.mcap",), _check_dataset),
        Target("C3D", build_c3d, ingest("take.c3d"),
               {"take.c3d": BYTE_MUTATORS + (frames_mutator(_write_c3d),) * 3},
               ("take.c3d",), _check_dataset),
        Target("episode sidecar JSON", build_sidecar, ingest("track.csv"),
               {"track.csv.meta.json": JSON_MUTATORS + TEXT_MUTATORS}, ("track.csv",),
               _check_dataset),
        Target("scene TOML", build_scene,
               lambda case, out: ["ingest", str(case / "track.csv"), "--out", str(out), "-q",
                                  "--scene", str(case / "scene.toml")],
               {"scene.toml": TEXT_MUTATORS + (truncate, flip_bytes)}, ("scene.toml",),
               _check_dataset),
        Target("calibration TOML", build_transform,
               lambda case, out: ["ingest", str(case / "track.csv"), "--out", str(out), "-q",
                                  "--transform", str(case / "calib.toml")],
               {"calib.toml": TEXT_MUTATORS + (truncate, flip_bytes)}, ("calib.toml",),
               _check_dataset),
        Target("dataset directory (info)", build_dataset,
               lambda case, out: ["info", str(case / "ds")],
               {"ds/meta/info.json": JSON_MUTATORS,
                "ds/meta/episodes.parquet": PARQUET_MUTATORS,
                "ds/data/chunk-000/file-000.parquet": PARQUET_MUTATORS},
               ("ds",), None, writes=False),
        Target("dataset directory (export)", build_dataset,
               lambda case, out: ["export", str(case / "ds"), "--format", "mcap", "--out",
                                  str(out)],
               {"ds/meta/info.json": JSON_MUTATORS,
                "ds/meta/episodes.parquet": PARQUET_MUTATORS,
                "ds/data/chunk-000/file-000.parquet": PARQUET_MUTATORS},
               ("ds",), _check_exported),
        Target("authors' ASCII model", build_ascii_model,
               lambda case, out: ["import-model", str(case), "--out", str(out)],
               {f: TEXT_MUTATORS + (truncate, flip_bytes)
                for f in ("pi.txt", "mu.txt", "sigma.txt")},
               ("pi.txt", "mu.txt", "sigma.txt", "in"), _check_model),
        Target("model directory", build_model,
               lambda case, out: ["view", str(case / "model"), "--rrd", str(out)],
               {"model/model.json": JSON_MUTATORS, "model/gmm.npz": NPZ_MUTATORS},
               ("model",), _check_file, after=_rehash_model),
        Target("training triples (fit)", build_triples,
               lambda case, out: ["fit", str(case / "T.parquet"), "--out", str(out),
                                  *FIT_FAST],
               {"T.parquet": PARQUET_MUTATORS, "T.parquet.config.json": JSON_MUTATORS},
               ("T.parquet",), _check_model),
        Target("training triples (view --belief)", build_triples_with_dataset,
               lambda case, out: ["view", str(case / "D"), "--belief", str(case / "T.parquet"),
                                  "--rrd", str(out), "--max-particles", "50"],
               {"T.parquet": PARQUET_MUTATORS, "T.parquet.config.json": JSON_MUTATORS},
               ("T.parquet",), _check_file),
        Target("rollout directory", build_rollout,
               lambda case, out: ["view", str(case / "roll"), "--rrd", str(out)],
               {"roll/summary.parquet": PARQUET_MUTATORS,
                "roll/config.json": JSON_MUTATORS,
                "roll/run_000/trajectory.parquet": PARQUET_MUTATORS,
                "roll/run_000/summary.json": JSON_MUTATORS},
               ("roll",), _check_file),
    ]
