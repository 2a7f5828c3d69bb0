"""Model files: arrays in ``.npz`` (``allow_pickle=False``) plus a JSON header. Never pickle.

Layout. A model is saved either

* into a **directory** ``MODEL/`` as ``MODEL/model.json`` + ``MODEL/gmm.npz`` (what
  ``blindsearch fit`` and ``blindsearch import-model`` write; the fit report, BIC plot
  and ``config.json`` sit beside them), or
* as a **pair** ``NAME.npz`` + ``NAME.json`` when ``save`` is given a path ending in ``.npz``.

:func:`load` accepts the directory, the ``.json`` or the ``.npz`` path.

The JSON header holds: ``format`` ("blindsearch-policy-model"), ``format_version``,
``dims`` (names, in order), ``scene_name``, ``u_feature``, ``u_bounds``,
``u_floor`` (optional: the rescaled U below which the training data is thin),
``n_components``, ``arrays`` (file name and SHA-256 of the ``.npz``, so a header never
silently pairs with other arrays), ``software`` (versions) and ``provenance``
(training-data hash, seed, options, repairs). The ``.npz`` holds ``weights`` (K,),
``means`` (K, 7) and ``covariances`` (K, 7, 7), float64.

Loading validates everything a controller relies on: JSON syntax and fields, array
presence, shapes, dtypes, finiteness, weights summing to one, symmetric and positive
definite covariances; any failure is a :class:`~blindsearch.errors.BadInput` naming the
file and the field (and the component).

Limits, checked before anything is allocated from what a file claims: at most
:data:`MAX_COMPONENTS` (10,000) components, in the header's ``n_components`` and in the
arrays' ``.npy`` headers (shapes and dtypes are read from those headers, and checked against
each other and the header, before any array data is read); a header of at most
:data:`MAX_HEADER_BYTES` (16 MiB) and arrays of at most :data:`MAX_ARRAYS_BYTES` (64 MiB;
10,000 components take 4.6 MB); the arrays must be a regular file beside the header (a
link to outside the model's directory is refused); object arrays are refused without
being unpickled.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.errors import BadInput
from blindsearch.inputs import lies_inside, read_json_object
from blindsearch.models.mixture import GaussianMixture
from blindsearch.models.model import DIMS, U_FEATURES, PolicyModel
from blindsearch.outputs import atomic_write_bytes, to_jsonable, write_json

FORMAT = "blindsearch-policy-model"
FORMAT_VERSION = 1
HEADER_NAME = "model.json"
ARRAYS_NAME = "gmm.npz"
_ARRAYS = ("weights", "means", "covariances")
#: Most mixture components a model file may hold (the fits use tens).
MAX_COMPONENTS = 10_000
#: Largest ``model.json`` read (its provenance included).
MAX_HEADER_BYTES = 16 * 2**20
#: Largest ``gmm.npz`` read.
MAX_ARRAYS_BYTES = 64 * 2**20


def _software() -> dict[str, str]:
    from blindsearch.provenance import git_commit, software_versions

    return {**software_versions(), "git_commit": git_commit() or "unknown"}


def _paths(path: str | Path, for_writing: bool) -> tuple[Path, Path]:
    """(header, arrays) paths for a directory or a ``.npz`` / ``.json`` pair."""
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        return p.with_suffix(".json"), p.with_suffix(".npz")
    if not for_writing and p.is_file():
        raise BadInput("not a model: expected a directory, a .json or a .npz file", p)
    return p / HEADER_NAME, p / ARRAYS_NAME


def model_header(model: PolicyModel, arrays_name: str, arrays_sha256: str) -> dict[str, Any]:
    """The JSON header describing ``model`` (see the module docstring)."""
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "dims": list(model.dims),
        "scene_name": model.scene_name,
        "u_feature": model.u_feature,
        "u_bounds": list(model.u_bounds),
        "u_scaling": "U = (raw - u_bounds[0]) / (u_bounds[1] - u_bounds[0]), clipped to [0, 1]",
        "u_floor": model.u_floor,
        "n_components": model.n_components,
        "arrays": {"file": arrays_name, "sha256": arrays_sha256},
        "software": _software(),
        "provenance": to_jsonable(model.provenance),
    }


def save(model: PolicyModel, path: str | Path) -> Path:
    """Write ``model`` to a directory (``model.json`` + ``gmm.npz``) or a ``.npz``/``.json`` pair.

    Each file is written atomically; the arrays go first and the header (which carries
    their SHA-256) last, so an interrupted save never leaves a header that loads.

    Parameters
    ----------
    model : PolicyModel
    path : str or Path
        A directory (created if needed) or a path ending in ``.npz``.

    Returns
    -------
    Path
        The header (``.json``) path.
    """
    header_path, arrays_path = _paths(path, for_writing=True)
    buf = io.BytesIO()
    g = model.gmm
    np.savez(buf, weights=g.weights, means=g.means, covariances=g.covariances)
    data = buf.getvalue()
    atomic_write_bytes(arrays_path, data)
    header = model_header(model, arrays_path.name, hashlib.sha256(data).hexdigest())
    write_json(header_path, header)
    return header_path


def _field(header: dict, name: str, path: Path, kind: type | tuple[type, ...]) -> Any:
    if name not in header:
        raise BadInput("missing field", path, f"field '{name}'")
    v = header[name]
    # JSON true/false are ints to Python; a bool is never a valid count or number here.
    if not isinstance(v, kind) or isinstance(v, bool):
        raise BadInput(f"wrong type {type(v).__name__}", path, f"field '{name}'")
    return v


def load(path: str | Path) -> PolicyModel:
    """Read and validate a model written by :func:`save`.

    Parameters
    ----------
    path : str or Path
        The model directory, or its ``.json`` header, or its ``.npz`` arrays.

    Returns
    -------
    PolicyModel

    Raises
    ------
    BadInput
        Naming the file and the field for any problem (missing file, bad JSON, unknown
        format version, wrong shapes, non-finite values, weights not summing to one,
        asymmetric or non positive definite covariance).
    """
    header_path, _ = _paths(path, for_writing=False)
    if not header_path.is_file():
        raise BadInput("no model header here", header_path)
    header = read_json_object(header_path, MAX_HEADER_BYTES)
    if header.get("format") != FORMAT:
        raise BadInput(f"not a {FORMAT} file", header_path, "field 'format'")
    version = _field(header, "format_version", header_path, int)
    if version != FORMAT_VERSION:
        raise BadInput(f"format version {version} is not supported (this reads "
                       f"{FORMAT_VERSION})", header_path, "field 'format_version'")
    dims = _field(header, "dims", header_path, list)
    if tuple(dims) != DIMS:
        raise BadInput(f"dims must be {list(DIMS)}, got {dims}", header_path, "field 'dims'")
    u_feature = _field(header, "u_feature", header_path, str)
    if u_feature not in U_FEATURES:
        raise BadInput(f"unknown u_feature {u_feature!r} (known: {', '.join(U_FEATURES)})",
                       header_path, "field 'u_feature'")
    u_bounds = _field(header, "u_bounds", header_path, list)
    if (len(u_bounds) != 2 or not all(isinstance(v, int | float) for v in u_bounds)
            or not all(np.isfinite(u_bounds)) or not u_bounds[1] > u_bounds[0]):
        raise BadInput(f"must be two finite numbers lo < hi, got {u_bounds}", header_path,
                       "field 'u_bounds'")
    scene_name = _field(header, "scene_name", header_path, str)
    u_floor = header.get("u_floor")  # absent in older files: no floor
    if u_floor is not None and (not isinstance(u_floor, int | float) or isinstance(u_floor, bool)
                                or not 0.0 <= u_floor <= 1.0):
        raise BadInput(f"must be a number in [0, 1] or null, got {u_floor!r}", header_path,
                       "field 'u_floor'")
    provenance = header.get("provenance", {})
    if not isinstance(provenance, dict):
        raise BadInput("must be an object", header_path, "field 'provenance'")
    n_components = header.get("n_components")
    if n_components is not None and (not isinstance(n_components, int)
                                     or isinstance(n_components, bool)
                                     or not 1 <= n_components <= MAX_COMPONENTS):
        raise BadInput(f"must be a whole number from 1 to {MAX_COMPONENTS}, got "
                       f"{n_components!r}", header_path, "field 'n_components'")
    arrays = _field(header, "arrays", header_path, dict)
    name = arrays.get("file")
    if not isinstance(name, str) or "/" in name or "\\" in name or name in ("", ".", ".."):
        raise BadInput("must name a file beside the header", header_path, "field 'arrays.file'")
    arrays_path = header_path.parent / name
    # The name has no separator, but the file may be a link: it must not lead out of the
    # model's directory, nor to a device or a pipe (read_bytes would never end).
    if not lies_inside(arrays_path, header_path.parent):
        raise BadInput(f"{name!r} is a link to outside the model's directory", header_path,
                       "field 'arrays.file'")
    if arrays_path.exists() and not arrays_path.is_file():
        raise BadInput("not a regular file", arrays_path)
    try:
        _check_size(arrays_path, MAX_ARRAYS_BYTES, "a model's arrays")
        raw = arrays_path.read_bytes()
    except OSError as e:
        raise BadInput(f"cannot read the arrays: {e.strerror or e}", arrays_path) from None
    digest = arrays.get("sha256")
    if digest is not None and hashlib.sha256(raw).hexdigest() != digest:
        raise BadInput("arrays do not match the header's SHA-256 (mixed-up or modified files)",
                       arrays_path)
    k = _check_array_headers(npz_array_headers(raw, arrays_path), arrays_path)
    if n_components is not None and n_components != k:
        raise BadInput(f"header says {n_components} components, arrays hold {k}", header_path,
                       "field 'n_components'")
    arr = _read_arrays(raw, arrays_path)
    gmm = validated_mixture(arr["weights"], arr["means"], arr["covariances"], arrays_path)
    return PolicyModel(gmm=gmm, u_feature=u_feature, u_bounds=(u_bounds[0], u_bounds[1]),
                       dims=tuple(dims), scene_name=scene_name, provenance=provenance,
                       u_floor=None if u_floor is None else float(u_floor))


def _check_size(path: Path, limit: int, what: str) -> None:
    size = path.stat().st_size
    if size > limit:
        raise BadInput(f"{size} bytes, more than the {limit} {what} may have", path)


def npz_array_headers(source: bytes | str | Path, path: str | Path
                      ) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array in an ``.npz``, from the ``.npy`` headers only.

    No array data is read, so a file claiming a huge shape costs nothing: check the
    result before :func:`numpy.load` allocates.

    Parameters
    ----------
    source : bytes or path
        The ``.npz`` file's bytes, or its path.
    path : path
        The file, for the message of the :class:`BadInput` raised for anything that is not
        a valid ``.npz`` (or holds an ``.npy`` format version other than 1.0 and 2.0).
    """
    out = {}
    try:
        with zipfile.ZipFile(io.BytesIO(source) if isinstance(source, bytes) else source) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                key = info.filename[:-4]
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                    else:
                        raise BadInput(f"unsupported .npy format version {version}", path,
                                       f"field '{key}'")
                out[key] = (tuple(int(n) for n in shape), dtype)
    except BadInput:
        raise
    except Exception as e:  # noqa: BLE001 - zip/npy format errors of every kind
        raise BadInput(f"not a valid .npz file ({type(e).__name__}: {e})", path) from None
    return out


def _check_array_headers(heads: dict[str, tuple[tuple[int, ...], np.dtype]], path: Path,
                         n_dims: int = len(DIMS)) -> int:
    """Presence, dtype and shape of the three arrays from their headers; returns K."""
    missing = [k for k in _ARRAYS if k not in heads]
    if missing:
        raise BadInput("missing array", path, f"field '{missing[0]}'")
    for name in _ARRAYS:
        dtype = heads[name][1]
        if dtype.hasobject:
            raise BadInput("object arrays are not allowed", path, f"field '{name}'")
        if dtype.kind not in "fiu":
            raise BadInput(f"must be numeric, got dtype {dtype}", path, f"field '{name}'")
    w_shape = heads["weights"][0]
    if len(w_shape) != 1 or w_shape[0] == 0:
        raise BadInput(f"must be a non-empty 1-D array, got shape {w_shape}", path,
                       "field 'weights'")
    k = w_shape[0]
    if k > MAX_COMPONENTS:
        raise BadInput(f"{k} components, more than the {MAX_COMPONENTS} allowed", path,
                       "field 'weights'")
    for name, want in (("means", (k, n_dims)), ("covariances", (k, n_dims, n_dims))):
        if heads[name][0] != want:
            raise BadInput(f"must have shape {want}, got {heads[name][0]}", path,
                           f"field '{name}'")
    return k


def _read_arrays(raw: bytes, path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                raise BadInput("missing array", path, f"field '{missing[0]}'")
            out = {}
            for k in _ARRAYS:
                try:
                    a = z[k]
                except ValueError:  # an object array: refused without pickle
                    raise BadInput("object arrays are not allowed", path, f"field '{k}'") from None
                if a.dtype.kind not in "fiu":
                    raise BadInput(f"must be numeric, got dtype {a.dtype}", path, f"field '{k}'")
                out[k] = a.astype(np.float64)
            return out
    except BadInput:
        raise
    except Exception as e:  # noqa: BLE001 - zip/npy format errors of every kind
        raise BadInput(f"not a valid .npz file ({type(e).__name__}: {e})", path) from None


def validated_mixture(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                      path: Path | str | None = None, *, n_dims: int = len(DIMS),
                      weight_tol: float = 1e-6, symmetry_tol: float = 1e-9) -> GaussianMixture:
    """Check mixture arrays the way a model file must be checked; BadInput on any defect.

    Parameters
    ----------
    weights, means, covariances : arrays of shapes (K,), (K, D), (K, D, D)
    path : the file they came from (for the message)
    n_dims : expected D
    weight_tol : allowed |sum(weights) - 1|
    symmetry_tol : allowed max |S - S^T| relative to max |S|, per component
    """
    w, mu, cov = (np.asarray(a, dtype=np.float64) for a in (weights, means, covariances))
    if w.ndim != 1 or w.shape[0] == 0:
        raise BadInput(f"must be a non-empty 1-D array, got shape {w.shape}", path,
                       "field 'weights'")
    k = w.shape[0]
    if k > MAX_COMPONENTS:
        raise BadInput(f"{k} components, more than the {MAX_COMPONENTS} allowed", path,
                       "field 'weights'")
    if mu.shape != (k, n_dims):
        raise BadInput(f"must have shape {(k, n_dims)}, got {mu.shape}", path, "field 'means'")
    if cov.shape != (k, n_dims, n_dims):
        raise BadInput(f"must have shape {(k, n_dims, n_dims)}, got {cov.shape}", path,
                       "field 'covariances'")
    for name, a in (("weights", w), ("means", mu), ("covariances", cov)):
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            raise BadInput(f"non-finite value at index {tuple(int(i) for i in bad[0])}", path,
                           f"field '{name}'")
    if np.any(w < 0):
        raise BadInput(f"negative weight at component {int(np.argmax(w < 0))}", path,
                       "field 'weights'")
    if abs(w.sum() - 1.0) > weight_tol:
        raise BadInput(f"weights sum to {w.sum():.9g}, not 1", path, "field 'weights'")
    scale = np.abs(cov).reshape(k, -1).max(axis=1)
    asym = np.abs(cov - cov.transpose(0, 2, 1)).reshape(k, -1).max(axis=1)
    bad = np.nonzero(asym > symmetry_tol * np.maximum(scale, 1e-300))[0]
    if bad.size:
        raise BadInput(f"component {int(bad[0])} is not symmetric (max |S - S^T| = "
                       f"{asym[bad[0]]:.3g})", path, "field 'covariances'")
    cov = 0.5 * (cov + cov.transpose(0, 2, 1))
    try:
        return GaussianMixture(w, mu, cov)
    except ValueError as e:
        raise BadInput(str(e), path, "field 'covariances'") from None
