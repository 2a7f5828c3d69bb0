"""Import the GMM policies published by Chambrier & Billard (their ASCII matrices).

Each model folder holds ``pi.txt`` (K priors), ``mu.txt`` (7 x K means, one column per
component) and ``sigma.txt`` (7 x 7K; component k is columns 7k..7k+6), rows in the order
velocity (3), believed position (3), U (1). The velocity rows are per-step displacements
(means of magnitude ~0.02 to 0.05), not unit vectors: direction-consistent GMR only uses
their directions and renormalises its output, so they are kept as they are.

U in these models is the belief entropy rescaled to [0, 1] by a map the authors did not
publish, so the raw-U bounds are a parameter (:data:`DEFAULT_U_BOUNDS`). The default is
the natural min-max map for this project's belief on the default scene:

* ``lo`` = differential entropy of one isotropic Gaussian with standard deviation 3 mm,
  ``1.5 log(2 pi e) + 3 log(0.003)`` = -13.17 nats: the belief GMM's covariance floor caps
  H_upper near -13 (a fully localised belief);
* ``hi`` = entropy of a uniform belief over the default workspace (0.9 x 1.1 x 0.38 m),
  ``log(0.3762)`` = -0.98 nats: nothing known.

For ``u_feature="sigma_max"`` the defaults are 3 mm (the same floor) to 0.318 m (the
standard deviation of a uniform over the workspace's 1.1 m side).

Known defects are repaired, never used as they are and never fatal: a covariance whose
smallest eigenvalue is below ``min_eigenvalue`` (``model_air`` component 2: -0.0096, and
zero variance on U) has its eigenvalues clipped up to ``eig_floor`` (2e-5 by default: every
valid component of every published model has exactly that smallest eigenvalue, the
authors' own regularisation). Each repair raises a :class:`ModelRepairWarning` naming the
file and the component, and is recorded in the model's provenance.

Limits, checked before a matrix is allocated: each file at most :data:`MAX_FILE_BYTES`
(16 MiB; the largest published model, ``gmm_used_in_report``, has a 107 kB ``sigma.txt``),
at most :data:`~blindsearch.models.files.MAX_COMPONENTS` (10,000) components in ``pi`` and
the columns of ``mu``/``sigma``, and exactly 7 rows (the dimension): parsing stops at the
8th row, so a file claiming a dimension of a million costs nothing.
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np

from blindsearch.errors import BadInput
from blindsearch.models.files import MAX_COMPONENTS, validated_mixture
from blindsearch.models.model import DIMS, PolicyModel

#: Largest ASCII matrix file read (10,000 components of 7 x 7 take about 8 MB).
MAX_FILE_BYTES = 16 * 2**20
_H_LO = 1.5 * float(np.log(2 * np.pi * np.e)) + 3 * float(np.log(0.003))
_H_HI = float(np.log(0.9 * 1.1 * 0.38))
#: Raw-U bounds mapped to [0, 1], per ``u_feature`` (see the module docstring).
DEFAULT_U_BOUNDS: dict[str, tuple[float, float]] = {
    "H_upper": (_H_LO, _H_HI),
    "H_lower": (_H_LO, _H_HI),
    "sigma_max": (0.003, 1.1 / np.sqrt(12.0)),
}


#: Largest asymmetry of a covariance, relative to its largest entry, taken as rounding.
_SYMMETRY_TOL = 1e-6


class ModelRepairWarning(UserWarning):
    """A published model had a defect that was repaired on import."""


def _read_matrix(path: Path, ndmin: int, max_rows: int = MAX_COMPONENTS,
                 max_cols: int = MAX_COMPONENTS, rows_are: str = "components",
                 cols_are: str = "components") -> np.ndarray:
    """The ASCII matrix at ``path``, refused before parsing when it could not be a model.

    At most :data:`MAX_FILE_BYTES` are read and at most ``max_rows + 1`` rows parsed, so a
    file claiming a huge dimension costs nothing; a 1-D file (``pi``) may hold at most
    ``max_rows`` entries, a 2-D one at most ``max_cols`` columns.
    """
    if not path.is_file():
        raise BadInput("missing file", path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise BadInput(f"{size} bytes, more than the {MAX_FILE_BYTES} a model file may have "
                       f"(at most {MAX_COMPONENTS} components)", path)
    try:
        with warnings.catch_warnings():  # "blank lines do not count towards max_rows": right
            warnings.simplefilter("ignore", UserWarning)
            a = np.loadtxt(path, dtype=np.float64, ndmin=ndmin, max_rows=max_rows + 1)
    except ValueError as e:
        raise BadInput(f"not a numeric ASCII matrix ({str(e).splitlines()[0]})", path) from None
    if ndmin == 1 and a.size > max_rows:
        raise BadInput(f"{a.size} entries, more than the {max_rows} {rows_are} a model may "
                       "have", path, f"entry {max_rows + 1}")
    if a.ndim == 2 and a.shape[0] > max_rows:
        raise BadInput(f"more than {max_rows} rows (a model has {max_rows} {rows_are})", path,
                       f"line {max_rows + 1}")
    if a.ndim == 2 and a.shape[1] > max_cols:
        raise BadInput(f"{a.shape[1]} columns, more than the {max_cols} allowed ({cols_are})",
                       path, "line 1")
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        where = (f"line {bad[0][0] + 1}" if a.ndim == 2 else f"entry {bad[0][0] + 1}")
        raise BadInput("non-finite value", path, where)
    return a


def repair_covariance(cov: np.ndarray, eig_floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip a symmetric matrix's eigenvalues up to ``eig_floor`` (nearest PD in spirit).

    Returns the repaired matrix and the original eigenvalues.
    """
    sym = 0.5 * (cov + cov.T)
    ev, vec = np.linalg.eigh(sym)
    fixed = (vec * np.maximum(ev, eig_floor)) @ vec.T
    return 0.5 * (fixed + fixed.T), ev


def import_chambrier(directory: str | Path, u_bounds: tuple[float, float] | None = None, *,
                     u_feature: str = "H_upper", eig_floor: float = 2e-5,
                     min_eigenvalue: float = 1e-8, scene_name: str = "chambrier2013"
                     ) -> PolicyModel:
    """Read one of the authors' model folders into a :class:`PolicyModel`.

    Parameters
    ----------
    directory : str or Path
        A folder with ``pi.txt``, ``mu.txt``, ``sigma.txt`` (``.mat`` accepted too, the
        names in the authors' repository).
    u_bounds : (lo, hi), optional
        Raw values of ``u_feature`` that map to U = 0 and 1; default
        :data:`DEFAULT_U_BOUNDS` for that feature.
    u_feature : str
        Which belief quantity the controller feeds as U.
    eig_floor : float
        Eigenvalues of a repaired covariance are clipped up to this.
    min_eigenvalue : float
        A covariance whose smallest eigenvalue is below this is repaired.
    scene_name : str

    Returns
    -------
    PolicyModel
        Its ``provenance`` records the source files' SHA-256, the U scaling and every repair.

    Raises
    ------
    BadInput
        Missing files, unparsable numbers, inconsistent shapes, negative priors, a
        covariance that is not symmetric (beyond rounding, 1e-6 of its largest entry), a
        non-positive ``eig_floor``.

    Warns
    -----
    ModelRepairWarning
        For each covariance whose smallest eigenvalue is below ``min_eigenvalue``
        (negative, zero or barely positive: not positive definite, or too close to it for
        conditioning): it is replaced by the nearest symmetric matrix, in the Frobenius
        norm, whose eigenvalues are all at least ``eig_floor`` (its eigenvalues clipped up
        to ``eig_floor``, the eigenvectors kept). Eigenvalues are only raised, so every
        direction's variance grows or stays. Recorded in ``provenance["repairs"]``.
    """
    d = Path(directory)
    if not d.is_dir():
        raise BadInput("not a directory", d)
    if not (np.isfinite(eig_floor) and eig_floor > 0):  # a repair must give a PD matrix
        raise BadInput(f"eig_floor must be positive, got {eig_floor}", None, "option eig_floor")

    def find(stem: str) -> Path:
        for ext in (".txt", ".mat"):
            if (d / f"{stem}{ext}").is_file():
                return d / f"{stem}{ext}"
        return d / f"{stem}.txt"

    p_pi, p_mu, p_sigma = find("pi"), find("mu"), find("sigma")
    dim = len(DIMS)
    pi = _read_matrix(p_pi, 1).reshape(-1)
    mu = _read_matrix(p_mu, 2, max_rows=dim, rows_are="dimensions",
                      cols_are="one per component")
    sigma = _read_matrix(p_sigma, 2, max_rows=dim, max_cols=dim * MAX_COMPONENTS,
                         rows_are="dimensions", cols_are=f"{dim} per component")
    k = pi.shape[0]
    if mu.shape != (dim, k):
        raise BadInput(f"expected {dim} x {k} (dims x components, K from pi), got "
                       f"{mu.shape[0]} x {mu.shape[1]}", p_mu)
    if sigma.shape != (dim, dim * k):
        raise BadInput(f"expected {dim} x {dim * k}, got {sigma.shape[0]} x {sigma.shape[1]}",
                       p_sigma)
    if np.any(pi < 0) or pi.sum() <= 0:
        raise BadInput("priors must be non-negative with a positive sum", p_pi,
                       f"entry {int(np.argmax(pi < 0)) + 1}")
    weight_sum = float(pi.sum())
    weights = pi / weight_sum
    means = mu.T.copy()
    cov = sigma.reshape(dim, dim, k, order="F").transpose(2, 0, 1).copy()

    repairs = []
    for c in range(k):
        ev = np.linalg.eigvalsh(0.5 * (cov[c] + cov[c].T))
        asym = float(np.abs(cov[c] - cov[c].T).max())
        if asym > _SYMMETRY_TOL * float(np.abs(cov[c]).max()):
            # Not rounding (the published files are symmetric to 1e-30): a wrong layout or
            # a corrupted file, which averaging with the transpose would hide.
            raise BadInput(f"component {c} (0-based) is not symmetric (max |S - S^T| = "
                           f"{asym:.3g})", p_sigma, f"columns {dim * c + 1}-{dim * c + dim}")
        if ev[0] < min_eigenvalue:
            cov[c], ev = repair_covariance(cov[c], eig_floor)
            n_clipped = int(np.sum(ev < eig_floor))
            repairs.append({"component": c, "min_eigenvalue": float(ev[0]),
                            "eigenvalues_clipped": n_clipped, "eig_floor": eig_floor,
                            "variances": np.diag(sigma.reshape(dim, dim, k, order="F")[:, :, c])
                            .tolist()})
            warnings.warn(
                f"{p_sigma}: component {c} (0-based) is not positive definite (smallest "
                f"eigenvalue {ev[0]:.3g}); clipped {n_clipped} eigenvalue(s) up to {eig_floor:g}",
                ModelRepairWarning, stacklevel=2)
        elif asym > 0:
            cov[c] = 0.5 * (cov[c] + cov[c].T)

    if u_bounds is None:
        if u_feature not in DEFAULT_U_BOUNDS:
            raise BadInput(f"unknown u_feature {u_feature!r}", None, "option --u-feature")
        u_bounds = DEFAULT_U_BOUNDS[u_feature]
        bounds_source = "default (blindsearch.models.chambrier.DEFAULT_U_BOUNDS)"
    else:
        bounds_source = "given"
    gmm = validated_mixture(weights, means, cov, p_sigma)
    provenance = {
        "source": "Chambrier & Billard, gpldecha/gmm-learning-search-policies-pomdp, model/",
        "imported_from": str(d.resolve()),
        "files_sha256": {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
                         for p in (p_pi, p_mu, p_sigma)},
        "prior_sum_before_normalising": weight_sum,
        "velocity_units": "per-step displacement (not unit length); directions are used",
        "u_scaling": {"bounds": [float(u_bounds[0]), float(u_bounds[1])],
                      "bounds_source": bounds_source,
                      "note": "the authors' U is entropy min-max rescaled to [0, 1]; their "
                              "exact map is unpublished"},
        "repairs": repairs,
    }
    try:
        return PolicyModel(gmm=gmm, u_feature=u_feature,
                           u_bounds=(float(u_bounds[0]), float(u_bounds[1])),
                           scene_name=scene_name, provenance=provenance)
    except ValueError as e:
        raise BadInput(str(e), None, "option --u-bounds") from None
