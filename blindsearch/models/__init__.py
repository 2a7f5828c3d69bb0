"""Policy models: the 7-D search-strategy GMM, its fitting, files, and GMR controllers.

Public interface:

* :class:`GaussianMixture` -- ``condition``, ``regress``, ``logpdf``, ``sample``, ``marginal``,
  with cached per-``in_dims`` conditioning;
* :class:`PolicyModel` -- the mixture plus its U feature and scaling, scene and provenance;
  :class:`PolicyInput` (``PolicyModel.policy_input``) -- the transforms of the policy's input
  (U floor, frame offset);
* :func:`load` / :func:`save` -- ``.npz`` (no pickle) + JSON model files;
* :class:`DirectionConsistentGMR`, :class:`PlainGMR`, :class:`SampledGMR` --
  ``.direction(x_hat, U, current_direction) -> (3,) unit``;
* :func:`fit_policy` -- segmented BIC sweep + joint EM refit from training triples;
* :func:`import_chambrier` -- the authors' published ASCII models.

Depends on numpy, scipy and scikit-learn only (plus ``blindsearch.errors``/``outputs``/
``parallel``); never on the scene or the belief.
"""

from __future__ import annotations

import importlib
from typing import Any

# Lazy attributes (PEP 562): ``blindsearch --help`` imports ``blindsearch.models.commands``,
# which must not pull in scipy and scikit-learn.
_WHERE = {
    "DEFAULT_U_BOUNDS": "chambrier", "ModelRepairWarning": "chambrier",
    "import_chambrier": "chambrier",
    "load": "files", "save": "files",
    "SEGMENTATIONS": "fit", "FitReport": "fit", "fit_policy": "fit", "plot_bic": "fit",
    "Conditioner": "mixture", "GaussianMixture": "mixture",
    "DIMS": "model", "PolicyInput": "model", "PolicyModel": "model",
    "DirectionConsistentGMR": "policy", "PlainGMR": "policy", "SampledGMR": "policy",
}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'blindsearch.models' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"blindsearch.models.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
