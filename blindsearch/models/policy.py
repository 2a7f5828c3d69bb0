"""Control outputs from a policy model: direction-consistent GMR, plain GMR, sampling.

All three share one call, ``direction(x_hat, U, current_direction) -> (3,) unit vector``,
where ``U`` is the RAW value of the model's ``u_feature`` (the policy rescales it with the
model's recorded bounds). Each conditions the model on (x̂, U) through the mixture's
cached :class:`~blindsearch.models.mixture.Conditioner`, so a step costs a few
microseconds of numpy, not K Cholesky factorisations.

Direction-consistent GMR (the paper's eq. 9-10), for a conditional with weights pi_k and
direction means m_k (unit u_k = m_k / |m_k|) and the current heading d::

    alpha_k = pi_k * exp(-arccos(clip(<d, u_k>, -1, 1)) / tau),   alpha /= sum(alpha)
    xdot    = sum_k alpha_k m_k,   returned as xdot / |xdot|

With ``tau = 1`` (the paper) the current heading is favoured exp(pi/2) ~ 4.8x over a
90-degree turn and exp(pi) ~ 23x over reversing; a larger ``temperature`` weakens the
preference (``inf`` gives plain GMR), a smaller one strengthens it.

Mode switching (the paper: "when the mode suddenly disappears ... another present mode is
selected at random"). A component *agrees* with the heading when ``<d, u_k> >= agree_cos``
(0.5, i.e. within 60 degrees, the authors' planner's threshold). Let ``a`` be the conditional
weight of the agreeing components. The policy switches -- samples a component by its
conditional weight and takes its direction as the new heading -- when

* ``a < min_agree_weight``: no component (with any real weight) agrees with the heading; or
* ``a < collapse_ratio * a_prev``: the weight of the followed mode collapsed since the last
  step (``a_prev`` is the agreeing weight of the previous output).

A raw agreement test over all components, as in the authors' code, almost never fires in a
101-component model (some component always points roughly the right way, even with weight
1e-30); weighting it by the conditional makes the rule mean what the paper says.
"""

from __future__ import annotations

import math

import numpy as np

from blindsearch.models.model import DIRECTION_DIMS, INPUT_DIMS, PolicyModel

_TINY = 1e-12


def _unit_or_none(v: np.ndarray | None) -> np.ndarray | None:
    if v is None:
        return None
    v = np.asarray(v, dtype=np.float64)
    if v.shape != (3,):
        v = v.reshape(3)
    n = math.sqrt(float(v @ v))
    if not n >= _TINY or n == math.inf:  # zero, nan or inf: no usable heading
        return None
    return v / n


class _Base:
    """Shared plumbing: the cached conditioner and the (x̂, raw U) -> input vector map."""

    def __init__(self, model: PolicyModel, clip_u: bool = True):
        if tuple(model.dims) != ("dx", "dy", "dz", "bx", "by", "bz", "U"):
            raise ValueError(f"a policy model needs dims dx..U, got {model.dims}")
        self.model = model
        self.clip_u = bool(clip_u)
        self._cond = model.gmm.conditioner(INPUT_DIMS)
        assert self._cond.out_dims == DIRECTION_DIMS
        lo, hi = model.u_bounds
        self._u_lo, self._u_scale = lo, 1.0 / (hi - lo)
        self._x = np.empty(4)
        self.last_weights: np.ndarray | None = None
        self.n_switches = 0
        self._last: np.ndarray | None = None

    def _conditional(self, x_hat: np.ndarray, raw_u: float) -> tuple[np.ndarray, np.ndarray]:
        x = self._x
        x[:3] = x_hat
        u = (float(raw_u) - self._u_lo) * self._u_scale
        if self.clip_u:
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)  # (nan passes through)
        x[3] = u
        pi, m = self._cond.evaluate_one(x)
        # A non-finite input makes every weight nan; one scalar test catches it.
        if not pi[0] == pi[0]:
            raise ValueError(f"non-finite belief input x_hat={x_hat}, U={raw_u}")
        return pi, m

    def reset(self) -> None:
        """Forget the heading and the counters (a new episode)."""
        self.last_weights = None
        self.n_switches = 0
        self._last = None

    def expectation(self, x_hat: np.ndarray, raw_u: float | np.ndarray) -> np.ndarray:
        """Plain GMR ``E[xdot | x̂, U]`` (not normalised), batched: (N, 3) or (3,)."""
        X = self.model.inputs(x_hat, raw_u, clip=self.clip_u)
        return self._cond.regress(X)


class PlainGMR(_Base):
    """Plain Gaussian mixture regression: the conditional expectation, normalised.

    Opposite strategies cancel (the reason the paper does not use it as its controller);
    ``last_magnitude`` holds ``|E[xdot | x̂, U]|`` so a caller can see it happen. When the
    expectation is exactly zero the current heading (or the last output) is returned, and
    a zero vector only if there is neither.
    """

    def __init__(self, model: PolicyModel, clip_u: bool = True):
        super().__init__(model, clip_u)
        self.last_magnitude = float("nan")

    def direction(self, x_hat: np.ndarray, U: float, current_direction: np.ndarray | None = None
                  ) -> np.ndarray:
        """Unit direction of the conditional expectation at belief (x̂, raw U)."""
        pi, m = self._conditional(x_hat, U)
        v = pi @ m
        n = float(np.sqrt(v @ v))
        self.last_weights = pi
        self.last_magnitude = n
        if n < _TINY:
            ref = _unit_or_none(current_direction)
            out = ref if ref is not None else (self._last if self._last is not None
                                               else np.zeros(3))
        else:
            out = v / n
        self._last = out
        return out


class SampledGMR(_Base):
    """Sample a direction from the conditional ``P(xdot | x̂, U)`` at every step.

    A component is drawn by conditional weight, then a direction from its Gaussian, and
    normalised. ``n_switches`` counts the steps whose drawn component differs from the
    previous step's: the flipping the paper warns about.
    """

    def __init__(self, model: PolicyModel, rng: np.random.Generator, clip_u: bool = True):
        super().__init__(model, clip_u)
        self.rng = rng
        self.component: int | None = None

    def reset(self) -> None:
        super().reset()
        self.component = None

    def direction(self, x_hat: np.ndarray, U: float, current_direction: np.ndarray | None = None
                  ) -> np.ndarray:
        """A unit direction drawn from the conditional at belief (x̂, raw U)."""
        pi, m = self._conditional(x_hat, U)
        k = _draw(pi, self.rng)
        v = m[k] + self._cond.cholesky[k] @ self.rng.standard_normal(3)
        if self.component is not None and k != self.component:
            self.n_switches += 1
        self.component = k
        self.last_weights = pi
        n = float(np.sqrt(v @ v))
        out = v / n if n >= _TINY else _unit_or_none(m[k])
        if out is None:
            out = np.zeros(3)
        self._last = out
        return out


def _draw(p: np.ndarray, rng: np.random.Generator) -> int:
    """One index drawn with probabilities ``p`` (cumsum + searchsorted: ~2 us)."""
    c = np.cumsum(p)
    k = int(np.searchsorted(c, rng.random() * c[-1], side="right"))
    return min(k, p.shape[0] - 1)


class DirectionConsistentGMR(_Base):
    """Direction-consistent GMR (the paper's controller), with mode switching.

    Parameters
    ----------
    model : PolicyModel
    rng : numpy.random.Generator
        Drives the first-step and switch samples; the policy is deterministic given it.
    temperature : float
        tau in ``exp(-angle / tau)``; 1 is the paper's.
    agree_cos : float
        A component agrees with the heading when the cosine is at least this (0.5).
    min_agree_weight : float
        Switch when the agreeing components' conditional weight is below this (0.02).
    collapse_ratio : float
        Switch when that weight fell below this fraction of the previous step's (0.1).
    clip_u : bool
        Clip the rescaled U to [0, 1] (see :meth:`PolicyModel.scale_u`).

    Attributes
    ----------
    last_weights : (K,) the normalised alpha of the last step (what produced the output)
    last_conditional_weights : (K,) the conditional pi_k(x̂, U) of the last step
    followed : int, the component with the largest alpha at the last step
    n_switches : int, mode switches since :meth:`reset` (the first choice is not one, even
        when a heading was given on the first step and no component agreed with it)
    last_switched : bool, whether the last step switched (or made the first choice)
    """

    def __init__(self, model: PolicyModel, rng: np.random.Generator | None = None, *,
                 temperature: float = 1.0, agree_cos: float = 0.5,
                 min_agree_weight: float = 0.02, collapse_ratio: float = 0.1,
                 clip_u: bool = True):
        super().__init__(model, clip_u)
        if rng is None:
            raise ValueError("DirectionConsistentGMR needs an explicit numpy Generator (rng=)")
        if not temperature > 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        if not -1.0 <= agree_cos <= 1.0:
            raise ValueError(f"agree_cos must be in [-1, 1], got {agree_cos}")
        self.rng = rng
        self.temperature = float(temperature)
        self.agree_cos = float(agree_cos)
        self.min_agree_weight = float(min_agree_weight)
        self.collapse_ratio = float(collapse_ratio)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._prev_agree: float | None = None
        self.last_conditional_weights: np.ndarray | None = None
        self.last_switched = False

    @property
    def followed(self) -> int | None:
        """The component with the largest alpha at the last step (None before the first)."""
        return None if self.last_weights is None else int(np.argmax(self.last_weights))

    def direction(self, x_hat: np.ndarray, U: float, current_direction: np.ndarray | None = None
                  ) -> np.ndarray:
        """The unit direction to follow at belief (x̂, raw U).

        Parameters
        ----------
        x_hat : (3,) believed position (m, table frame)
        U : float
            Raw value of the model's ``u_feature`` (nats for H_upper, metres for sigma_max).
        current_direction : (3,) or None
            The current heading (any length). ``None`` or zero: the policy's own last output;
            if there is none either (first step, after :meth:`reset`), a component is sampled
            from the conditional.
        """
        pi, m = self._conditional(x_hat, U)
        # Cosines with the unit means, without forming them: (m @ d) / |m|.
        norms = np.sqrt(np.einsum("ij,ij->i", m, m))
        np.maximum(norms, _TINY, out=norms)
        ref = _unit_or_none(current_direction)
        if ref is None:
            ref = self._last
        switched = False
        if ref is None:
            k = _draw(pi, self.rng)
            ref = m[k] / norms[k]
            switched = True  # the first choice; not counted in n_switches
            c = m @ ref
            c /= norms
        else:
            c = m @ ref
            c /= norms
            agree = float(pi @ (c >= self.agree_cos))
            collapsed = (self._prev_agree is not None
                         and agree < self.collapse_ratio * self._prev_agree)
            if agree < self.min_agree_weight or collapsed:
                k = _draw(pi, self.rng)
                ref = m[k] / norms[k]
                c = m @ ref
                c /= norms
                switched = True
                if self._last is not None:  # re-choosing on the very first step is no switch
                    self.n_switches += 1
        np.minimum(c, 1.0, out=c)
        np.maximum(c, -1.0, out=c)
        alpha = np.arccos(c)
        alpha *= -1.0 / self.temperature
        np.exp(alpha, out=alpha)
        alpha *= pi
        total = float(alpha.sum())
        if not total > 0:  # every product underflowed (tiny temperature): redo in log space
            alpha = np.log(np.maximum(pi, 1e-300)) - np.arccos(c) / self.temperature
            alpha = np.exp(alpha - alpha.max())
            total = float(alpha.sum())
        alpha /= total
        v = alpha @ m
        n = math.sqrt(float(v @ v))
        out = v / n if n >= _TINY else ref
        c_out = m @ out
        c_out /= norms
        self._prev_agree = float(pi @ (c_out >= self.agree_cos))
        self.last_weights = alpha
        self.last_conditional_weights = pi
        self.last_switched = switched
        self._last = out
        return out
