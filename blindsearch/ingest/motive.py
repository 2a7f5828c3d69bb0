"""OptiTrack Motive CSV exports (format versions 1.2x): reader and writer.

The layout Motive writes (lines end CRLF)::

    Format Version,1.23,Take Name,...,Export Frame Rate,120.000000,...,Rotation Type,
        Quaternion,Length Units,Meters,Coordinate Space,Global
    <blank>
    ,Type,Rigid Body,Rigid Body,...,Rigid Body Marker,...,Marker,...     (absent before 1.2x)
    ,Name,hand,hand,...,hand:Marker1,...,Unlabeled 1001,...
    ,ID,1,1,...
    ,Parent,...                                                          (format 1.25 only)
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,...
    0,0.000000,0.01,...

The reader is driven by the labels (column 2 of each descriptor row, the ``Frame`` header),
never by line numbers. Without a ``Type`` row, a column with a ``Rotation`` group belongs to
a rigid body, a ``NAME:MARKER`` name whose prefix is a rigid body to a rigid body marker,
anything else to a marker. Occluded samples are empty cells: such frames are invalid.
Euler angles (``Rotation Type`` ``XYZ``, ``ZYX``, ...) are degrees about the fixed capture
axes in the order named (scipy's lowercase, extrinsic convention); they are stored as
quaternions.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from blindsearch.errors import BadInput
from blindsearch.ingest.track import QUATERNION, Track, remap_up, z_up_to
from blindsearch.outputs import atomic_write_bytes

UNITS = {"meters": 1.0, "m": 1.0, "centimeters": 0.01, "cm": 0.01, "millimeters": 0.001,
         "mm": 0.001}
UNIT_NAMES = {"m": "Meters", "cm": "Centimeters", "mm": "Millimeters"}
LABELS = ("Type", "Name", "ID", "Parent")
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@dataclass
class _Body:
    type: str
    name: str
    columns: dict[tuple[str, str], int] = field(default_factory=dict)  # (group, axis) -> col


def _decode(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise BadInput("no such file", path) from None
    except IsADirectoryError:
        raise BadInput("is a directory, expected a Motive CSV file", path) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _header_dict(cells: list[str]) -> dict[str, str]:
    return {cells[i].strip(): cells[i + 1].strip() for i in range(0, len(cells) - 1, 2)
            if cells[i].strip()}


def _bodies(rows: dict[str, list[str]], group: list[str], header: list[str]) -> list[_Body]:
    names = rows.get("Name")
    types = rows.get("Type")
    bodies: dict[tuple[str, str], _Body] = {}
    if names is None:
        return []

    def cell(row: list[str] | None, j: int) -> str:
        return row[j].strip() if row is not None and j < len(row) else ""

    for j in range(2, len(header)):
        name = cell(names, j)
        if not name:
            continue
        typ = cell(types, j)
        key = (typ, name)
        b = bodies.setdefault(key, _Body(typ, name))
        b.columns[(cell(group, j), header[j].strip())] = j
    out = list(bodies.values())
    if types is None:
        # No Type row (older exports): infer from the column groups and names.
        rigid = {b.name for b in out if any(g == "Rotation" for g, _ in b.columns)}
        for b in out:
            if b.name in rigid:
                b.type = "Rigid Body"
            elif ":" in b.name and b.name.split(":", 1)[0] in rigid:
                b.type = "Rigid Body Marker"
            else:
                b.type = "Marker"
    return out


def _choose(bodies: list[_Body], body: str | None, path: Path, where: str) -> _Body:
    rigid = [b for b in bodies if b.type == "Rigid Body"]
    markers = [b for b in bodies if b.type == "Marker"]
    if body is None:
        if len(rigid) == 1:
            return rigid[0]
        if not rigid and len(markers) == 1:
            return markers[0]
        names = ", ".join(b.name for b in (rigid or markers)) or "none"
        kind = "rigid bodies" if rigid else "markers"
        raise BadInput(f"{len(rigid or markers)} {kind} ({names}): choose one with --body",
                       path, where)
    exact = [b for b in bodies if b.name == body]
    if not exact:
        exact = [b for b in bodies if b.name.split(":")[-1] == body]
    if len(exact) == 1:
        return exact[0]
    if len(exact) > 1:
        # A rigid body and its marker can share a short name: prefer the rigid body.
        rb = [b for b in exact if b.type == "Rigid Body"]
        if len(rb) == 1:
            return rb[0]
    names = ", ".join(f"{b.name} ({b.type})" for b in bodies) or "none"
    raise BadInput(f"no body named '{body}' (present: {names})", path, where)


def read_motive_csv(path: str | Path, body: str | None = None, up: str = "y") -> Track:
    """Read one body's trajectory from a Motive CSV export.

    Parameters
    ----------
    path : path
        The CSV file.
    body : str, optional
        Rigid body or marker name (a marker may be named without its ``BODY:`` prefix).
        Default: the only rigid body (or, when there is none, the only marker).
    up : {"y", "z"}
        The export's up axis: ``"y"`` (Motive's default) is remapped to Z-up;
        ``"z"`` for exports made with Motive's Z-up option.

    Returns
    -------
    Track
        Metres, Z-up capture frame; ``t`` from the first exported frame. Rigid bodies carry
        a quaternion (``qx, qy, qz, qw``), markers do not. A frame with any empty cell of
        the body is invalid.
    """
    path = Path(path)
    text = _decode(path)
    lines = text.splitlines()
    if not text.strip():
        raise BadInput("empty file", path, "line 1")
    first = next(csv.reader([lines[0]]))
    meta = _header_dict(first)
    if "Format Version" not in meta:
        raise BadInput("not a Motive CSV export (no 'Format Version' field)", path, "line 1")

    header_line = None
    rows: dict[str, list[str]] = {}
    group: list[str] = []
    for i in range(1, len(lines)):
        if not lines[i].strip():
            continue
        cells = next(csv.reader([lines[i]]))
        if cells[0].strip() == "Frame":
            header_line = i
            break
        label = cells[1].strip() if len(cells) > 1 else ""
        if cells[0].strip() == "" and label in LABELS:
            rows[label] = cells
        elif cells[0].strip() == "" and label == "":
            group = cells
        else:
            raise BadInput(f"unexpected descriptor row starting {lines[i][:30]!r}", path,
                           f"line {i + 1}")
    if header_line is None:
        raise BadInput("no header row 'Frame,Time (Seconds),...' (truncated?)", path,
                       f"line {len(lines)}")
    hl = f"line {header_line + 1}"
    header = next(csv.reader([lines[header_line]]))
    if len(header) < 2 or not header[1].strip().startswith("Time"):
        raise BadInput("second header column must be 'Time (Seconds)'", path, hl)
    if "Name" not in rows:
        raise BadInput("no 'Name' row above the header", path, hl)
    if not group:
        raise BadInput("no Rotation/Position group row above the header", path, hl)

    unit_name = meta.get("Length Units", "Meters")
    if unit_name.lower() not in UNITS:
        raise BadInput(f"unknown Length Units {unit_name!r}", path, "line 1, field 'Length Units'")
    scale = UNITS[unit_name.lower()]
    fps = None
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        if key in meta:
            try:
                fps = float(meta[key])
            except ValueError:
                raise BadInput(f"'{key}' is not a number: {meta[key]!r}", path,
                               f"line 1, field '{key}'") from None
            if not fps > 0:
                raise BadInput(f"'{key}' must be positive", path, f"line 1, field '{key}'")
            break

    bodies = _bodies(rows, group, header)
    chosen = _choose(bodies, body, path, hl)
    cols = chosen.columns

    def need(g: str, axis: str) -> int:
        if (g, axis) not in cols:
            raise BadInput(f"{chosen.type.lower()} '{chosen.name}' has no {g} {axis} column",
                           path, hl)
        return cols[(g, axis)]

    pos_cols = [need("Position", a) for a in "XYZ"]
    rot_type = meta.get("Rotation Type", "")
    rot_cols: list[int] = []
    if chosen.type == "Rigid Body":
        if rot_type == "" and ("Rotation", "W") in cols:
            rot_type = "Quaternion"
        if rot_type == "Quaternion":
            rot_cols = [need("Rotation", a) for a in "XYZW"]
        elif rot_type.upper() in EULER_ORDERS:
            rot_cols = [need("Rotation", a) for a in "XYZ"]
        else:
            raise BadInput(f"unknown Rotation Type {rot_type!r}", path,
                           "line 1, field 'Rotation Type'")

    # Data rows: every line after the header must have the header's number of cells.
    data_lines = lines[header_line + 1:]
    while data_lines and not data_lines[-1].strip():
        data_lines.pop()
    if not data_lines:
        raise BadInput("no data rows after the header (truncated?)", path, hl)
    n_cells = len(header)
    for k, ln in enumerate(data_lines):
        if ln.count(",") + 1 != n_cells:
            raise BadInput(f"expected {n_cells} fields, found {ln.count(',') + 1} (truncated?)",
                           path, f"line {header_line + 2 + k}")
    total = meta.get("Total Exported Frames")
    if total is not None and total.isdigit() and len(data_lines) < int(total):
        raise BadInput(f"truncated: header says {int(total)} frames, file has "
                       f"{len(data_lines)}", path, f"line {header_line + 1 + len(data_lines)}")

    use = [0, 1, *rot_cols, *pos_cols]
    try:
        table = pd.read_csv(io.StringIO("\n".join(data_lines)), header=None, usecols=use,
                            dtype=str, keep_default_na=False, na_filter=False)
    except (pd.errors.ParserError, ValueError) as e:  # e.g. a quote never closed
        raise BadInput(f"malformed data rows ({str(e).splitlines()[0]})", path,
                       f"line {header_line + 2}") from None
    if len(table) != len(data_lines):  # a quoted field spanning lines merged some rows
        raise BadInput(f"{len(data_lines)} data lines read as {len(table)} rows (an "
                       "unbalanced quote?)", path, f"line {header_line + 2}")
    names = {0: "Frame", 1: "Time (Seconds)"}
    for g, a in cols:
        names[cols[(g, a)]] = f"{chosen.name} {g} {a}".strip()
    values = {}
    for j in use:
        raw = table[j].str.strip()
        num = pd.to_numeric(raw.where(raw != "", None), errors="coerce")
        bad = np.flatnonzero(num.isna().to_numpy() & (raw != "").to_numpy())
        if len(bad):
            r = int(bad[0])
            raise BadInput(f"not a number: {raw.iloc[r]!r}", path,
                           f"line {header_line + 2 + r}, field '{names[j]}' (column {j + 1})")
        values[j] = num.to_numpy(dtype=float)
    time = values[1]
    if np.any(np.isnan(time)):
        r = int(np.flatnonzero(np.isnan(time))[0])
        raise BadInput("empty time cell", path, f"line {header_line + 2 + r}, field "
                       "'Time (Seconds)'")
    frames = pd.DataFrame({"t": time - time[0]})
    pos = np.column_stack([values[j] for j in pos_cols]) * scale
    frames["x"], frames["y"], frames["z"] = pos[:, 0], pos[:, 1], pos[:, 2]
    valid = np.all(np.isfinite(pos), axis=1)
    if rot_cols:
        rot = np.column_stack([values[j] for j in rot_cols])
        valid &= np.all(np.isfinite(rot), axis=1)
        if rot_type == "Quaternion":
            q = rot
        else:
            from scipy.spatial.transform import Rotation

            q = np.full((len(rot), 4), np.nan)
            ok = np.all(np.isfinite(rot), axis=1)
            if ok.any():
                q[ok] = Rotation.from_euler(rot_type.lower(), rot[ok], degrees=True).as_quat()
        for c, col in zip(QUATERNION, q.T, strict=True):
            frames[c] = col
    frames["valid"] = valid
    frames.loc[~valid, ["x", "y", "z"]] = np.nan
    frames = remap_up(frames, up)
    return Track(
        frames=frames, source=str(path), fps=fps, start_time=float(time[0]),
        meta={},
        info={"format": "motive-csv", "format_version": meta.get("Format Version"),
              "take_name": meta.get("Take Name", ""), "body": chosen.name,
              "body_type": chosen.type, "length_units": unit_name, "rotation_type": rot_type,
              "up": up, "capture_start_time": meta.get("Capture Start Time", "")},
    )


def _fmt(v: float, digits: int) -> str:
    return "" if not np.isfinite(v) else f"{v:.{digits}f}"


def write_motive_csv(path: str | Path, frames: pd.DataFrame, fps: float, *, body: str = "hand",
                     up: str = "y", units: str = "m", rotation: str = "Quaternion",
                     format_version: str = "1.23", start_time: float = 0.0,
                     take_name: str = "blindsearch export") -> Path:
    """Write ``frames`` (table frame, Z-up) as a Motive CSV export, atomically.

    A rigid body ``body`` when the frames carry a quaternion, else a single marker.
    Invalid frames are written as empty cells, the way Motive writes occlusions.
    ``format_version`` ``"1.25"`` adds the ``Parent`` row; versions below ``"1.2"`` omit
    the ``Type`` row. Positions are written with 9 decimals in metres (6 in mm), finer than
    Motive's own 6, so a round trip reproduces them to well below a micrometre.
    """
    if units not in UNIT_NAMES:
        raise ValueError(f"units must be one of {sorted(UNIT_NAMES)}")
    scale = 1.0 / UNITS[units]
    digits = {"m": 9, "cm": 8, "mm": 6}[units]
    f = z_up_to(frames, up)
    n = len(f)
    valid = f["valid"].to_numpy(dtype=bool) if "valid" in f else np.ones(n, bool)
    pos = f[["x", "y", "z"]].to_numpy(dtype=float) * scale
    rigid = all(c in f for c in QUATERNION)
    ver = tuple(int(p) for p in format_version.split(".")[:2])
    with_type = ver >= (1, 2)
    with_parent = ver >= (1, 25)
    t = f["t"].to_numpy(dtype=float) + start_time

    if rigid:
        q = f[list(QUATERNION)].to_numpy(dtype=float)
        if rotation == "Quaternion":
            rot, rot_axes = q, "XYZW"
        else:
            from scipy.spatial.transform import Rotation

            rot = np.full((n, 3), np.nan)
            ok = np.all(np.isfinite(q), axis=1) & valid
            if ok.any():
                rot[ok] = Rotation.from_quat(q[ok]).as_euler(rotation.lower(), degrees=True)
            rot_axes = "XYZ"
        ncol = len(rot_axes) + 4
        types = ["Rigid Body"] * ncol
        names = [body] * ncol
        groups = ["Rotation"] * len(rot_axes) + ["Position"] * 3 + ["Mean Marker Error"]
        axes = list(rot_axes) + ["X", "Y", "Z", ""]
    else:
        types, names, groups, axes = ["Marker"] * 3, [body] * 3, ["Position"] * 3, list("XYZ")
    head = [
        "Format Version", format_version, "Take Name", take_name,
        "Capture Frame Rate", f"{fps:.6f}", "Export Frame Rate", f"{fps:.6f}",
        "Capture Start Time", "", "Total Frames in Take", str(n),
        "Total Exported Frames", str(n), "Rotation Type", rotation,
        "Length Units", UNIT_NAMES[units], "Coordinate Space", "Global",
    ]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\r\n")
    w.writerow(head)
    w.writerow([])
    if with_type:
        w.writerow(["", "Type", *types])
    w.writerow(["", "Name", *names])
    w.writerow(["", "ID", *(["1"] * len(names))])
    if with_parent:
        w.writerow(["", "Parent", *([""] * len(names))])
    w.writerow(["", "", *groups])
    w.writerow(["Frame", "Time (Seconds)", *axes])
    for i in range(n):
        cells = [str(i), f"{t[i]:.9f}"]
        if rigid:
            if valid[i]:
                cells += [_fmt(v, 9) for v in rot[i]] + [_fmt(v, digits) for v in pos[i]]
                cells.append(_fmt(0.0, 6))
            else:
                cells += [""] * (len(rot_axes) + 4)
        else:
            cells += [_fmt(v, digits) for v in pos[i]] if valid[i] else ["", "", ""]
        w.writerow(cells)
    return atomic_write_bytes(path, out.getvalue().encode("utf-8"))
