"""Atomic outputs and the resolved configuration written beside them.

A command either leaves a complete output or none: files are written to a temporary
name in the destination directory and renamed into place (``os.replace`` is atomic on
POSIX within one file system); directories are built under a temporary sibling and
renamed at the end. An existing directory is swapped with the new one in one step
(Linux ``renameat2(RENAME_EXCHANGE)``); where that is not available it is moved aside
first, and a run killed between the two renames leaves it in ``.NAME.PID.XXXXXXXX.old/x``,
which the next write of ``NAME`` moves back if ``NAME`` is still missing.

A killed run (SIGKILL, power loss, out of memory) cannot clean up after itself. What it
leaves is never under the final name, only hidden temporary siblings in the output's
directory, named after the output and the writer's process id:

* ``.NAME.PID.XXXXXXXX.tmp`` (:func:`atomic_write_bytes`, :func:`atomic_directory`);
* ``.STEM.PID.XXXXXXXX.tmp.SUFFIX`` (:func:`atomic_path`, which keeps the suffix);
* ``.NAME.PID.XXXXXXXX.old`` (:func:`atomic_directory`'s previous output, on its way out).

The final name still holds the previous complete output, if there was one, or nothing.
(A file output's configuration beside it, ``NAME.config.json``, is a second write: a run
killed between the two leaves the new output with the previous run's configuration.) The
worker processes of a killed command (:func:`blindsearch.parallel.map_tasks`) notice
within a second and exit (until then they may write into the abandoned temporary, never
under the final name).

The next atomic write of the same output removes the siblings whose process no longer
exists (``os.kill(pid, 0)`` raises ``ProcessLookupError``); those of a live process (a
concurrent writer) are left alone, as are temporary names without a process id (written
by versions before it was added). The check sees the processes of this host's process
namespace only: writers on other machines sharing the directory are not told apart. Nor
are containers with separate process namespaces writing to one shared volume (give each
its own output directory), and a leftover whose process id is this process's own (a
container's command restarted as the same pid) waits for a later run.

A write that fails for want of room or permission (full disk, file-size limit, quota,
read-only file system, no permission) raises :class:`CannotWrite`, an ``OSError`` whose
``filename`` is the output being written (the outermost one: a dataset directory rather
than a file inside its temporary copy); the CLI prints it in one line and exits 1.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: ``errno`` values that mean "this output cannot be written here" (room, permission).
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM,
                          errno.EDQUOT})
# Of these, the ones that only ever come from writing (EACCES/EPERM also come from reads).
WRITE_ONLY_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EROFS, errno.EDQUOT})


class CannotWrite(OSError):
    """An output could not be written: no room (disk, quota, file-size limit) or no
    permission (read-only file system, mode). ``filename`` is the output, ``strerror``
    the operating system's reason."""


def _cannot_write(e: OSError, path: Path) -> CannotWrite:
    return CannotWrite(e.errno, os.strerror(e.errno), str(path))


def _inside(filename: Any, root: Path) -> bool:
    if not isinstance(filename, str | bytes | os.PathLike):
        return False
    f, r = Path(os.path.abspath(os.fsdecode(filename))), Path(os.path.abspath(root))
    return f == r or r in f.parents


@contextlib.contextmanager
def _naming(path: Path, tmp: Path | None = None) -> Iterator[None]:
    """Turn a write failure inside the block into :class:`CannotWrite` naming ``path``.

    Without ``tmp`` the block is this module's own operations on ``path`` (its directory,
    its temporary, the rename): every errno of :data:`WRITE_ERRNOS` counts. With ``tmp``
    the block is a writer's body, which may also read inputs: ENOSPC/EFBIG/EROFS/EDQUOT
    count, EACCES/EPERM only when the failing name is inside ``tmp``. A
    :class:`CannotWrite` from an output nested in this one (inside ``tmp``) is renamed to
    this one.
    """
    try:
        yield
    except CannotWrite as e:
        if tmp is not None and not _inside(e.filename, tmp):
            raise
        raise CannotWrite(e.errno, e.strerror, str(path)) from e
    except OSError as e:
        if e.errno in WRITE_ONLY_ERRNOS or (
                e.errno in WRITE_ERRNOS and (tmp is None or _inside(e.filename, tmp))):
            raise _cannot_write(e, path) from e
        raise


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (in this process namespace)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # EPERM: someone else's process, alive
        return True
    return True


def _temp_prefix(name: str) -> str:
    return f".{name}.{os.getpid()}."


#: The temporary directories this process is building (atomic_directory), absolute.
_OWN_TEMPS: set[str] = set()


def _in_own_temporary(directory: Path) -> bool:
    return any(_inside(directory, Path(t)) for t in _OWN_TEMPS)


def remove_stale_temps(path: str | Path, key: str | None = None,
                       suffixes: tuple[str, ...] = (".tmp",)) -> list[Path]:
    """Remove the temporary siblings of ``path`` left by writers that no longer run.

    A sibling is ``.KEY.PID.XXXXXXXX`` + one of ``suffixes`` in ``path``'s directory
    (``KEY`` defaults to ``path``'s name), with ``PID`` a process that does not exist;
    also the temporaries of such a temporary (``..KEY.PID.XXXXXXXX.tmp.PID.YYYYYYYY.tmp``:
    a writer that builds its output inside a temporary directory and replaces that one
    atomically too, as ``synth`` does with the dataset it writes). Returns what was
    removed. Called by every atomic write before it starts.
    """
    path = Path(path)
    if _in_own_temporary(path.parent):
        # Built by this process moments ago: nothing stale can be there, and skipping the
        # scan keeps writing many files into one directory linear (export, rollouts).
        return []
    key = path.name if key is None else key
    pattern = re.compile(r"\.+" + re.escape(f"{key}.") + r"(\d+)\.[A-Za-z0-9_]+"
                         r"(?:\.tmp\.\d+\.[A-Za-z0-9_]+)*("
                         + "|".join(re.escape(s) for s in suffixes) + r")")
    try:
        entries = list(os.scandir(path.parent))
    except OSError:  # no directory yet (or unreadable): nothing of ours there
        return []
    removed = []
    for entry in entries:
        if not (entry.name.startswith(".") and f"{key}." in entry.name):  # skip the regex
            continue
        m = pattern.fullmatch(entry.name)
        if m is None or _alive(int(m.group(1))):
            continue
        p = Path(entry.path)
        if m.group(2) == ".old" and os.path.lexists(p / "x") and not os.path.lexists(path):
            # Killed between moving the old output aside and moving the new one in.
            with contextlib.suppress(OSError):
                os.replace(p / "x", path)
        _remove(p)
        removed.append(p)
    return removed


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


_RENAMEAT2: Any = None


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically (Linux ``renameat2(RENAME_EXCHANGE)``).

    False where the call is not available (not Linux, no such libc function, a file
    system that does not support it): the caller falls back to two renames.
    """
    global _RENAMEAT2
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    if _RENAMEAT2 is None:
        try:
            fn = ctypes.CDLL(None, use_errno=True).renameat2
        except (OSError, AttributeError):
            fn = False
        else:
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                           ctypes.c_uint]
            fn.restype = ctypes.c_int
        _RENAMEAT2 = fn
    if not _RENAMEAT2:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if _RENAMEAT2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    # EPERM: seccomp profiles that predate renameat2 refuse it where rename works.
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _umask() -> int:
    # os.umask can only be read by setting it; put it straight back.
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: str | Path, directory: bool = False) -> None:
    """Give a temp file/dir the mode a plain open()/mkdir() would have had.

    mkstemp/mkdtemp create 0600/0700 entries; outputs are meant to be shared.
    """
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same directory + rename)."""
    path = Path(path)
    with _naming(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path)
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path.name), suffix=".tmp",
                                   dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            _publish_mode(tmp)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary file path next to ``path``; rename it onto ``path`` on success.

    For writers that want a file name (``DataFrame.to_parquet``, ``savefig``,
    ``numpy.savez``). The suffix is kept so that libraries choosing a format by
    extension still do.
    """
    path = Path(path)
    with _naming(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path, key=path.stem, suffixes=(f".tmp{path.suffix}",))
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path.stem), suffix=f".tmp{path.suffix}",
                                   dir=path.parent)
        os.close(fd)
    tmp_path = Path(tmp)
    try:
        with _naming(path, tmp_path):
            yield tmp_path
        with _naming(path):
            _publish_mode(tmp_path)
            os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


@contextlib.contextmanager
def atomic_directory(path: str | Path, overwrite: bool = True) -> Iterator[Path]:
    """Build a directory under a temporary sibling and move it onto ``path`` at the end.

    On any exception the temporary directory is removed and ``path`` is left as it was.
    With ``overwrite`` an existing ``path`` is replaced: swapped with the new directory in
    one step where the system can (then removed), else moved aside first.
    """
    path = Path(path)
    with _naming(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(path, suffixes=(".tmp", ".old"))
        tmp = Path(tempfile.mkdtemp(prefix=_temp_prefix(path.name), suffix=".tmp",
                                    dir=path.parent))
    own = os.path.abspath(tmp)
    _OWN_TEMPS.add(own)
    try:
        with _naming(path, tmp):
            yield tmp
        with _naming(path):
            _publish_mode(tmp, directory=True)
            if os.path.lexists(path):
                if not overwrite:
                    raise FileExistsError(f"{path} exists")
                if path.is_dir() and not path.is_symlink() and _exchange(tmp, path):
                    _remove(tmp)  # now the previous output
                else:
                    old = Path(tempfile.mkdtemp(prefix=_temp_prefix(path.name), suffix=".old",
                                                dir=path.parent))
                    os.replace(path, old / "x")
                    try:
                        os.replace(tmp, path)
                    except BaseException:
                        with contextlib.suppress(OSError):  # put the previous output back
                            os.replace(old / "x", path)
                            old.rmdir()
                        raise
                    # Out of the restorable name first: a kill while it is being deleted
                    # must not leave a half-deleted output that a later write moves back.
                    with contextlib.suppress(OSError):
                        os.replace(old / "x", old / "gone")
                    _remove(old)
            else:
                os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise
    finally:
        _OWN_TEMPS.discard(own)


def to_jsonable(obj: Any) -> Any:
    """Turn numpy scalars/arrays, paths and dataclasses into plain JSON types."""
    import dataclasses

    import numpy as np

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj))
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, sort_keys=False) + "\n")


def config_path_for(output: str | Path) -> Path:
    """Where the resolved configuration of a command that wrote ``output`` goes.

    A directory output gets ``OUTPUT/config.json``; a file output gets
    ``OUTPUT.config.json`` beside it.
    """
    output = Path(output)
    if output.is_dir():
        return output / "config.json"
    return output.with_name(output.name + ".config.json")


def write_config(output: str | Path, config: dict[str, Any]) -> Path:
    """Write the resolved configuration of a command next to its output, headed by the
    software versions and the commit (:func:`blindsearch.provenance.stamp`)."""
    from blindsearch.provenance import stamp

    return write_json(config_path_for(output), stamp(config))
