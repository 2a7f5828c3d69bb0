"""One Rerun recording of an evaluation: every run's path over the table, by experiment.

Entities (all static; each run one line strip, green when it reached the goal, red when
not, at its start a dot)::

    world/scene/...                              the map (blindsearch.viz.scene)
    world/comparison/<controller>/run_0000       the paired comparison's runs
    world/teleport/<place>/run_0000              the false-belief runs

Toggle a controller's entity in the viewer to compare it with another from the same starts.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from blindsearch.scene import Scene

REACHED_RGB = (40, 170, 70)
FAILED_RGB = (210, 50, 50)


def _name(text: str) -> str:
    """An entity-path-safe name (Rerun paths split on '/', and spaces read badly)."""
    return re.sub(r"[^A-Za-z0-9_+-]+", "_", text).strip("_") or "_"


def record_evaluation(eval_dir: str | Path, rrd: str | Path) -> Path:
    """Write ``rrd`` from the evaluation in ``eval_dir`` (its report.json and run records)."""
    import numpy as np
    import rerun as rr

    from blindsearch.viz.recording import open_recording
    from blindsearch.viz.scene import log_scene

    eval_dir = Path(eval_dir)
    report = json.loads((eval_dir / "report.json").read_text())
    scene = Scene.from_dict(report["config"]["scene"])
    with open_recording("blindsearch-evaluation", rrd) as rec:
        log_scene(rec, scene)
        for experiment, key in (("comparison", "config"), ("teleport", "place")):
            for f in sorted((eval_dir / "runs" / experiment).glob("*/*.json")):
                r = json.loads(f.read_text())
                path = np.asarray(r["path"], dtype=float)
                if len(path) < 1:
                    continue
                col = REACHED_RGB if r["reached"] else FAILED_RGB
                ent = f"world/{experiment}/{_name(str(r[key]))}/run_{r['index']:04d}"
                rec.log(ent, rr.LineStrips3D([path], colors=[col], radii=0.0015), static=True)
                rec.log(f"{ent}/start", rr.Points3D(path[:1], colors=[col], radii=0.005),
                        static=True)
    return Path(rrd)
