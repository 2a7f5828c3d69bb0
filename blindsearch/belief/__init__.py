"""Belief reconstruction: regularised particle filter over the hand position, touch
likelihood, belief GMM (weighted mean-shift + EM), entropy bounds, training triples.

Public interface:

* :class:`ParticleFilter` (``predict``, ``update``, ``particles``, ``weights``, ``ess``);
* :class:`GridFilter`, the exact point-mass filter on the same models (the reference);
* :class:`BeliefTracker` and :class:`BeliefSummary`;
* :func:`fit_belief_gmm` (:func:`fit_belief_mixture`, :class:`BeliefGMM`) and
  :func:`entropy_bounds`.
"""

from blindsearch.belief.entropy import entropy_bounds
from blindsearch.belief.filter import ParticleFilter
from blindsearch.belief.gmm import BeliefGMM, fit_belief_gmm, fit_belief_mixture
from blindsearch.belief.grid import GridFilter
from blindsearch.belief.models import HUMAN_MOTION, ROBOT_MOTION, MotionModel, TouchModel
from blindsearch.belief.tracker import BeliefSummary, BeliefTracker

__all__ = [
    "HUMAN_MOTION",
    "ROBOT_MOTION",
    "BeliefGMM",
    "BeliefSummary",
    "BeliefTracker",
    "GridFilter",
    "MotionModel",
    "ParticleFilter",
    "TouchModel",
    "entropy_bounds",
    "fit_belief_gmm",
    "fit_belief_mixture",
]
