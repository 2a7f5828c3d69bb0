"""blindsearch.control: the arm, the search controllers, their safety reflexes, the loop.

Public names (imported lazily, so ``blindsearch --help`` stays fast):

* :func:`make_controller` (``gmr``, ``gmr-plain``, ``greedy``, ``hybrid``, ``infogain``),
  :data:`CONTROLLER_NAMES`, :class:`Controller` (the base class) and :class:`SearchController`
  (the protocol the loop needs), :class:`SpeedLaw`;
* the reflex layer: :class:`ReflexArbiter`, :data:`REFLEXES`, :data:`DEFAULT_REFLEXES`,
  :func:`make_reflexes`, and the :class:`Percept` every controller observes;
* :func:`run_episode`, :class:`Teleport`, :class:`EpisodeResult`; its parts
  :class:`Stepper` (one control period), :class:`Recorder` (the trajectory,
  :data:`TRAJECTORY_COLUMNS`) and :func:`episode_summary` (the metrics);
* the arms: :class:`Arm`, :class:`StepInfo`, :data:`ARMS`, :func:`make_arm`,
  :class:`PointProbe` (the kinematic stand-in for the WAM);
* :func:`run_rollouts` (many seeded runs written to a directory).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "make_controller": "blindsearch.control.controllers",
    "CONTROLLER_NAMES": "blindsearch.control.controllers",
    "Controller": "blindsearch.control.controllers",
    "SearchController": "blindsearch.control.controllers",
    "SpeedLaw": "blindsearch.control.controllers",
    "ReflexArbiter": "blindsearch.control.reflexes",
    "REFLEXES": "blindsearch.control.reflexes",
    "DEFAULT_REFLEXES": "blindsearch.control.reflexes",
    "make_reflexes": "blindsearch.control.reflexes",
    "Percept": "blindsearch.control.percept",
    "run_episode": "blindsearch.control.loop",
    "Teleport": "blindsearch.control.stepper",
    "EpisodeResult": "blindsearch.control.loop",
    "Stepper": "blindsearch.control.stepper",
    "Recorder": "blindsearch.control.recorder",
    "TRAJECTORY_COLUMNS": "blindsearch.control.recorder",
    "episode_summary": "blindsearch.control.metrics",
    "Arm": "blindsearch.control.arm",
    "StepInfo": "blindsearch.control.arm",
    "ARMS": "blindsearch.control.arm",
    "make_arm": "blindsearch.control.arm",
    "PointProbe": "blindsearch.control.kinematic",
    "run_rollouts": "blindsearch.control.rollout",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'blindsearch.control' has no attribute {name!r}")
    return getattr(importlib.import_module(mod), name)
