"""What produced an output: the software versions that change results, and the git commit.

Every ``config.json`` a command writes starts with :func:`stamp`, so a result can be traced
to the code and the libraries that made it (MuJoCo's version changes the arm's physics;
numpy's, scipy's and scikit-learn's change random streams and fits).
"""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

#: The distributions whose versions a result depends on.
PACKAGES = ("numpy", "scipy", "scikit-learn", "pandas", "pyarrow", "mujoco")


@functools.cache
def software_versions() -> dict[str, str]:
    """``{package: version}`` for blindsearch, Python and :data:`PACKAGES` (read from the
    installed metadata, without importing the packages)."""
    from blindsearch import __version__

    out = {"blindsearch": __version__, "python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@functools.cache
def git_commit() -> str | None:
    """The commit of the blindsearch source when it runs from a git checkout (an editable
    install), with ``-dirty`` when tracked files differ from it; None otherwise."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=5, check=True).stdout.strip()
        # --no-optional-locks: never take .git/index.lock (a concurrent commit would fail).
        dirty = subprocess.run(["git", "--no-optional-locks", "-C", str(root), "status",
                                "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if dirty else "") if head else None


def stamp(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` headed by the blindsearch version, the software versions and the commit."""
    from blindsearch import __version__

    return {"blindsearch_version": __version__, "software": software_versions(),
            "git_commit": git_commit(), **config}
