"""Dataset out to recording formats: ``blindsearch export``.

One file per episode, ``episode_000000.csv`` / ``.mcap``, in a directory built atomically
(an existing directory is replaced only when empty or a previous export, which holds
``config.json``). What each format carries:

* ``motive-csv``: a Motive 1.23 export, Y-up by default (``up="z"`` for Motive's Z-up
  option), metres; a rigid body ``hand`` (quaternion) when the dataset has orientations,
  else a marker ``hand``; invalid frames as empty cells. The episode's metadata goes to
  the sidecar ``episode_000000.csv.meta.json``, which ``ingest`` reads back.
* ``c3d``: one point ``hand`` in millimetres, Z-up by default (``up="y"``: Y-up),
  invalid frames with residual -1; the metadata in the sidecar ``episode_000000.c3d.meta.json``
  as for Motive; no orientation (C3D points have none);
* ``mcap``: JSON ``foxglove.PoseInFrame`` on ``/hand/pose``, frame ``table``;
* ``mcap-ros2``: ROS 2 ``geometry_msgs/msg/PoseStamped`` (CDR) on ``/hand/pose``.
  Both MCAP kinds carry the episode metadata in a ``blindsearch.episode`` metadata record.

Extra frame columns (e.g. a synthetic dataset's ground truth) have no place in these
formats and are not exported.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

from blindsearch.errors import BadInput
from blindsearch.ingest.dataset import read_dataset
from blindsearch.outputs import atomic_directory, to_jsonable

FORMATS = ("motive-csv", "c3d", "mcap", "mcap-ros2")
INTERNAL_META = ("episode_index", "length", "duration", "data_file", "row_group",
                 "source_file", "source_format", "source_channel")


def _episode_meta(row: dict[str, Any]) -> dict[str, Any]:
    meta = {}
    for k, v in row.items():
        if k in INTERNAL_META:
            continue
        if hasattr(v, "item"):
            v = v.item()
        if isinstance(v, float) and math.isnan(v):
            continue
        if isinstance(v, str | int | float | bool):
            meta[k] = v
    return meta


def export_dataset(dataset_path: str | Path, fmt: str, out_dir: str | Path, *,
                   up: str | None = None,
                   topic: str | None = None, body: str = "hand",
                   recorded_as: str | Path | None = None) -> list[Path]:
    """Write every episode of a dataset as one file of format ``fmt`` in ``out_dir``.

    Parameters
    ----------
    dataset_path : path
        The dataset directory.
    fmt : {"motive-csv", "c3d", "mcap", "mcap-ros2"}
        Output format (see the module docstring).
    out_dir : path
        Output directory (created atomically).
    up : {"y", "z"}, optional
        Motive CSV and C3D: the up axis written (default: y for Motive, z for C3D).
    topic : str, optional
        MCAP only: the topic (default ``/hand/pose``).
    body : str
        Motive CSV and C3D: the rigid body / marker / point name.
    recorded_as : path, optional
        The dataset's final path, when ``dataset_path`` is a temporary copy (``synth
        --format`` exports before moving its output into place): the config records it,
        and ``out_dir`` relative to it, instead of the temporary names.

    Returns
    -------
    list of Path
        The episode files written, in episode order.
    """
    from blindsearch.ingest.c3d_io import write_c3d
    from blindsearch.ingest.files import SIDECAR_SUFFIX, _check_out
    from blindsearch.ingest.mcap_io import DEFAULT_TOPIC, write_mcap
    from blindsearch.ingest.motive import write_motive_csv

    if fmt not in FORMATS:
        raise BadInput(f"unknown format {fmt!r} (use {', '.join(FORMATS)})",
                       where="option --format")
    if up is None:
        up = "z" if fmt == "c3d" else "y"
    if up not in ("y", "z"):
        raise BadInput(f"unknown up axis {up!r} (use y or z)", where="option --up")
    ds = read_dataset(dataset_path)
    out_dir = Path(out_dir)
    _check_out(out_dir, "config.json", "a blindsearch export")
    names = []
    with atomic_directory(out_dir) as tmp:
        for i in range(len(ds)):
            frames = ds.episode(i)
            row = ds.meta(i)
            meta = _episode_meta(row)
            start = float(meta.get("start_time", 0.0) or 0.0)
            if fmt in ("motive-csv", "c3d"):
                if fmt == "motive-csv":
                    name = f"episode_{i:06d}.csv"
                    write_motive_csv(tmp / name, frames, ds.fps, body=body, up=up,
                                     start_time=start, take_name=f"episode {i}")
                else:
                    name = f"episode_{i:06d}.c3d"
                    write_c3d(tmp / name, frames, ds.fps, body=body, up=up, start_time=start)
                (tmp / (name + SIDECAR_SUFFIX)).write_text(
                    json.dumps(to_jsonable(meta), indent=2) + "\n")
            else:
                name = f"episode_{i:06d}.mcap"
                write_mcap(tmp / name, frames, ds.fps,
                           kind="json" if fmt == "mcap" else "ros2",
                           topic=topic or DEFAULT_TOPIC, start_time_ns=int(round(start * 1e9)),
                           meta=meta)
            names.append(name)
        from blindsearch.provenance import stamp

        shown, shown_out = Path(dataset_path), Path(out_dir)
        if recorded_as is not None:
            with contextlib.suppress(ValueError):
                shown_out = Path(recorded_as) / shown_out.relative_to(dataset_path)
            shown = Path(recorded_as)

        config = {"command": "export",
                  "dataset": str(shown), "format": fmt, "out": str(shown_out), "up": up,
                  "topic": topic, "body": body, "files": names}
        (tmp / "config.json").write_text(json.dumps(to_jsonable(stamp(config)), indent=2) + "\n")
    return [out_dir / n for n in names]
