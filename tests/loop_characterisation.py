"""Run the closed-loop scenarios that pin the control layer's behaviour, write them to npz.

Used by ``test_loop_characterisation.py``: the same scenarios are run by the code at a
pinned commit (in a subprocess, from ``git archive``) and by the working tree, and must
give bit-identical trajectories. Only the public API both have in common is used
(``make_controller``, ``run_episode``, the summary), so this file runs on either.

Usage: ``python tests/loop_characterisation.py OUT.npz [SCENARIO ...]``
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

MODEL = Path(__file__).resolve().parents[1] / "data" / "policy_model"

#: name -> run: controller, arm, start (region or point), seed, time budget (s), and optional
#: initial belief and teleport (``Teleport`` keywords). Chosen from a survey of seeds 0-2 of
#: every region on both arms with the learned model so that together they exercise every
#: reflex: blocked (point right 0), the lifts and the wall lifts, the air descent and the
#: return (point right 1; wam right 1 the lifts and descents on the arm), and the paper's
#: false-belief experiment (a teleport once localised, the recovery particles, the
#: reflexes after it). Re-chosen on b90c289 (the return reflex's band level with the top,
#: which takes the tip back before the arm's reach or a side face stops it on the earlier
#: choices, point front 1 and wam left 0) and before that on 3f928d9.
SCENARIOS: dict[str, dict] = {
    "gmr-point-right-0": {"controller": "gmr", "arm": "point", "start": "right", "seed": 0,
                          "budget": 30.0},
    "gmr-point-right-1": {"controller": "gmr", "arm": "point", "start": "right", "seed": 1,
                          "budget": 30.0},
    "gmr-point-teleport": {"controller": "gmr", "arm": "point", "start": [-0.2, 0.25, 0.05],
                           "seed": 0, "budget": 15.0, "init": "perfect",
                           "teleport": {"target": (-0.15, -0.25, 0.10), "below": 0.01,
                                        "min_time": 1.0}},
    "gmr-wam-right-1": {"controller": "gmr", "arm": "wam", "start": "right", "seed": 1,
                        "budget": 20.0},
}

#: Trajectory columns compared bit for bit (and the mode and the policy's weights).
COLUMNS = ("t", "x", "y", "z", "bx", "by", "bz", "U", "H_lower", "sigma_max", "u_scaled",
           "n_modes", "ess", "vx", "vy", "vz", "speed", "contact_force", "n_switches",
           "q0", "q1", "q2", "q3", "q4", "q5", "q6", "resampled", "reinit", "goal_touched",
           "teleported")
#: Reflex activation counts, under the names of the summary before the reflex layer.
COUNTS = ("n_blocked", "n_lifts", "n_wall_lifts", "n_descents", "n_returns")


def counts(summary: dict) -> dict[str, int]:
    """The reflex counts of a run summary, whichever layout it has."""
    if "reflexes" not in summary:
        return {k: int(summary[k]) for k in COUNTS}
    r = summary["reflexes"]

    def get(name: str, key: str = "activations") -> int:
        return int(r.get(name, {}).get(key, 0))

    return {"n_blocked": get("blocked"), "n_lifts": get("lift"),
            "n_wall_lifts": get("lift", "wall"), "n_descents": get("descend"),
            "n_returns": get("return")}


def run(name: str) -> dict[str, np.ndarray]:
    from blindsearch.control import Teleport, make_controller, run_episode
    from blindsearch.models import load
    from blindsearch.scene import Scene

    s = SCENARIOS[name]
    scene = Scene.default()
    c = make_controller(s["controller"], model=load(MODEL), scene=scene)
    tel = Teleport(**s["teleport"]) if "teleport" in s else None
    r = run_episode(c, scene, s["start"], np.random.default_rng(s["seed"]), teleport=tel,
                    arm=s["arm"], init=s.get("init"), time_budget=s["budget"])
    out = {f"{name}/{col}": r.trajectory[col].to_numpy(dtype=float) for col in COLUMNS}
    out[f"{name}/mode"] = r.trajectory["mode"].to_numpy(dtype=str)
    weights = list(r.trajectory["mode_weights"])
    out[f"{name}/weights"] = np.concatenate([np.asarray(w, np.float32) for w in weights])
    out[f"{name}/weights_len"] = np.array([len(w) for w in weights])
    out[f"{name}/counts"] = np.array([counts(r.summary)[k] for k in COUNTS])
    out[f"{name}/reached"] = np.array(bool(r.reached))
    return out


def main(argv: list[str]) -> None:
    import blindsearch

    names = argv[1:] or list(SCENARIOS)
    out: dict[str, np.ndarray] = {"package": np.array(str(Path(blindsearch.__file__).parent))}
    for n in names:
        out.update(run(n))
    np.savez(argv[0], **out)


if __name__ == "__main__":
    main(sys.argv[1:])
