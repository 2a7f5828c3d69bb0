"""Opening, timing, finishing and reading back Rerun recordings (rerun-sdk 0.41).

Every view writes an offline ``.rrd`` file by default: a :class:`rerun.RecordingStream`
saved to a temporary name beside the destination and renamed into place once it is
complete (the team's atomic-output rule; a crashed run leaves no half-written
recording). ``spawn=True`` additionally streams the same data to a viewer.

Time: every time-varying entity is logged on two timelines, ``frame`` (a sequence: the
frame or control step index) and ``time`` (a duration, seconds from the episode's start),
so the viewer can scrub either way. Bulk data goes through :func:`rerun.send_columns`
(one call per entity for the whole episode), which is what keeps a 2,000-step rollout
with 1,000 particles per step to well under a second of logging
(``benchmarks/bench_viz.py``).
"""

from __future__ import annotations

import contextlib
import os
from collections import Counter, defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.outputs import atomic_path

#: Analytics stay off for everything blindsearch records (tests and CI must never prompt).
os.environ.setdefault("RERUN_ANALYTICS", "0")

FRAME = "frame"
TIME = "time"


def time_indexes(frames: np.ndarray, t: np.ndarray) -> list[Any]:
    """The two index columns (``frame`` sequence, ``time`` duration) for ``send_columns``."""
    import rerun as rr

    return [rr.TimeColumn(FRAME, sequence=np.asarray(frames, dtype=np.int64)),
            rr.TimeColumn(TIME, duration=np.asarray(t, dtype=np.float64))]


def set_time(rec: Any, frame: int, t: float) -> None:
    """Set both timelines on ``rec`` for the row-wise ``rec.log`` calls that follow."""
    rec.set_time(FRAME, sequence=int(frame))
    rec.set_time(TIME, duration=float(t))


@contextlib.contextmanager
def open_recording(app_id: str, rrd: str | Path | None, blueprint: Any = None,
                   spawn: bool = False) -> Iterator[Any]:
    """Yield a :class:`rerun.RecordingStream` that writes ``rrd`` (atomically) and/or a viewer.

    Parameters
    ----------
    app_id : str
        Rerun application id (``blindsearch-dataset``, ...): the viewer groups recordings
        and remembers layouts by it.
    rrd : path or None
        Destination ``.rrd`` file; ``None`` records to the viewer only (needs ``spawn``).
    blueprint : rerun.blueprint.Blueprint, optional
        Default layout, stored in the file so it opens ready to read.
    spawn : bool
        Also start (or connect to) a viewer and stream the recording to it.
    """
    import rerun as rr

    if rrd is None and not spawn:
        raise ValueError("nothing to record to: give an .rrd path or spawn=True")
    rec = rr.RecordingStream(app_id)
    if rrd is None:
        rec.spawn(default_blueprint=blueprint)
        try:
            yield rec
        finally:
            rec.flush()
        return
    with atomic_path(rrd) as tmp:
        rec.save(tmp, default_blueprint=blueprint)
        try:
            yield rec
        finally:
            rec.flush()
            # disconnect() finishes the file (footer + manifest); without it the reader
            # treats the file as a legacy one.
            rec.disconnect()
    if spawn:
        # Opening the finished file keeps exactly one code path for the data.
        import subprocess
        import sys

        subprocess.Popen([sys.executable, "-m", "rerun", str(rrd)])


@dataclass(frozen=True)
class RrdSummary:
    """What a recording holds, read back with :class:`rerun.chunk.RrdReader`.

    ``rows``: temporal rows per entity path; ``static_rows``: static rows per entity path;
    ``timelines``: the timelines each entity path is indexed by (``log_time`` excluded);
    ``components``: component column names seen per entity path; ``instances``: the total
    number of instances logged per (entity path, component), e.g. particles over all steps;
    ``n_blueprints``: the
    blueprint stores in the file.
    """

    rows: dict[str, int]
    static_rows: dict[str, int]
    timelines: dict[str, frozenset[str]]
    components: dict[str, frozenset[str]]
    instances: dict[tuple[str, str], int]
    n_blueprints: int

    @property
    def entities(self) -> set[str]:
        return set(self.rows) | set(self.static_rows)


def read_summary(path: str | Path) -> RrdSummary:
    """Per-entity row counts, timelines and components of the ``.rrd`` file at ``path``."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    rows: Counter[str] = Counter()
    static_rows: Counter[str] = Counter()
    timelines: dict[str, set[str]] = defaultdict(set)
    components: dict[str, set[str]] = defaultdict(set)
    instances: Counter[tuple[str, str]] = Counter()
    for ch in reader.stream().to_chunks():
        ent = ch.entity_path
        if ch.is_static:
            static_rows[ent] += ch.num_rows
        else:
            rows[ent] += ch.num_rows
        timelines[ent] |= {t for t in ch.timeline_names if t != "log_time"}
        batch = ch.to_record_batch()
        for f, col in zip(batch.schema, batch.columns, strict=True):
            meta = f.metadata or {}
            comp = meta.get(b"rerun:component")
            if comp and meta.get(b"rerun:kind") == b"data":
                components[ent].add(comp.decode())
                instances[(ent, comp.decode())] += len(col.flatten())
    return RrdSummary(dict(rows), dict(static_rows),
                      {k: frozenset(v) for k, v in timelines.items()},
                      {k: frozenset(v) for k, v in components.items()},
                      dict(instances),
                      len(reader.blueprints()))


def read_index(path: str | Path, entity: str, timeline: str) -> np.ndarray:
    """The values of ``timeline`` over the temporal rows of ``entity`` in a ``.rrd`` file, sorted.

    ``duration`` timelines come back in seconds (float), ``sequence`` ones as int64.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    parts = []
    for ch in RrdReader(str(path)).stream().to_chunks():
        if ch.entity_path != entity or ch.is_static or timeline not in ch.timeline_names:
            continue
        col = ch.to_record_batch().column(timeline)
        if pa.types.is_duration(col.type):
            parts.append(col.cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9)
        else:
            parts.append(col.to_numpy(zero_copy_only=False).astype(np.int64))
    return np.sort(np.concatenate(parts)) if parts else np.zeros(0)
