"""Fit the 7-D policy GMM to training triples: segment, BIC per segment, joint refit.

The recipe of the paper (section V-B) and ``method.md`` section 5:

1. **Segment** the triples with a named, overridable rule (:data:`SEGMENTATIONS`). The
   default, ``"air+heading"``: off the table (the real sensation says air,
   ``s_air > 0.5``) vs on it, and on-table triples by the dominant horizontal direction of
   motion (+x, -x, +y, -y): 5 segments.
2. In each segment, sweep K over a range with EM (full covariances;
   :class:`~blindsearch.models.em.WeightedGaussianMixture`, scikit-learn's
   ``GaussianMixture`` vectorised over the components; in waves of increasing K,
   stopping ``patience`` K values past a clear minimum), keep the whole BIC curve and
   pick the K of least BIC; then refit that K from ``n_restarts_chosen`` independent
   seeds and keep the most likely. The
   (segment, K) fits are independent tasks run in worker processes with BLAS pinned
   to one thread (:func:`blindsearch.parallel.map_tasks`), heaviest first.
3. **Concatenate** the chosen segment models, weights scaled by segment size, and use them
   to initialise a final EM over all triples.

Scaling. EM runs on standardised data (each of the 7 columns minus its mean, over its
standard deviation, over all training triples) and the result is mapped back exactly.
Directions (unit), positions (~0.3 m) and U ([0, 1]) then share one meaning of
``reg_covar``; BIC differences between K are unchanged by the affine map (the Jacobian
term is the same constant for every K).

U. ``u_feature`` picks the belief quantity (``"H_upper"``, the paper's, or
``"sigma_max"``, which the kinematic prototype found a clearer sign of being localised);
it is rescaled to [0, 1] with ``u_bounds``. Default bounds: the min and max of that
quantity over the training triples -- the authors' min-max map, needing no scene
constants (models may not depend on the scene), and recorded in the model so the policy
applies exactly the same map; at run time values outside are clipped. The model also
records ``u_floor``, the ``u_floor_quantile`` (default 10 %) quantile of the training U:
below it the data is thin (1 % of the triples lie below about 0.1), and a robot, whose
odometry is precise, localises below the demonstrators and would be conditioned where
the mixture is decided by the U tails of a few broad components (docs/control.md); the
controllers condition on ``max(U, u_floor)`` by default.

Guarantee. The final model's log-likelihood is at least the concatenated initialisation's:
EM does not decrease it, and if numerical regularisation ever made it do so the
initialisation would be kept (recorded as ``final_em_kept_init`` in the report).
"""

from __future__ import annotations

import hashlib
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.errors import BadInput
from blindsearch.models.mixture import GaussianMixture
from blindsearch.models.model import DIMS, U_FEATURES, PolicyModel
from blindsearch.parallel import resolve_workers

DIRECTION_COLUMNS = ("dx", "dy", "dz")
BELIEF_COLUMNS = ("bx", "by", "bz")

#: A segmentation rule: triples DataFrame -> one string label per row.
SegmentRule = Callable[[Any], np.ndarray]


#: Largest magnitude a training value may have (positions in m, U in nats, directions):
#: beyond it the EM's squares overflow, so such a file is refused, not fitted.
MAX_TRIPLE_VALUE = 1e6


# ---- segmentation rules --------------------------------------------------------------

def is_air(triples: Any, threshold: float = 0.5) -> np.ndarray:
    """(N,) bool: the real sensation says the hand is in the air (``s_air > threshold``)."""
    return np.asarray(triples["s_air"], dtype=np.float64) > threshold


def heading_label(triples: Any) -> np.ndarray:
    """(N,) labels ``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``: the dominant horizontal direction.

    Ties (|dx| == |dy|) go to x.
    """
    dx = np.asarray(triples["dx"], dtype=np.float64)
    dy = np.asarray(triples["dy"], dtype=np.float64)
    along_x = np.abs(dx) >= np.abs(dy)
    return np.where(along_x, np.where(dx >= 0, "+x", "-x"), np.where(dy >= 0, "+y", "-y"))


def segment_air_heading(triples: Any) -> np.ndarray:
    """The paper's 5 segments: ``"air"``, and ``"table+x"``, ``"table-x"``, ``"table+y"``,
    ``"table-y"`` for on-table triples by dominant horizontal heading."""
    return np.where(is_air(triples), "air", np.char.add("table", heading_label(triples)))


def segment_air_table(triples: Any) -> np.ndarray:
    """Two segments: ``"air"`` and ``"table"``."""
    return np.where(is_air(triples), "air", "table")


def segment_none(triples: Any) -> np.ndarray:
    """One segment, ``"all"`` (a single BIC sweep over all triples)."""
    return np.full(len(triples), "all")


#: Named segmentation rules (``--segmentation``); pass any callable to override.
SEGMENTATIONS: dict[str, SegmentRule] = {
    "air+heading": segment_air_heading,
    "air+table": segment_air_table,
    "none": segment_none,
}


# ---- report --------------------------------------------------------------------------
@dataclass
class SegmentFit:
    """One segment's BIC sweep."""

    name: str
    n: int
    k_values: list[int]
    bic: list[float]
    log_likelihood: list[float]  # mean per triple, standardised units, per K
    chosen_k: int
    at_upper_bound: bool  # BIC was still falling at the largest K tried
    stopped_at: int | None = None  # largest K fitted when patience ended the sweep early


@dataclass
class FitReport:
    """What :func:`fit_policy` did; ``to_dict()`` is JSON-ready."""

    n_triples: int
    n_dropped: int
    u_feature: str
    u_bounds: tuple[float, float]
    u_floor: float | None
    segmentation: str
    segments: list[SegmentFit]
    skipped_segments: dict[str, int]
    total_k: int
    log_likelihood_init: float  # mean per triple, original units (nats)
    log_likelihood_final: float
    final_n_iter: int
    final_converged: bool
    final_em_kept_init: bool
    final_em_delta: float  # final EM's log-likelihood minus the initialisation's, per triple
    seconds: dict[str, float] = field(default_factory=dict)
    #: The concatenated initialisation (original units); not part of ``to_dict()``.
    init_gmm: GaussianMixture | None = field(default=None, repr=False, compare=False)

    @property
    def k_per_segment(self) -> dict[str, int]:
        """{segment name: chosen K}."""
        return {s.name: s.chosen_k for s in self.segments}

    def to_dict(self) -> dict[str, Any]:
        # asdict() would deep-copy the mixture; it is not JSON and stays out.
        d = {f: getattr(self, f) for f in self.__dataclass_fields__ if f != "init_gmm"}
        d["segments"] = [asdict(s) for s in self.segments]
        d["k_per_segment"] = self.k_per_segment
        return d


# ---- data ----------------------------------------------------------------------------
def training_matrix(triples: Any, u_feature: str = "H_upper",
                    u_bounds: tuple[float, float] | None = None, source: str | None = None
                    ) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """The (N, 7) training matrix (dx, dy, dz, bx, by, bz, U in [0, 1]) from triples.

    Rows used: ``moving`` (when that column exists) with finite direction, belief and U,
    and a non-zero direction (re-normalised to unit length).

    Returns
    -------
    X : (N, 7) float64
    keep : (len(triples),) bool, which rows were used
    u_bounds : the bounds applied (the data's min/max when not given)
    """
    if u_feature not in U_FEATURES:
        raise BadInput(f"unknown u_feature {u_feature!r} (known: {', '.join(U_FEATURES)})",
                       source, "option u_feature")
    need = [*DIRECTION_COLUMNS, *BELIEF_COLUMNS, u_feature]
    columns = getattr(triples, "columns", ())
    for c in need:
        if c not in columns:
            raise BadInput("missing column", source, f"column '{c}'")
    try:
        raw = np.column_stack([np.asarray(triples[c], dtype=np.float64) for c in need])
    except (TypeError, ValueError) as e:
        raise BadInput(f"non-numeric training column ({e})", source) from None
    with np.errstate(invalid="ignore"):
        big = np.abs(raw) > MAX_TRIPLE_VALUE  # NaN rows are dropped below, not refused
    if big.any():
        i, j = (int(v[0]) for v in np.nonzero(big))
        raise BadInput(f"{raw[i, j]:g} is beyond +-{MAX_TRIPLE_VALUE:g} (metres and nats are "
                       "small numbers: another unit, or a damaged file?)", source,
                       f"row {i}, column '{need[j]}'")
    keep = np.all(np.isfinite(raw), axis=1)
    if "moving" in columns:
        keep &= np.asarray(triples["moving"], dtype=bool)
    norm = np.linalg.norm(raw[:, :3], axis=1)
    keep &= norm > 1e-9
    X = raw[keep].copy()
    X[:, :3] /= norm[keep, None]
    if X.shape[0] == 0:
        raise BadInput("no usable training triples (moving, finite, non-zero direction)",
                       source)
    if u_bounds is None:
        lo, hi = float(X[:, 6].min()), float(X[:, 6].max())
        if not hi > lo:  # constant U: any unit-width map keeps it a valid input
            hi = lo + 1.0
        u_bounds = (lo, hi)
    lo, hi = float(u_bounds[0]), float(u_bounds[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise BadInput(f"u_bounds must be finite with lo < hi, got {u_bounds}", source,
                       "option u_bounds")
    X[:, 6] = (X[:, 6] - lo) / (hi - lo)
    return X, keep, (lo, hi)


def data_hash(X: np.ndarray) -> str:
    """SHA-256 of the training matrix (float64, C order): what the model was fitted to."""
    return hashlib.sha256(np.ascontiguousarray(X, dtype=np.float64).tobytes()).hexdigest()


# ---- EM tasks ------------------------------------------------------------------------
def _task_seed(seed: int, *path: int) -> int:
    # Same seed for the same (segment, K) whatever the worker count or task order.
    return int(np.random.SeedSequence([int(seed), *path]).generate_state(1)[0] & 0x7FFFFFFF)


def fit_em(Z: np.ndarray, k: int, n_init: int, max_iter: int, tol: float, reg_covar: float,
           random_state: int) -> dict[str, Any]:
    """One EM fit (``n_init`` k-means starts); plain results for a worker to return."""
    from blindsearch.models.em import WeightedGaussianMixture

    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        # Non-convergence at max_iter is reported in the result, not as a warning per fit.
        warnings.simplefilter("ignore")
        g = WeightedGaussianMixture(k, n_init=n_init, max_iter=max_iter, tol=tol,
                                    reg_covar=reg_covar, random_state=random_state).fit(Z)
    return {
        "k": k, "bic": float(g.bic(Z)), "log_likelihood": float(g.score(Z)),
        "converged": bool(g.converged_), "n_iter": int(g.n_iter_),
        "weights": g.weights_, "means": g.means_, "covariances": g.covariances_,
        "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
    }


def _run(tasks: list[tuple], keys: list, workers: int | None, desc: str) -> dict:
    """map_tasks over EM tasks, heaviest (K x n) first so the pool finishes together."""
    from blindsearch.parallel import map_tasks

    order = sorted(range(len(tasks)), key=lambda i: -tasks[i][1] * tasks[i][0].shape[0])
    results = map_tasks(fit_em, [tasks[i] for i in order], workers=workers, desc=desc)
    return {keys[i]: r for i, r in zip(order, results, strict=True)}


def _k_values(k_min: int, k_max: int, k_values: Sequence[int] | None) -> list[int]:
    ks = sorted({int(k) for k in k_values}) if k_values is not None else list(
        range(int(k_min), int(k_max) + 1))
    if not ks or ks[0] < 1:
        raise BadInput(f"K values must be >= 1, got {ks[:3]}...", None, "option k range")
    return ks


def fit_policy(triples: Any, *, u_feature: str = "H_upper",
               u_bounds: tuple[float, float] | None = None,
               segmentation: str | SegmentRule = "air+heading", k_min: int = 1,
               k_max: int = 40, k_values: Sequence[int] | None = None, n_init: int = 1,
               n_restarts_chosen: int = 3, max_iter: int = 100, tol: float = 1e-3,
               reg_covar: float = 1e-6, final_max_iter: int = 100, final_tol: float = 1e-3,
               patience: int | None = 10, min_segment_size: int = 50, seed: int = 0,
               workers: int | None = 1,
               scene_name: str = "", source: str | None = None,
               provenance: dict[str, Any] | None = None,
               u_floor_quantile: float | None = 0.1) -> tuple[PolicyModel, FitReport]:
    """Fit the policy GMM to training triples (contract-2 columns).

    Parameters
    ----------
    triples : pandas.DataFrame
        Needs ``dx, dy, dz, bx, by, bz``, the ``u_feature`` column, ``s_air`` (for the
        default segmentation) and optionally ``moving``.
    u_feature : {"H_upper", "sigma_max", "H_lower"}
    u_bounds : (lo, hi), optional
        Raw U mapped to [0, 1]; default the training data's min and max.
    segmentation : str or callable
        A name in :data:`SEGMENTATIONS` or a rule ``triples -> labels``.
    k_min, k_max : int
        K range of each segment's BIC sweep. K values above a segment's number of
        distinct triples are dropped (K = that number when none is left), with a
        ``UserWarning`` saying the number of components was reduced.
    k_values : sequence of int, optional
        Explicit K values instead of the range.
    n_init : int
        EM initialisations per fit (scikit-learn's ``n_init``; k-means starts).
    n_restarts_chosen : int
        Independently seeded fits at each segment's chosen K (the sweep's one included);
        the one of highest likelihood is kept. Restarting only where it matters keeps
        the sweep affordable: the sweep needs the shape of the BIC curve, the model needs
        the best optimum at the chosen K.
    max_iter, tol : EM limits of the segment fits.
    reg_covar : float
        Added to covariance diagonals, in standardised units.
    final_max_iter, final_tol : EM limits of the final joint fit.
    patience : int or None
        Stop a segment's sweep once this many K values past its best BIC have not
        improved on it (None or 0: always sweep the whole range). Recorded per segment
        in ``stopped_at``.
    min_segment_size : int
        Segments with fewer usable triples get no sweep (their triples still enter the
        final EM); reported in ``skipped_segments``.
    seed : int
        Seeds every EM (per segment and K, independent of ``workers``).
    workers : int or None
        Worker processes for the sweep (None: all cores).
    scene_name, source : recorded in the model / used in error messages.
    provenance : extra fields for the model's provenance.
    u_floor_quantile : float or None
        The model's ``u_floor`` is this quantile of the training triples' rescaled U
        (default 0.1); None: no floor.

    Returns
    -------
    (PolicyModel, FitReport)
    """
    t_start = time.perf_counter()
    if u_floor_quantile is not None and not 0.0 <= u_floor_quantile <= 1.0:
        raise BadInput(f"u_floor_quantile must be in [0, 1], got {u_floor_quantile}", source,
                       "option u_floor_quantile")
    X, keep, u_bounds = training_matrix(triples, u_feature, u_bounds, source)
    if callable(segmentation):
        rule, seg_name = segmentation, getattr(segmentation, "__name__", "custom")
    elif segmentation in SEGMENTATIONS:
        rule, seg_name = SEGMENTATIONS[segmentation], segmentation
    else:
        raise BadInput(f"unknown segmentation {segmentation!r} (known: "
                       f"{', '.join(SEGMENTATIONS)})", source, "option segmentation")
    try:
        labels_all = np.asarray(rule(triples)).astype(str)
    except KeyError as e:
        raise BadInput(f"segmentation {seg_name!r} needs column {e}", source,
                       f"column {e}") from None
    if labels_all.shape != (len(triples),):
        raise ValueError(f"segmentation rule returned shape {labels_all.shape}, "
                         f"expected ({len(triples)},)")
    labels = labels_all[keep]
    ks = _k_values(k_min, k_max, k_values)

    center = X.mean(axis=0)
    scale = X.std(axis=0)
    scale[scale <= 1e-12] = 1.0
    Z = (X - center) / scale

    names = sorted(set(labels.tolist()))
    seg_rows = {n: np.nonzero(labels == n)[0] for n in names}
    skipped = {n: int(r.size) for n, r in seg_rows.items() if r.size < min_segment_size}
    swept = [n for n in names if n not in skipped]
    if not swept:
        raise BadInput(f"too few triples to fit: no segment has {min_segment_size} or more "
                       f"({dict((n, int(r.size)) for n, r in seg_rows.items())})", source)
    # The sweep runs in waves of increasing K (every segment's next `wave` values at once,
    # so the pool stays busy); a segment stops once `patience` K values past its best BIC
    # have not improved on it. The largest K are the most expensive fits, and past a
    # clear minimum the BIC penalty only grows.
    # A segment cannot hold more components than distinct triples (duplicates included,
    # a K above that fits coincident components): larger K are dropped, and when none is
    # left the segment gets K = its distinct count, with a warning (it used to crash).
    seg_ks: dict[str, list[int]] = {}
    for n in swept:
        cap = int(np.unique(Z[seg_rows[n]], axis=0).shape[0])
        seg_ks[n] = [k for k in ks if k <= cap] or [cap]
        if ks[-1] > cap:
            warnings.warn(f"segment {n!r} has {cap} distinct triples, fewer than K = {ks[-1]}: "
                          f"number of components reduced, K in {seg_ks[n][0]}..{seg_ks[n][-1]}",
                          UserWarning, stacklevel=2)
    todo = {n: list(seg_ks[n]) for n in swept}
    by_key: dict[tuple[str, int], dict] = {}
    stopped_early: dict[str, int] = {}
    # (Without patience there is nothing to wait for: one wave, no synchronisation.)
    wave = max(4, -(-2 * resolve_workers(workers) // len(swept))) if patience else len(ks)
    t0 = time.perf_counter()
    while any(todo.values()):
        tasks, keys = [], []
        for si, n in enumerate(swept):
            batch, todo[n] = todo[n][:wave], todo[n][wave:]
            for k in batch:
                tasks.append((Z[seg_rows[n]], k, n_init, max_iter, tol, reg_covar,
                              _task_seed(seed, si, k)))
                keys.append((n, k))
        by_key.update(_run(tasks, keys, workers, "BIC sweep"))
        if patience:
            for n in swept:
                done = [k for k in seg_ks[n] if (n, k) in by_key]
                bics = [by_key[(n, k)]["bic"] for k in done]
                if todo[n] and len(done) - 1 - int(np.argmin(bics)) >= patience:
                    stopped_early[n] = done[-1]
                    todo[n] = []
    t_sweep = time.perf_counter() - t0

    chosen = {}
    for n in swept:
        rs = [by_key[(n, k)] for k in seg_ks[n] if (n, k) in by_key]
        chosen[n] = rs[int(np.argmin([r["bic"] for r in rs]))]
    # Extra restarts at each chosen K (each itself best of n_init): the sweep needs the
    # shape of the BIC curve, the model needs the best optimum at the chosen K.
    t0 = time.perf_counter()
    extra_tasks, extra_keys = [], []
    for si, n in enumerate(swept):
        k = chosen[n]["k"]
        for r in range(1, n_restarts_chosen):
            extra_tasks.append((Z[seg_rows[n]], k, n_init, max_iter, tol, reg_covar,
                                _task_seed(seed, si, k, r)))
            extra_keys.append((n, r))
    for (n, _), res in _run(extra_tasks, extra_keys, workers, "restarts").items():
        if res["log_likelihood"] > chosen[n]["log_likelihood"]:
            chosen[n] = res
    t_restarts = time.perf_counter() - t0
    cpu = sum(r["cpu_seconds"] for r in by_key.values())

    segments, parts = [], []
    n_used = sum(seg_rows[n].size for n in swept)
    for n in swept:
        rs = [by_key[(n, k)] for k in seg_ks[n] if (n, k) in by_key]
        best = chosen[n]
        bic = [best["bic"] if r["k"] == best["k"] else r["bic"] for r in rs]
        i_best = [r["k"] for r in rs].index(best["k"])
        segments.append(SegmentFit(
            name=n, n=int(seg_rows[n].size), k_values=[r["k"] for r in rs], bic=bic,
            log_likelihood=[best["log_likelihood"] if r["k"] == best["k"] else
                            r["log_likelihood"] for r in rs], chosen_k=best["k"],
            at_upper_bound=i_best == len(rs) - 1 and len(rs) > 1,
            stopped_at=stopped_early.get(n)))
        share = seg_rows[n].size / n_used
        parts.append((best["weights"] * share, best["means"], best["covariances"]))
    w0 = np.concatenate([p[0] for p in parts])
    w0 /= w0.sum()
    m0 = np.concatenate([p[1] for p in parts])
    c0 = np.concatenate([p[2] for p in parts])

    t0 = time.perf_counter()
    from threadpoolctl import threadpool_limits

    from blindsearch.models.em import WeightedGaussianMixture

    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        final = WeightedGaussianMixture(w0.size, weights_init=w0, means_init=m0,
                                        covariances_init=c0, max_iter=final_max_iter,
                                        tol=final_tol, reg_covar=reg_covar).fit(Z)
    t_final = time.perf_counter() - t0

    def to_original(w: np.ndarray, m: np.ndarray, c: np.ndarray) -> GaussianMixture:
        return GaussianMixture(w, m * scale + center, c * np.outer(scale, scale))

    init_gmm = to_original(w0, m0, c0)
    final_gmm = to_original(final.weights_, final.means_, final.covariances_)
    ll_init, ll_final = init_gmm.score(X), final_gmm.score(X)
    em_delta = ll_final - ll_init
    kept_init = not ll_final >= ll_init
    if kept_init:
        # EM with reg_covar maximises a slightly penalised likelihood, so from an already
        # converged initialisation it can lose ~1e-8 nats; more would be a real problem.
        if not em_delta > -1e-6:
            warnings.warn(f"final EM lowered the log-likelihood by {-em_delta:.3g} nats/triple; "
                          "keeping the concatenated initialisation", RuntimeWarning,
                          stacklevel=2)
        final_gmm, ll_final = init_gmm, ll_init

    from blindsearch import __version__

    prov = {
        "data_sha256": data_hash(X), "n_triples": int(X.shape[0]), "seed": int(seed),
        "software_version": __version__, "segmentation": seg_name,
        "k_per_segment": {s.name: s.chosen_k for s in segments},
        "options": {"k_values": ks, "n_init": n_init, "patience": patience,
                    "n_restarts_chosen": n_restarts_chosen, "max_iter": max_iter, "tol": tol,
                    "reg_covar": reg_covar, "final_max_iter": final_max_iter,
                    "final_tol": final_tol, "min_segment_size": min_segment_size},
        **(provenance or {}),
    }
    u_floor = None
    if u_floor_quantile is not None:
        u_floor = float(np.clip(np.quantile(X[:, 6], u_floor_quantile), 0.0, 1.0))
    model = PolicyModel(gmm=final_gmm, u_feature=u_feature, u_bounds=u_bounds, dims=DIMS,
                        scene_name=scene_name, provenance=prov, u_floor=u_floor)
    report = FitReport(
        n_triples=int(X.shape[0]), n_dropped=int((~keep).sum()), u_feature=u_feature,
        u_bounds=u_bounds, u_floor=u_floor, segmentation=seg_name, segments=segments,
        skipped_segments=skipped,
        total_k=final_gmm.n_components, log_likelihood_init=ll_init,
        log_likelihood_final=ll_final, final_n_iter=int(final.n_iter_),
        final_converged=bool(final.converged_), final_em_kept_init=kept_init,
        final_em_delta=em_delta,
        seconds={"sweep": t_sweep, "sweep_cpu": cpu, "restarts": t_restarts,
                 "final_em": t_final,
                 "total": time.perf_counter() - t_start},
        init_gmm=init_gmm)
    return model, report


def plot_bic(report: FitReport, path: str | Path) -> Path:
    """Write the per-segment BIC curves (chosen K marked) as a PNG, atomically."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from blindsearch.outputs import atomic_path

    fig = Figure(figsize=(7, 4.5), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    for s in report.segments:
        (line,) = ax.plot(s.k_values, s.bic, marker=".", lw=1, label=f"{s.name} (n={s.n})")
        i = s.k_values.index(s.chosen_k)
        ax.plot([s.chosen_k], [s.bic[i]], "o", ms=9, mfc="none", color=line.get_color())
    ax.set_xlabel("K (components)")
    ax.set_ylabel("BIC (standardised data; lower is better)")
    ax.set_title(f"BIC per segment: chosen {report.k_per_segment}, "
                 f"final K = {report.total_k}", fontsize=8)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path
