"""The canonical on-disk dataset of demonstrations.

A directory in the style of LeRobot's v3 layout (without depending on LeRobot)::

    DATASET/
      meta/info.json          format version, fps, units, frame, scene, column schema
      meta/episodes.parquet   one row per episode: episode_index, subject, trial,
                              start_region, length, source_file, data_file, row_group, ...
      data/chunk-000/file-000.parquet
                              frames of many episodes, one Parquet row group per episode:
                              episode_index, frame_index, timestamp, x, y, z,
                              [qx, qy, qz, qw], valid, [extra columns]

Positions are metres in the table frame (z up, origin at the table's centre);
``timestamp`` is seconds from the episode's first frame. One episode is read by reading
its row group only, so a large dataset is never loaded whole to look at one episode.

In memory an episode is a :class:`pandas.DataFrame` with ``t`` (the stored ``timestamp``),
``x, y, z``, ``valid`` and every extra column the source had.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from blindsearch.errors import BadInput
from blindsearch.outputs import atomic_directory, write_json
from blindsearch.scene import Scene

FORMAT = "blindsearch-dataset"
FORMAT_VERSION = 1
EPISODES_PER_FILE = 500

REQUIRED_FRAME_COLUMNS = ("t", "x", "y", "z", "valid")
QUATERNION_COLUMNS = ("qx", "qy", "qz", "qw")
EPISODE_META_COLUMNS = ("subject", "trial", "start_region", "source_file")

BASE_SCHEMA: dict[str, dict[str, str]] = {
    "episode_index": {"dtype": "int64", "unit": "", "description": "episode number, 0-based"},
    "frame_index": {"dtype": "int64", "unit": "", "description": "frame number in the episode"},
    "timestamp": {"dtype": "float64", "unit": "s", "description": "time since episode start"},
    "x": {"dtype": "float64", "unit": "m", "description": "hand position, table frame"},
    "y": {"dtype": "float64", "unit": "m", "description": "hand position, table frame"},
    "z": {"dtype": "float64", "unit": "m", "description": "hand position, table frame (up)"},
    "qx": {"dtype": "float64", "unit": "", "description": "hand orientation quaternion"},
    "qy": {"dtype": "float64", "unit": "", "description": "hand orientation quaternion"},
    "qz": {"dtype": "float64", "unit": "", "description": "hand orientation quaternion"},
    "qw": {"dtype": "float64", "unit": "", "description": "hand orientation quaternion"},
    "valid": {"dtype": "bool", "unit": "", "description": "sample tracked (not occluded)"},
}


@dataclass
class EpisodeRecord:
    """One episode to write: its frames and its metadata.

    ``frames`` needs ``t, x, y, z`` (``valid`` defaults to all true); any other column is
    kept as an extra column. ``meta`` may hold ``subject``, ``trial``, ``start_region``,
    ``source_file`` and any extra scalar fields.
    """

    frames: pd.DataFrame
    meta: dict[str, Any]


def _frames_table(ep_index: int, frames: pd.DataFrame) -> pd.DataFrame:
    df = frames.copy()
    if "valid" not in df:
        df["valid"] = True
    missing = [c for c in ("t", "x", "y", "z") if c not in df]
    if missing:
        raise ValueError(f"episode {ep_index}: frames lack columns {missing}")
    df = df.rename(columns={"t": "timestamp"})
    df = df.drop(columns=[c for c in ("episode_index", "frame_index") if c in df])
    df.insert(0, "frame_index", np.arange(len(df), dtype=np.int64))
    df.insert(0, "episode_index", np.int64(ep_index))
    df["valid"] = df["valid"].astype(bool)
    for c in ("timestamp", "x", "y", "z"):
        df[c] = df[c].astype(np.float64)
    return df.reset_index(drop=True)


def write_dataset(path: str | Path, episodes: Sequence[EpisodeRecord], *, fps: float,
                  scene: Scene, extra_info: dict[str, Any] | None = None,
                  column_docs: dict[str, dict[str, str]] | None = None,
                  episodes_per_file: int = EPISODES_PER_FILE,
                  extra_files: dict[str, str] | None = None) -> Path:
    """Write ``episodes`` as a dataset directory at ``path``, atomically.

    Parameters
    ----------
    path : path
        The dataset directory (replaced if it exists, only once the new one is complete).
    episodes : sequence of EpisodeRecord
        Episodes in order; their index in the sequence is their ``episode_index``.
    fps : float
        Nominal frame rate (Hz) of the frames.
    scene : Scene
        The map the positions refer to; stored in ``meta/info.json``.
    extra_info : dict, optional
        Merged into ``info.json`` (e.g. the generator's configuration).
    column_docs : dict, optional
        Schema entries (dtype, unit, description) for extra columns.
    extra_files : dict, optional
        ``{relative path: text}`` written inside the dataset before it is moved into place
        (e.g. ``config.json``), so that they appear atomically with it.
    """
    if not episodes:
        raise ValueError("a dataset needs at least one episode")
    path = Path(path)
    tables = [_frames_table(i, ep.frames) for i, ep in enumerate(episodes)]
    columns = list(tables[0].columns)
    for i, t in enumerate(tables):
        if list(t.columns) != columns:
            raise ValueError(f"episode {i} has columns {list(t.columns)}, expected {columns}")

    rows = []
    with atomic_directory(path) as tmp:
        (tmp / "meta").mkdir()
        for f0 in range(0, len(tables), episodes_per_file):
            chunk = f0 // (episodes_per_file * 1000)
            rel = f"data/chunk-{chunk:03d}/file-{(f0 // episodes_per_file):03d}.parquet"
            out = tmp / rel
            out.parent.mkdir(parents=True, exist_ok=True)
            group = tables[f0:f0 + episodes_per_file]
            schema = pa.Table.from_pandas(group[0], preserve_index=False).schema
            with pq.ParquetWriter(out, schema) as w:
                for rg, t in enumerate(group):
                    w.write_table(pa.Table.from_pandas(t, schema=schema, preserve_index=False))
                    i = f0 + rg
                    ts = t["timestamp"].to_numpy()
                    meta = dict(episodes[i].meta)
                    rows.append({
                        "episode_index": i,
                        "subject": str(meta.pop("subject", "")),
                        "trial": int(meta.pop("trial", 0)),
                        "start_region": str(meta.pop("start_region", "")),
                        "length": len(t),
                        "duration": float(ts[-1] - ts[0]) if len(ts) else 0.0,
                        "source_file": str(meta.pop("source_file", "")),
                        "data_file": rel,
                        "row_group": rg,
                        **meta,
                    })
        pd.DataFrame(rows).to_parquet(tmp / "meta" / "episodes.parquet", index=False)
        schema_doc = {}
        for c in columns:
            doc = dict(BASE_SCHEMA.get(c, {}))
            doc.update((column_docs or {}).get(c, {}))
            doc.setdefault("dtype", str(tables[0][c].dtype))
            schema_doc[c] = doc
        info = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "fps": float(fps),
            "units": "m",
            "frame": "table (origin at the table centre, z up)",
            "total_episodes": len(tables),
            "total_frames": int(sum(len(t) for t in tables)),
            "scene": scene.to_dict(),
            "columns": schema_doc,
            **(extra_info or {}),
        }
        write_json(tmp / "meta" / "info.json", info)
        for rel, text in (extra_files or {}).items():
            target = tmp / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text)
    return path


class Dataset:
    """A dataset directory opened for reading (see the module docstring).

    ``len(ds)`` episodes; ``ds.episode(i)`` reads episode ``i`` only; iterating yields
    every episode's frames in order; ``ds.episodes`` is the per-episode metadata table;
    ``ds.scene`` the map the positions refer to.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        info_path = self.path / "meta" / "info.json"
        if not self.path.is_dir():
            raise BadInput("not a dataset directory", self.path)
        if not info_path.is_file():
            raise BadInput("not a blindsearch dataset (no meta/info.json)", self.path)
        try:
            self.info: dict[str, Any] = json.loads(info_path.read_text())
        except json.JSONDecodeError as e:
            raise BadInput(f"invalid JSON ({e.msg})", info_path, f"line {e.lineno}") from None
        if self.info.get("format") != FORMAT:
            raise BadInput(f"field 'format' is {self.info.get('format')!r}, expected {FORMAT!r}",
                           info_path)
        if self.info.get("format_version") != FORMAT_VERSION:
            raise BadInput(f"unsupported format_version {self.info.get('format_version')!r}",
                           info_path, "field 'format_version'")
        ep_path = self.path / "meta" / "episodes.parquet"
        try:
            self.episodes: pd.DataFrame = pd.read_parquet(ep_path)
        except (OSError, pa.ArrowInvalid) as e:
            raise BadInput(f"cannot read episode table ({e})", ep_path) from None
        for c in ("episode_index", "length", "data_file", "row_group"):
            if c not in self.episodes:
                raise BadInput(f"missing column '{c}'", ep_path)
        self._scene: Scene | None = None
        self._files: dict[str, pq.ParquetFile] = {}

    def __len__(self) -> int:
        return len(self.episodes)

    def __iter__(self) -> Iterator[pd.DataFrame]:
        for i in range(len(self)):
            yield self.episode(i)

    def __repr__(self) -> str:
        return f"Dataset({str(self.path)!r}, episodes={len(self)}, fps={self.fps})"

    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    @property
    def scene(self) -> Scene:
        if self._scene is None:
            self._scene = Scene.from_dict(self.info["scene"], source=str(self.path))
        return self._scene

    @property
    def extra_columns(self) -> list[str]:
        """Frame columns beyond the canonical ones."""
        base = set(BASE_SCHEMA)
        return [c for c in self.info.get("columns", {}) if c not in base]

    def meta(self, i: int) -> dict[str, Any]:
        """The metadata row of episode ``i`` as a dict."""
        return self.episodes.iloc[self._check(i)].to_dict()

    def _check(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            raise IndexError(f"episode {i} out of range (dataset has {len(self)})")
        return i % len(self)

    def _file(self, rel: str) -> pq.ParquetFile:
        if rel not in self._files:
            full = self.path / rel
            try:
                self._files[rel] = pq.ParquetFile(full)
            except (OSError, pa.ArrowInvalid) as e:
                raise BadInput(f"cannot read frames ({e})", full) from None
        return self._files[rel]

    def episode(self, i: int) -> pd.DataFrame:
        """Frames of episode ``i``: ``episode_index, frame_index, t, x, y, z, valid, ...``."""
        row = self.episodes.iloc[self._check(i)]
        table = self._file(str(row["data_file"])).read_row_group(int(row["row_group"]))
        df = table.to_pandas().rename(columns={"timestamp": "t"})
        missing = [c for c in REQUIRED_FRAME_COLUMNS if c not in df]
        if missing:
            raise BadInput(f"frames lack columns {missing}", self.path / str(row["data_file"]),
                           f"episode {int(row['episode_index'])}")
        return df

    def frames(self) -> pd.DataFrame:
        """All frames of all episodes, concatenated."""
        return pd.concat(list(self), ignore_index=True)


def read_dataset(path: str | Path) -> Dataset:
    """Open the dataset directory at ``path`` (raises :class:`BadInput` when it is not one)."""
    return Dataset(path)
