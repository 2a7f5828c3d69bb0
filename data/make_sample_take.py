"""Writes data/sample_take.csv (+ .meta.json) and data/sample_transform.toml.

A scripted blind search in the default scene, as a Motive 1.23 export (120 Hz, Y-up, metres,
rigid body ``hand``) recorded in a room where the table is not at the capture origin:
the hand starts above the table, descends until it touches the top, slides in +x to the
far edge, follows that edge in +y to the corner, then heads for the goal block and touches
it from above. 1 mm tracking noise; occlusions: a few short ones (filled at ingest) and one of 0.3 s
(left invalid). ``sample_transform.toml`` maps the capture frame (after the Y-up -> Z-up
remap) to the table frame. Run from the repository root:
``python data/make_sample_take.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from blindsearch.ingest.motive import write_motive_csv
from blindsearch.ingest.transform import RigidTransform

HERE = Path(__file__).parent
FPS = 120.0
TOP = 0.025 + 0.004  # hand centre 4 mm above the top: in contact

WAYPOINTS = [  # table frame, metres; speed ~5 cm/s
    (-0.05, -0.10, 0.16),
    (-0.05, -0.10, TOP),  # touch the top
    (0.248, -0.10, TOP),  # slide to the far edge (x = 0.25)
    (0.248, 0.348, TOP),  # follow it to the corner
    (0.165, 0.155, 0.07),  # lift and head for the goal block
    (0.165, 0.155, 0.052),  # touch its top
]


def trajectory(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    pts = [np.array(WAYPOINTS[0])]
    for a, b in zip(WAYPOINTS[:-1], WAYPOINTS[1:], strict=True):
        a, b = np.array(a), np.array(b)
        n = max(2, int(np.linalg.norm(b - a) / 0.05 * FPS))
        s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n))[1:]  # smooth start and stop
        pts.extend(a + s[:, None] * (b - a))
        pts.extend([b] * int(0.4 * FPS))  # pause at each feature, as blind searchers do
    p = np.array(pts) + rng.normal(0, 0.001, (len(pts), 3))
    t = np.arange(len(p)) / FPS
    return t, p


def main() -> None:
    rng = np.random.default_rng(2013)
    t, p = trajectory(rng)
    n = len(t)
    yaw = Rotation.from_euler("z", 20 * np.sin(0.5 * t)[:, None], degrees=True)
    q = yaw.as_quat()
    valid = np.ones(n, bool)
    for start in (300, 700, 1500):  # short occlusions: 4 to 8 frames
        valid[start:start + rng.integers(4, 9)] = False
    valid[2000:2036] = False  # 0.3 s behind the subject's own arm: stays invalid
    # the room: capture (Z-up after remap) -> table frame
    cal = RigidTransform(Rotation.from_euler("z", 90, degrees=True).as_matrix(),
                         np.array([0.4, -1.1, -0.74]))
    inv = cal.inverse()
    cap = inv.apply(p)
    qc = (Rotation.from_matrix(inv.R) * yaw).as_quat()
    del q
    f = pd.DataFrame({"t": t, "x": cap[:, 0], "y": cap[:, 1], "z": cap[:, 2],
                      "qx": qc[:, 0], "qy": qc[:, 1], "qz": qc[:, 2], "qw": qc[:, 3],
                      "valid": valid})
    write_motive_csv(HERE / "sample_take.csv", f, FPS, take_name="sample blind search")
    (HERE / "sample_take.csv.meta.json").write_text(json.dumps(
        {"subject": "demo", "trial": 1, "start_region": "above"}, indent=2) + "\n")
    rows = ["[transform]", "# capture frame (Z-up, after the Y-up remap) -> table frame",
            "matrix = ["]
    for row in cal.matrix:
        rows.append("  [" + ", ".join(f"{v:.12g}" for v in row) + "],")
    rows.append("]")
    (HERE / "sample_transform.toml").write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
