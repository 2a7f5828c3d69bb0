"""Plain tables of hand positions: CSV (with a header row) or Parquet.

Required columns ``t`` (s), ``x, y, z`` (metres, capture frame, Z-up); optional
``qx, qy, qz, qw`` (scalar last) and ``valid`` (bool or 0/1). An empty cell in a position
column marks that sample invalid; any other column is kept as an extra column of the
episode (its values are taken from the nearest sample when the track is resampled).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from blindsearch.errors import BadInput
from blindsearch.ingest.track import QUATERNION, Track

REQUIRED = ("t", "x", "y", "z")


def _numeric(df: pd.DataFrame, col: str, path: Path, csv: bool) -> np.ndarray:
    s = df[col]
    if pd.api.types.is_bool_dtype(s.dtype):
        raise BadInput("expected numbers, found booleans", path, f"field '{col}'")
    if pd.api.types.is_numeric_dtype(s.dtype):
        return s.to_numpy(dtype=float)
    raw = s.astype("string").str.strip()
    num = pd.to_numeric(raw.where(raw != "", None), errors="coerce")
    bad = np.flatnonzero(num.isna().to_numpy() & raw.notna().to_numpy()
                         & (raw != "").fillna(False).to_numpy())
    if len(bad):
        r = int(bad[0])
        where = f"line {r + 2}, field '{col}'" if csv else f"row {r}, field '{col}'"
        raise BadInput(f"not a number: {raw.iloc[r]!r}", path, where)
    return num.to_numpy(dtype=float)


def read_table(path: str | Path) -> Track:
    """Read a (t, x, y, z) table from ``.csv`` or ``.parquet`` (see the module docstring)."""
    path = Path(path)
    if not path.exists():
        raise BadInput("no such file", path)
    if path.is_dir():
        raise BadInput("is a directory, expected a table file", path)
    is_csv = path.suffix.lower() != ".parquet"
    if path.stat().st_size == 0:
        raise BadInput("empty file", path, "line 1" if is_csv else None)
    if is_csv:
        try:
            df = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
        except pd.errors.EmptyDataError:
            raise BadInput("empty file", path, "line 1") from None
        except pd.errors.ParserError as e:
            # pandas says "Expected 4 fields in line 7, saw 5": keep it, it names the line.
            raise BadInput(f"malformed CSV ({str(e).strip()})", path) from None
        except UnicodeDecodeError:
            raise BadInput("not a text file", path) from None
        df.columns = [c.strip() for c in df.columns]
        # A short last row (a truncated file) reads as empty cells: name it.
        with path.open("rb") as f:
            lines = f.read().decode("utf-8", "replace").splitlines()
        n_fields = len(df.columns)
        for i, ln in enumerate(lines[1:], start=2):
            if ln.strip() and ln.count(",") + 1 != n_fields:
                raise BadInput(f"expected {n_fields} fields, found {ln.count(',') + 1} "
                               "(truncated?)", path, f"line {i}")
    else:
        try:
            df = pd.read_parquet(path)
        except Exception as e:  # noqa: BLE001 - damaged metadata surfaces as KeyError too
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise BadInput(f"cannot read Parquet ({type(e).__name__}: {msg})", path) from None
    if "timestamp" in df and "t" not in df:
        df = df.rename(columns={"timestamp": "t"})
    missing = [c for c in REQUIRED if c not in df]
    if missing:
        raise BadInput(f"missing column(s) {', '.join(missing)} (have: "
                       f"{', '.join(map(str, df.columns))})", path,
                       "line 1" if is_csv else "schema")
    if len(df) == 0:
        raise BadInput("no data rows", path, "line 2" if is_csv else None)
    out = pd.DataFrame()
    for c in REQUIRED:
        out[c] = _numeric(df, c, path, is_csv)
    if np.any(np.isnan(out["t"])):
        r = int(np.flatnonzero(np.isnan(out["t"].to_numpy()))[0])
        raise BadInput("empty time cell", path,
                       f"line {r + 2}, field 't'" if is_csv else f"row {r}, field 't'")
    q_present = [c for c in QUATERNION if c in df]
    if q_present and len(q_present) != 4:
        raise BadInput(f"quaternion needs all of qx, qy, qz, qw (have {q_present})", path)
    for c in q_present:
        out[c] = _numeric(df, c, path, is_csv)
    valid = np.all(np.isfinite(out[["x", "y", "z"]].to_numpy()), axis=1)
    if "valid" in df:
        v = df["valid"]
        if not pd.api.types.is_bool_dtype(v.dtype):
            txt = v.astype("string").str.strip().str.lower()
            ok = txt.isin(["true", "false", "1", "0", "1.0", "0.0"])
            if not ok.all():
                r = int(np.flatnonzero(~ok.to_numpy())[0])
                raise BadInput(f"'valid' must be true/false or 1/0, got {v.iloc[r]!r}", path,
                               f"line {r + 2}, field 'valid'" if is_csv else f"row {r}")
            v = txt.isin(["true", "1", "1.0"])
        valid &= v.to_numpy(dtype=bool)
    t0 = float(out["t"].iloc[0])
    out["t"] = out["t"] - t0
    out["valid"] = valid
    extras = [c for c in df.columns if c not in (*REQUIRED, *QUATERNION, "valid",
                                                 "episode_index", "frame_index",
                                                 "interpolated")]
    for c in extras:
        col = df[c]
        if is_csv:
            num = pd.to_numeric(col.where(col.str.strip() != "", None), errors="coerce")
            # Keep a column numeric when every non-empty cell is a number.
            if not (num.isna() & (col.str.strip() != "")).any():
                col = num
        out[c] = col.to_numpy()
    return Track(frames=out, source=str(path), fps=None, start_time=t0,
                 info={"format": "parquet" if not is_csv else "csv"})
