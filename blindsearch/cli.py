"""The ``blindsearch`` command line: one sub-command per pipeline stage.

Each stage registers its own sub-commands from a ``commands`` module inside its package
(``blindsearch/<stage>/commands.py``, a function ``register(subparsers)``), so this file
only assembles them and owns the exit-code contract:

* 0: success;
* 2: bad input (one line on stderr naming the file and the place), including a path that
  cannot be read (no permission, a loop of links, a directory where a file was expected);
* 1: an output that cannot be written: no room (full disk, quota, file-size limit) or
  no permission (read-only file system, mode): :class:`blindsearch.outputs.CannotWrite`,
  or an ``OSError`` with errno ENOSPC, EFBIG, EDQUOT or EROFS: one line
  ``blindsearch CMD: error: cannot write PATH: REASON``, PATH the output, and no partial
  output left under its name;
* 1: anything else (one line, "internal error"; set ``BLINDSEARCH_DEBUG=1`` for the
  traceback);
* 130: interrupted (Ctrl-C).

Stage modules import their heavy dependencies inside the command functions, so
``blindsearch --help`` stays fast.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from blindsearch import __version__
from blindsearch.errors import BadInput

# Order = the pipeline's order, which is the order of ``blindsearch --help``.
STAGE_COMMAND_MODULES = (
    "blindsearch.ingest.commands",
    "blindsearch.synth.commands",
    "blindsearch.belief.commands",
    "blindsearch.models.commands",
    "blindsearch.control.commands",
    "blindsearch.evaluate.commands",
    "blindsearch.viz.commands",
    "blindsearch.demo",
)


#: errno values of a path that cannot be read: reported as bad input (exit 2).
_READ_ERRNOS = frozenset({errno.EACCES, errno.EPERM, errno.ENOENT, errno.EISDIR,
                          errno.ENOTDIR, errno.ELOOP})


class _Parser(argparse.ArgumentParser):
    """argparse exits 2 on a usage error already; keep its message to one line."""

    def error(self, message: str):  # noqa: D102 - argparse API
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="blindsearch",
        description=(
            "Learn search policies from demonstrations made without vision (touch only), "
            "and run them on a simulated 7-DOF Barrett WAM. Pipeline: ingest or synth -> "
            "belief -> fit -> rollout -> evaluate; view shows any stage in Rerun."
        ),
    )
    parser.add_argument("--version", action="version", version=f"blindsearch {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in STAGE_COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:  # that stage has no commands yet
                continue
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        rc = args.func(args)
        return 0 if rc is None else int(rc)
    except BadInput as e:
        print(f"blindsearch {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("blindsearch: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - the CLI contract: one line, exit 1
        if os.environ.get("BLINDSEARCH_DEBUG"):
            traceback.print_exc()
        from blindsearch.outputs import WRITE_ONLY_ERRNOS, CannotWrite

        if isinstance(e, CannotWrite) or (isinstance(e, OSError)
                                          and e.errno in WRITE_ONLY_ERRNOS):
            # Not our bug: no room or no permission. os.strerror, not e.strerror, which
            # some writers (pyarrow) fill with a paragraph.
            path = e.filename
            path = os.fsdecode(path) if isinstance(path, bytes) else path
            path = "the output" if path is None else path
            print(f"blindsearch {args.command}: error: cannot write {path}: "
                  f"{os.strerror(e.errno)}", file=sys.stderr)
            return 1
        if isinstance(e, OSError) and e.filename is not None and e.errno in _READ_ERRNOS:
            # A path the user named that cannot be read (no permission, a loop of links,
            # a directory for a file): bad input, named.
            path = os.fsdecode(e.filename) if isinstance(e.filename, bytes) else e.filename
            print(f"blindsearch {args.command}: error: {path}: {os.strerror(e.errno)}",
                  file=sys.stderr)
            return 2
        msg = str(e).splitlines()[0] if str(e) else ""
        print(f"blindsearch {args.command}: internal error: {type(e).__name__}: {msg}",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
