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

Opening a dataset checks what its files claim before anything is allocated from it, and
refuses with :class:`~blindsearch.errors.BadInput` (naming the file and the field):

* ``meta/info.json`` of at most :data:`MAX_INFO_BYTES` (64 MiB), a JSON object; its
  ``total_episodes`` / ``total_frames``, when present, whole numbers within the limits
  below that agree with the episode table;
* ``meta/episodes.parquet`` of at most :data:`MAX_EPISODES` (1,000,000) rows (from the
  Parquet footer, before the table is read); integer ``length`` of 0 to
  :data:`MAX_EPISODE_FRAMES` (10,000,000) frames, integer ``row_group`` >= 0; in all at
  most :data:`MAX_TOTAL_FRAMES` (10^9) frames;
* every ``data_file`` a relative path inside the dataset directory: no absolute path, no
  ``..``, and no link that resolves outside the directory;
* when an episode is read, its ``row_group`` must exist in its data file and hold exactly
  ``length`` rows (checked from the footer, before the row group is read).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from blindsearch.errors import BadInput
from blindsearch.ingest.track import MAX_EPISODE_FRAMES
from blindsearch.inputs import MAX_JSON_BYTES, lies_inside, read_json_object
from blindsearch.outputs import atomic_directory, write_json
from blindsearch.scene import Scene

FORMAT = "blindsearch-dataset"
FORMAT_VERSION = 1
EPISODES_PER_FILE = 500
#: Limits on what a dataset's files may claim (see the module docstring).
MAX_INFO_BYTES = MAX_JSON_BYTES
MAX_EPISODES = 1_000_000
MAX_TOTAL_FRAMES = 1_000_000_000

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
        self.info: dict[str, Any] = read_json_object(info_path, MAX_INFO_BYTES)
        if self.info.get("format") != FORMAT:
            raise BadInput(f"field 'format' is {self.info.get('format')!r}, expected {FORMAT!r}",
                           info_path)
        if self.info.get("format_version") != FORMAT_VERSION:
            raise BadInput(f"unsupported format_version {self.info.get('format_version')!r}",
                           info_path, "field 'format_version'")
        self._check_info(info_path)
        ep_path = self.path / "meta" / "episodes.parquet"
        try:
            # The row count from the footer first: the table is read whole.
            n_rows = pq.read_metadata(ep_path).num_rows
            if n_rows > MAX_EPISODES:
                raise BadInput(f"{n_rows} episodes, more than the {MAX_EPISODES} allowed",
                               ep_path)
            # Full validation: text that is not UTF-8 would otherwise surface later, as
            # a decode error wherever a column is first used.
            table = pq.read_table(ep_path)
            table.validate(full=True)
            self.episodes: pd.DataFrame = table.to_pandas()
        except (OSError, ValueError, pa.ArrowException) as e:
            raise BadInput(f"cannot read episode table ({e})", ep_path) from None
        for c in ("episode_index", "length", "data_file", "row_group"):
            if c not in self.episodes:
                raise BadInput(f"missing column '{c}'", ep_path)
        self._scene: Scene | None = None
        self._files: dict[str, pq.ParquetFile] = {}
        self._data_paths = self._check_episode_table(ep_path, info_path)

    def _check_info(self, info_path: Path) -> None:
        """The fields of ``info.json`` that readers use: checked once, here."""
        fps = self.info.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps < 1e6:
            raise BadInput(f"must be a frame rate in Hz (0 to 1e6), got {fps!r}", info_path,
                           "field 'fps'")
        for key in ("scene", "columns"):
            if not isinstance(self.info.get(key, {}), dict):
                raise BadInput(f"must be a JSON object, got {self.info[key]!r:.40}", info_path,
                               f"field '{key}'")
        if "scene" not in self.info:
            raise BadInput("missing (the scene the positions refer to)", info_path,
                           "field 'scene'")

    def _check_episode_table(self, ep_path: Path, info_path: Path) -> dict[str, Path]:
        """Counts and data-file names of the episode table (see the module docstring)."""
        ep = self.episodes

        def where(i: int, field: str) -> str:
            return f"episode {ep['episode_index'].iloc[i]}, field '{field}'"

        for c in ("episode_index", "length", "row_group"):
            if not pd.api.types.is_integer_dtype(ep[c]) or ep[c].isna().any():
                raise BadInput(f"must be integers, got {ep[c].dtype}", ep_path, f"field '{c}'")
        length = ep["length"].to_numpy(np.int64)
        bad = np.flatnonzero((length < 0) | (length > MAX_EPISODE_FRAMES))
        if bad.size:
            raise BadInput(f"{length[bad[0]]} frames: must be 0 to {MAX_EPISODE_FRAMES}",
                           ep_path, where(int(bad[0]), "length"))
        bad = np.flatnonzero(ep["row_group"].to_numpy(np.int64) < 0)
        if bad.size:
            raise BadInput("must be >= 0", ep_path, where(int(bad[0]), "row_group"))
        total = int(length.sum())
        if total > MAX_TOTAL_FRAMES:
            raise BadInput(f"{total} frames in all, more than the {MAX_TOTAL_FRAMES} allowed",
                           ep_path, "field 'length'")
        for key, limit, held in (("total_episodes", MAX_EPISODES, len(ep)),
                                 ("total_frames", MAX_TOTAL_FRAMES, total)):
            if key not in self.info:
                continue
            v = self.info[key]
            if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= limit:
                raise BadInput(f"must be a whole number from 0 to {limit}, got {v!r}",
                               info_path, f"field '{key}'")
            if v != held:
                raise BadInput(f"says {v}, but meta/episodes.parquet holds {held}", info_path,
                               f"field '{key}'")
        paths: dict[str, Path] = {}
        root = self.path
        names = ep["data_file"]
        first: dict[Any, int] = {}
        for i, v in enumerate(names.tolist()):  # not np.unique: missing names are floats
            first.setdefault(v if isinstance(v, str) else repr(v), i)
        for i in first.values():
            rel = names.iloc[i]
            # A name from a file is never trusted as a path: it must stay inside the
            # dataset, also after links are followed.
            ok = (isinstance(rel, str) and rel and "\0" not in rel and "\\" not in rel
                  and not Path(rel).is_absolute() and ".." not in Path(rel).parts)
            if not ok:
                raise BadInput(f"{rel!r} is not a relative path inside the dataset", ep_path,
                               where(int(i), "data_file"))
            full = self.path / rel
            if not lies_inside(full, root):
                raise BadInput(f"{rel!r} is a link to outside the dataset", ep_path,
                               where(int(i), "data_file"))
            paths[rel] = full
        return paths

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
            self._scene = Scene.from_dict(self.info["scene"],
                                          source=str(self.path / "meta" / "info.json"))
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
            full = self._data_paths.get(rel)
            if full is None:  # only the names the episode table was checked for
                raise BadInput(f"{rel!r} is not a data file of this dataset", self.path)
            try:
                self._files[rel] = pq.ParquetFile(full)
            except (OSError, ValueError, pa.ArrowException) as e:
                raise BadInput(f"cannot read frames ({e})", full) from None
        return self._files[rel]

    def episode(self, i: int) -> pd.DataFrame:
        """Frames of episode ``i``: ``episode_index, frame_index, t, x, y, z, valid, ...``."""
        table = self.episode_table(i)
        try:
            df = table.to_pandas().rename(columns={"timestamp": "t"})
        except (ValueError, pa.ArrowException) as e:  # e.g. damaged pandas metadata
            row = self.episodes.iloc[self._check(i)]
            raise BadInput(f"cannot read frames ({type(e).__name__}: {e})",
                           self.path / str(row["data_file"]),
                           f"episode {int(row['episode_index'])}") from None
        missing = [c for c in REQUIRED_FRAME_COLUMNS if c not in df]
        if missing:
            row = self.episodes.iloc[self._check(i)]
            raise BadInput(f"frames lack columns {missing}", self.path / str(row["data_file"]),
                           f"episode {int(row['episode_index'])}")
        return df

    def episode_table(self, i: int, columns: Sequence[str] | None = None) -> pa.Table:
        """Episode ``i``'s row group (only ``columns``, when given) as stored, checked
        against the episode table: its data file, row group and length."""
        row = self.episodes.iloc[self._check(i)]
        pf = self._file(str(row["data_file"]))
        rg, length = int(row["row_group"]), int(row["length"])
        ep_path = self.path / "meta" / "episodes.parquet"
        where = f"episode {int(row['episode_index'])}"
        if rg >= pf.metadata.num_row_groups:
            raise BadInput(f"row group {rg} is beyond its data file's "
                           f"{pf.metadata.num_row_groups}", ep_path, f"{where}, field 'row_group'")
        held = pf.metadata.row_group(rg).num_rows
        if held != length:
            raise BadInput(f"{length} frames, but its row group in {row['data_file']} holds "
                           f"{held}", ep_path, f"{where}, field 'length'")
        data_path = self.path / str(row["data_file"])
        if columns is not None:
            absent = [c for c in columns if c not in pf.schema_arrow.names]
            if absent:
                raise BadInput(f"frames lack columns {absent}", data_path, where)
        try:
            table = pf.read_row_group(rg, columns=None if columns is None else list(columns))
            table.validate(full=True)
            return table
        except (OSError, ValueError, pa.ArrowException) as e:
            raise BadInput(f"cannot read frames ({e})", data_path, where) from None

    def frames(self) -> pd.DataFrame:
        """All frames of all episodes, concatenated."""
        return pd.concat(list(self), ignore_index=True)


def read_dataset(path: str | Path) -> Dataset:
    """Open the dataset directory at ``path`` (raises :class:`BadInput` when it is not one)."""
    return Dataset(path)
