"""blindsearch.control: the arm, the search controllers and the closed loop.

Public names (imported lazily, so ``blindsearch --help`` stays fast):

* :func:`make_controller` (``gmr``, ``gmr-plain``, ``greedy``, ``hybrid``, ``infogain``),
  :data:`CONTROLLER_NAMES`, :class:`SpeedLaw`;
* :func:`run_episode`, :class:`Teleport`, :class:`EpisodeResult`, :data:`ARMS`
  (``wam``, ``point``), :func:`make_arm`;
* :class:`PointProbe`, :class:`StepInfo` (the kinematic stand-in for the WAM);
* :func:`run_rollouts` (many seeded runs written to a directory).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "make_controller": "blindsearch.control.controllers",
    "CONTROLLER_NAMES": "blindsearch.control.controllers",
    "SpeedLaw": "blindsearch.control.controllers",
    "run_episode": "blindsearch.control.loop",
    "Teleport": "blindsearch.control.loop",
    "EpisodeResult": "blindsearch.control.loop",
    "ARMS": "blindsearch.control.loop",
    "make_arm": "blindsearch.control.loop",
    "PointProbe": "blindsearch.control.kinematic",
    "StepInfo": "blindsearch.control.kinematic",
    "run_rollouts": "blindsearch.control.rollout",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'blindsearch.control' has no attribute {name!r}")
    return getattr(importlib.import_module(mod), name)
