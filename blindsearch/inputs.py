"""Reading the small JSON files users pass or that travel inside datasets, models and runs.

One reader for every such file, so that each refuses the same things the same way, in one
line naming the file: a missing or oversized file, bytes that are not UTF-8 JSON (a BOM is
accepted, as editors on Windows write one), and a document that is not an object.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from blindsearch.errors import BadInput

#: Largest JSON file read by default (headers, configs, sidecars are kilobytes).
MAX_JSON_BYTES = 64 * 2**20


def read_json_object(path: str | Path, max_bytes: int = MAX_JSON_BYTES) -> dict[str, Any]:
    """The JSON object in ``path``, or :class:`BadInput` naming the file and the line."""
    path = Path(path)
    try:
        if not path.is_file():
            raise BadInput("no such file" if not path.exists() else "not a regular file", path)
        size = path.stat().st_size
        if size > max_bytes:
            raise BadInput(f"{size} bytes, more than the {max_bytes} allowed", path)
        with path.open("rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as e:
        raise BadInput(f"cannot read ({e.strerror})", path) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise BadInput(f"not UTF-8 text ({e.reason})", path, f"byte {e.start}") from None
    try:
        out = json.loads(text)
    except json.JSONDecodeError as e:
        raise BadInput(f"invalid JSON ({e.msg})", path, f"line {e.lineno}") from None
    except RecursionError:
        raise BadInput("JSON nested too deeply", path) from None
    if not isinstance(out, dict):
        raise BadInput(f"not a JSON object (a {type(out).__name__})", path)
    return out


def lies_inside(path: str | Path, root: str | Path) -> bool:
    """Whether ``path``, links followed, lies inside the directory ``root``.

    For paths read from files (a dataset's data-file names, a rollout's model): they are
    followed only inside the directory that holds them. A loop of links is bad input
    (``Path.resolve`` raises ``RuntimeError`` for one on Python < 3.13, ``OSError`` after).
    """
    try:
        return Path(path).resolve().is_relative_to(Path(root).resolve())
    except (OSError, RuntimeError):
        raise BadInput("a loop of symbolic links (or an unreadable one)", path) from None


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, read in blocks (triples, recordings: any size)."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()
