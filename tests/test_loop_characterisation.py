"""The control layer's redesign (reflexes as one layer, the loop decomposed) changed its
structure, not its behaviour: the learned controller's trajectories are bit-identical to
those of the code before it, on fixed seeds, on both arms.

The code before is :data:`PINNED`, taken from this repository's own history with ``git
archive`` and run in a subprocess in the same environment (same numpy, BLAS, MuJoCo), so
the comparison does not depend on the machine. Skipped (with the reason) where the history
is not there: a source tarball or a shallow clone. A deliberate behaviour change of the
loop, the reflexes or the learned controller moves :data:`PINNED` to the commit before it
and says so in its message.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import loop_characterisation as lc
import numpy as np
import pytest

PINNED = "b90c289"
"""The return reflex's band level with the table's top (``Return(above=0.05)``, #16): a
deliberate change of the trajectories that enter it (docs/control.md, "Beside the table,
level with its top"). Before it, d031837 (the settled regeneration as the filter's default
and data/policy_model refitted with it, #16: every closed-loop trajectory; docs/belief.md,
"The settled regeneration"), 3f928d9 (the robot's tracker holding its belief summary between
refits, #20; measured: the closed-loop rates within their intervals), 3e4927d (the
belief's regeneration from the motion history, #16, and the policy model refitted with it),
and before that 85e91b6 (the last commit before the reflex layer, GMRController's guards
and the old run_episode), which the reflex layer and the loop's decomposition matched bit
for bit."""

REPO = Path(__file__).resolve().parents[1]


def _archive(dest: Path) -> None:
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    ok = subprocess.run(["git", "-C", str(REPO), "cat-file", "-e", f"{PINNED}^{{commit}}"],
                        capture_output=True)
    if ok.returncode != 0:
        pytest.skip(f"commit {PINNED} is not in this clone's history")
    dest.mkdir()
    tar = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", PINNED,
                          "blindsearch"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)


@pytest.mark.slow
def test_learned_controller_trajectories_are_bit_identical_to_the_pinned_commit(tmp_path):
    old_tree = tmp_path / "old"
    _archive(old_tree)
    old_npz = tmp_path / "old.npz"
    # The pinned code runs in a subprocess (cwd outside the repository, so that its
    # package, not the working tree's, is imported) while this process runs the new one.
    proc = subprocess.Popen(
        [sys.executable, str(Path(lc.__file__).resolve()), str(old_npz)], cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(old_tree)}, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    new = {}
    for name in lc.SCENARIOS:
        new.update(lc.run(name))
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out
    old = np.load(old_npz)
    assert Path(str(old["package"])).is_relative_to(old_tree)  # it ran the pinned code
    for name in lc.SCENARIOS:
        for col in (*lc.COLUMNS, "mode", "weights", "weights_len", "counts", "reached"):
            key = f"{name}/{col}"
            a, b = old[key], new[key]
            assert a.shape == b.shape, f"{key}: {a.shape} periods before, {b.shape} now"
            same = (np.array_equal(a, b, equal_nan=True) if a.dtype.kind == "f"
                    else np.array_equal(a, b))
            if not same:
                first = int(np.flatnonzero(~((a == b) | (a != a) & (b != b)))[0]) \
                    if a.ndim else 0
                pytest.fail(f"{key} differs from {PINNED}, first at period {first}: "
                            f"{a.flat[first]!r} before, {b.flat[first]!r} now")
    # The scenarios exercise every reflex (else the comparison would not cover it): blocked,
    # lifts (from a side face), descents, returns; and the teleport fired.
    counts = np.sum([old[f"{n}/counts"] for n in lc.SCENARIOS], axis=0)
    assert np.all(counts > 0), dict(zip(lc.COUNTS, counts, strict=True))
    assert old["gmr-point-teleport/teleported"].sum() == 1
