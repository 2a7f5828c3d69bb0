"""The policy model: a 7-D mixture over (direction, believed position, uncertainty).

A :class:`PolicyModel` is the joint density ``P(xdot, x̂, U)`` of the paper (eq. 7) plus
what a controller needs to query it the same way it was trained: which belief quantity
feeds U and how that raw value was rescaled to [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from blindsearch.models.mixture import GaussianMixture

#: Dimension names, in the model's order: direction (3), believed position (3), U (1).
DIMS: tuple[str, ...] = ("dx", "dy", "dz", "bx", "by", "bz", "U")
#: Indices of the direction (output) and of the conditioning inputs (x̂, U).
DIRECTION_DIMS: tuple[int, ...] = (0, 1, 2)
INPUT_DIMS: tuple[int, ...] = (3, 4, 5, 6)
#: Belief quantities that may feed U (BeliefSummary fields / triples columns).
U_FEATURES: tuple[str, ...] = ("H_upper", "sigma_max", "H_lower")


@dataclass
class PolicyModel:
    """A learned (or imported) search policy model.

    Parameters
    ----------
    gmm : GaussianMixture
        7-D mixture in the order of ``dims``.
    u_feature : str
        Which belief quantity is the raw U: ``"H_upper"`` (entropy upper bound, nats; the
        paper's choice) or ``"sigma_max"`` (largest standard deviation of the heaviest belief
        component, metres), or ``"H_lower"``.
    u_bounds : (float, float)
        Raw values mapped to 0 and 1: ``U = (raw - lo) / (hi - lo)``.
    dims : tuple of str
        Dimension names (always :data:`DIMS` for a policy).
    scene_name : str
        The scene the demonstrations were recorded in (positions are in its table frame).
    u_floor : float or None
        Rescaled U below which the training data is thin (``blindsearch fit``: the 10 %
        quantile of the training triples' U). The controllers condition on
        ``max(U, u_floor)`` by default (``GMRController``); None (e.g. an imported model):
        no floor.
    provenance : dict
        Where the model came from (data hash, seed, software version, repairs, ...).
    """

    gmm: GaussianMixture
    u_feature: str = "H_upper"
    u_bounds: tuple[float, float] = (0.0, 1.0)
    dims: tuple[str, ...] = DIMS
    scene_name: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)
    u_floor: float | None = None

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.u_bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(f"u_bounds must be finite with hi > lo, got {self.u_bounds}")
        self.u_bounds = (lo, hi)
        self.dims = tuple(self.dims)
        if self.gmm.n_dims != len(self.dims):
            raise ValueError(f"the mixture is {self.gmm.n_dims}-D but dims has {len(self.dims)}")
        if self.u_floor is not None:
            f = float(self.u_floor)
            if not 0.0 <= f <= 1.0:
                raise ValueError(f"u_floor must be in [0, 1] or None, got {self.u_floor}")
            self.u_floor = f
        if self.u_feature not in U_FEATURES:
            raise ValueError(f"u_feature must be one of {U_FEATURES}, got {self.u_feature!r}")

    def policy_input(self, u_floor: float | str | None = "auto",
                     frame_offset: Any = (0.0, 0.0, 0.0)) -> PolicyInput:
        """How a robot's belief is handed to this policy (see :class:`PolicyInput`).

        ``u_floor``: "auto" (default) takes the model's recorded :attr:`u_floor`, a number
        in [0, 1] sets one, None: no floor.
        """
        if isinstance(u_floor, str):
            if u_floor != "auto":
                raise ValueError(f"u_floor must be a number, 'auto' or None, got {u_floor!r}")
            u_floor = self.u_floor
        return PolicyInput(self.u_feature, self.u_bounds, u_floor,
                           tuple(float(v) for v in np.asarray(frame_offset,
                                                              dtype=float).reshape(3)))

    @property
    def n_components(self) -> int:
        """K."""
        return self.gmm.n_components

    def scale_u(self, raw: float | np.ndarray, clip: bool = True) -> float | np.ndarray:
        """Rescale the raw ``u_feature`` value(s) to the model's [0, 1] U.

        Parameters
        ----------
        raw : float or array
        clip : bool
            Clip to [0, 1] (default). The mixture has seen no data outside the training
            range; clipping queries to it keeps the policy on the data instead of
            extrapolating the Gaussians' tails.
        """
        lo, hi = self.u_bounds
        u = (np.asarray(raw, dtype=np.float64) - lo) / (hi - lo)
        if clip:
            u = np.clip(u, 0.0, 1.0)
        return float(u) if np.ndim(u) == 0 else u

    def inputs(self, x_hat: np.ndarray, raw_u: float | np.ndarray, clip: bool = True
               ) -> np.ndarray:
        """Conditioning inputs ``(bx, by, bz, U)``: (4,) for one belief, (N, 4) for many."""
        x_hat = np.asarray(x_hat, dtype=np.float64)
        u = np.asarray(self.scale_u(raw_u, clip=clip), dtype=np.float64)
        if x_hat.ndim == 1:
            return np.concatenate([x_hat, u.reshape(1)])
        return np.column_stack([x_hat, np.broadcast_to(u, x_hat.shape[:1])])


@dataclass(frozen=True)
class PolicyInput:
    """The transforms of a policy's input: from a robot's belief to the (x̂, raw U) the
    mixture is conditioned on.

    * ``u_floor``: condition on ``max(U, u_floor)`` (rescaled U in [0, 1]). The robot's
      odometry is precise, so it localises more tightly than the demonstrators and its U
      runs below their data; there the conditional is decided by the U tails of a few
      broad, table-wide components and can point away from the goal, or up, off the table
      (docs/control.md). ``blindsearch fit`` records the 10 % quantile of the training U
      as the model's floor; None: no floor.
    * ``frame_offset``: added to x̂: the model's position frame relative to the table
      frame of the fingertip centre (e.g. a model learned from a tracked hand whose marker
      sat higher above the table than the robot's fingertip centre).

    Calling it maps ``(x_hat, raw_u)`` to the conditioning pair; the logged U is not
    affected.
    """

    u_feature: str
    u_bounds: tuple[float, float]
    u_floor: float | None = None
    frame_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.u_floor is not None and not 0.0 <= self.u_floor <= 1.0:
            raise ValueError("u_floor must be in [0, 1]")
        lo, hi = self.u_bounds
        # Derived once: the floor in raw units and the offset as an array.
        object.__setattr__(self, "_raw_floor", None if self.u_floor is None
                           else lo + float(self.u_floor) * (hi - lo))
        object.__setattr__(self, "_offset", np.asarray(self.frame_offset, dtype=float))

    def __call__(self, x_hat: np.ndarray, raw_u: float) -> tuple[np.ndarray, float]:
        """``(x_hat + frame_offset, max(raw_u, floor))``."""
        if self._raw_floor is not None:
            raw_u = max(raw_u, self._raw_floor)
        return np.asarray(x_hat, dtype=float) + self._offset, raw_u

    def config(self) -> dict[str, Any]:
        return {"u_feature": self.u_feature, "u_floor": self.u_floor,
                "frame_offset": list(self.frame_offset)}
