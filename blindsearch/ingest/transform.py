"""The calibration transform from the capture frame to the table frame (a TOML sidecar).

Two equivalent forms are accepted, at the top level of the file or under ``[transform]``::

    # a 4x4 homogeneous matrix, rows; maps capture-frame points (metres) to the table frame
    matrix = [[1, 0, 0, 0.10],
              [0, 1, 0, -0.20],
              [0, 0, 1, -0.75],
              [0, 0, 0, 1]]

    # or a translation (metres) and a unit quaternion (x, y, z, w: scalar LAST, as in ROS)
    translation = [0.10, -0.20, -0.75]
    quaternion = [0.0, 0.0, 0.0, 1.0]

``p_table = R p_capture + t``. The capture frame here is the recording's frame *after* the
up-axis remap (``--up``): Motive's Y-up coordinates are first turned Z-up, then this
transform applies. A calibration computed on raw Y-up coordinates is used with ``--up z``.
The rotation part must be a proper rotation (orthonormal, determinant +1, to 1e-6) and a
quaternion must have norm 1 to 1e-3 (it is then normalised): anything else is most likely
a typo, so it is refused rather than silently "fixed".
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.errors import BadInput


@dataclass(frozen=True)
class RigidTransform:
    """``p -> R p + t``."""

    R: np.ndarray
    t: np.ndarray

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @property
    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = self.R
        m[:3, 3] = self.t
        return m

    def apply(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=float) @ self.R.T + self.t

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.R.T, -self.R.T @ self.t)


def _numbers(value: Any, shape: tuple[int, ...], path: Path, key: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise BadInput(f"'{key}' must be numbers, shape {shape}", path, f"field '{key}'") from None
    if arr.shape != shape:
        raise BadInput(f"'{key}' must have shape {shape}, got {arr.shape}", path,
                       f"field '{key}'")
    if not np.all(np.isfinite(arr)):
        raise BadInput(f"'{key}' must be finite", path, f"field '{key}'")
    return arr


def transform_from_dict(data: dict[str, Any], path: str | Path = "<transform>") -> RigidTransform:
    """Build a transform from the parsed TOML (see the module docstring)."""
    path = Path(path)
    if isinstance(data.get("transform"), dict):
        data = data["transform"]
    has_m = "matrix" in data
    has_tq = "translation" in data or "quaternion" in data
    if has_m and has_tq:
        raise BadInput("give either 'matrix' or 'translation' + 'quaternion', not both", path)
    if has_m:
        m = _numbers(data["matrix"], (4, 4), path, "matrix")
        if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-9):
            raise BadInput(f"last row must be [0, 0, 0, 1], got {m[3].tolist()}", path,
                           "field 'matrix'")
        R, t = m[:3, :3], m[:3, 3]
        err = float(np.max(np.abs(R @ R.T - np.eye(3))))
        det = float(np.linalg.det(R))
        if err > 1e-6 or abs(det - 1.0) > 1e-6:
            raise BadInput(f"rotation part is not a rotation (|R R^T - I| = {err:.2g}, "
                           f"det = {det:.6g})", path, "field 'matrix'")
        return RigidTransform(R.copy(), t.copy())
    if has_tq:
        for key in ("translation", "quaternion"):
            if key not in data:
                raise BadInput(f"missing '{key}'", path, f"field '{key}'")
        t = _numbers(data["translation"], (3,), path, "translation")
        q = _numbers(data["quaternion"], (4,), path, "quaternion")
        n = float(np.linalg.norm(q))
        if abs(n - 1.0) > 1e-3:
            raise BadInput(f"quaternion must have unit norm (x, y, z, w), norm is {n:.6g}",
                           path, "field 'quaternion'")
        from scipy.spatial.transform import Rotation

        return RigidTransform(Rotation.from_quat(q / n).as_matrix(), t)
    raise BadInput("no 'matrix' and no 'translation' + 'quaternion'", path)


def load_transform(path: str | Path) -> RigidTransform:
    """Read a calibration transform TOML sidecar (raises :class:`BadInput` when malformed)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise BadInput("no such transform file", path) from None
    except IsADirectoryError:
        raise BadInput("is a directory, expected a TOML file", path) from None
    except tomllib.TOMLDecodeError as e:
        # tomllib puts "(at line L, column C)" in its message: keep it, on one line.
        raise BadInput(f"not valid TOML: {e}", path) from None
    except UnicodeDecodeError:
        raise BadInput("not a text file", path) from None
    return transform_from_dict(data, path)
