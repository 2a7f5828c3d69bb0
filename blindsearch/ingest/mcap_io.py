"""MCAP recordings of a hand pose: reader and writer.

Two channel kinds are understood:

* JSON messages with the Foxglove schema ``foxglove.PoseInFrame``
  (``timestamp {sec, nsec}``, ``frame_id``, ``pose {position {x,y,z}, orientation {x,y,z,w}}``);
* ROS 2 ``geometry_msgs/msg/PoseStamped`` messages (CDR, decoded by ``mcap-ros2-support``).

The sample time is the pose's own stamp (``timestamp`` / ``header.stamp``), not the log time,
which includes transport latency. A pose with a non-finite coordinate (ROS's way of saying
"not tracked") is an invalid sample; so is a frame with no message at all.

Files written by :func:`write_mcap` also carry a metadata record ``blindsearch.episode``
(frame rate, frame count, start stamp, whether there is an orientation, and the episode's
metadata), so a dataset -> MCAP -> dataset round trip keeps invalid frames at either end of
an episode and the episode's subject/trial/start region. Other recorders' files need none.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.errors import BadInput
from blindsearch.ingest.track import QUATERNION, Track
from blindsearch.outputs import atomic_path

FOXGLOVE_POSE = "foxglove.PoseInFrame"
ROS2_POSE = "geometry_msgs/msg/PoseStamped"
DEFAULT_TOPIC = "/hand/pose"
METADATA_NAME = "blindsearch.episode"

_NUM = {"type": "number"}
FOXGLOVE_POSE_SCHEMA = {
    "title": FOXGLOVE_POSE,
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "title": "time", "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
        "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {
            "position": {"type": "object",
                         "properties": {"x": _NUM, "y": _NUM, "z": _NUM}},
            "orientation": {"type": "object",
                            "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}}},
    },
}

_SEP = "=" * 80 + "\n"
POSE_STAMPED_MSGDEF = (
    "std_msgs/Header header\nPose pose\n"
    + _SEP + "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    + _SEP + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    + _SEP + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    + _SEP + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + _SEP + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)


def _kind(channel: Any, schema: Any) -> str | None:
    if schema is None:
        return None
    if channel.message_encoding == "json" and schema.name == FOXGLOVE_POSE:
        return "json"
    if channel.message_encoding == "cdr" and schema.name == ROS2_POSE:
        return "ros2"
    return None


def _field(obj: Any, dotted: str, path: Path, where: str) -> Any:
    cur = obj
    for part in dotted.split("."):
        if isinstance(cur, dict):
            if part not in cur:
                raise BadInput(f"missing field '{dotted}'", path, where)
            cur = cur[part]
        else:
            if not hasattr(cur, part):
                raise BadInput(f"missing field '{dotted}'", path, where)
            cur = getattr(cur, part)
    return cur


def _number(v: Any, dotted: str, path: Path, where: str) -> float:
    if v is None:
        return math.nan  # JSON has no NaN: null is "not tracked"
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise BadInput(f"field '{dotted}' is not a number: {v!r}", path, where)
    return float(v)


def _check_chunks(f: Any, summary: Any, path: Path) -> None:
    """Decompress every chunk and check its CRC before any message is read.

    The reader decompresses a chunk lazily, deep inside message iteration, and a damaged
    one surfaces as the compressor's own exception (``zstandard.ZstdError``, lz4's
    ``RuntimeError``) with no record of where. Reading each chunk here, as the reader
    would (the chunk index's offset, past the opcode and length), names the chunk. Any
    exception while decoding untrusted bytes means the chunk is damaged, whatever the
    library calls it, hence the broad ``except``.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream

    for i, index in enumerate(summary.chunk_indexes):
        where = f"chunk {i} at byte {index.chunk_start_offset}"
        try:
            f.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(f))
            get_chunk_data_stream(chunk, validate_crc=True)
        except Exception as e:  # noqa: BLE001 - see the docstring
            msg = str(e).splitlines()[0] if str(e) else ""
            raise BadInput(f"damaged chunk ({type(e).__name__}: {msg})", path, where) from None


def _check_ros2_schema(channels: Any, schemas: Any, topic: str, path: Path) -> None:
    """Parse the channel's ROS 2 message definition before any message is decoded.

    A damaged definition makes ``mcap_ros2``'s parser print to stderr and raise its own
    exception types; parsing it here, quietly, turns that into one named error.
    """
    from mcap_ros2.decoder import DecoderFactory

    ch = next(c for c in channels.values() if c.topic == topic)
    try:
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            DecoderFactory().decoder_for(ch.message_encoding, schemas.get(ch.schema_id))
    except Exception as e:  # noqa: BLE001 - any failure to parse untrusted text
        msg = str(e).splitlines()[0][:120] if str(e) else ""
        raise BadInput(f"damaged ROS 2 message definition ({type(e).__name__}: {msg})", path,
                       f"schema of topic '{topic}'") from None


def read_mcap(path: str | Path, topic: str | None = None) -> Track:
    """Read a hand trajectory from one pose topic of an MCAP file.

    Parameters
    ----------
    path : path
        The ``.mcap`` file.
    topic : str, optional
        The channel's topic. Default: the only ``foxglove.PoseInFrame`` (JSON) or
        ``geometry_msgs/msg/PoseStamped`` (ROS 2) channel.

    Returns
    -------
    Track
        Positions as recorded (metres; MCAP/ROS frames are Z-up), with the orientation.
    """
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise BadInput("no such file", path) from None
    if path.is_dir():
        raise BadInput("is a directory, expected an MCAP file", path)
    if size == 0:
        raise BadInput("empty file", path, "byte 0")
    corrupt = (McapError, struct.error, EOFError, ValueError, KeyError, IndexError)
    with path.open("rb") as f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
        except InvalidMagic:
            raise BadInput("not an MCAP file (bad magic bytes)", path, "byte 0") from None
        except corrupt as e:
            raise BadInput(f"not an MCAP file ({type(e).__name__}: {e})", path, "byte 0") from None
        try:
            reader.get_header()  # checks the header record
            summary = reader.get_summary()
        except corrupt as e:
            raise BadInput(f"not a complete MCAP file ({type(e).__name__}: {e}; truncated?)",
                           path, f"{size} bytes") from None
        if summary is None:
            raise BadInput("MCAP file has no summary section (truncated or still being "
                           "recorded?)", path, f"{size} bytes")
        _check_chunks(f, summary, path)
        channels = summary.channels
        schemas = summary.schemas
        pose_topics = {c.topic: _kind(c, schemas.get(c.schema_id)) for c in channels.values()}
        supported = sorted(t for t, k in pose_topics.items() if k)
        listing = ", ".join(supported) or "none"
        if topic is None:
            if len(supported) != 1:
                others = ", ".join(sorted(pose_topics)) or "none"
                msg = (f"{len(supported)} pose topics ({listing}): choose one with --topic"
                       if supported else
                       f"no {FOXGLOVE_POSE} (JSON) or {ROS2_POSE} channel (topics: {others})")
                raise BadInput(msg, path)
            topic = supported[0]
        elif topic not in pose_topics:
            raise BadInput(f"unknown topic (pose topics: {listing})", path, f"topic '{topic}'")
        elif pose_topics[topic] is None:
            ch = next(c for c in channels.values() if c.topic == topic)
            sc = schemas.get(ch.schema_id)
            raise BadInput(f"channel has schema {getattr(sc, 'name', None)!r} "
                           f"({ch.message_encoding}), not {FOXGLOVE_POSE} or {ROS2_POSE}",
                           path, f"topic '{topic}'")
        kind = pose_topics[topic]
        if kind == "ros2":
            _check_ros2_schema(channels, schemas, topic, path)

        meta_rec: dict[str, str] = {}
        stamps: list[int] = []
        rows: list[tuple[float, ...]] = []
        k = -1
        try:
            for m in reader.iter_metadata():
                if m.name == METADATA_NAME:
                    meta_rec = dict(m.metadata)
            if kind == "json":
                it = ((msg, None) for _s, _c, msg in reader.iter_messages(topics=[topic]))
            else:
                it = ((msg, dec) for _s, _c, msg, dec in
                      reader.iter_decoded_messages(topics=[topic]))
            for k, (msg, dec) in enumerate(it):
                where = f"topic '{topic}', message {k}"
                if kind == "json":
                    try:
                        obj = json.loads(msg.data)
                    except (json.JSONDecodeError, UnicodeDecodeError) as e:
                        raise BadInput(f"message is not JSON ({e})", path, where) from None
                    sec = _field(obj, "timestamp.sec", path, where)
                    nsec = _field(obj, "timestamp.nsec", path, where)
                else:
                    obj = dec
                    sec = _field(obj, "header.stamp.sec", path, where)
                    nsec = _field(obj, "header.stamp.nanosec", path, where)
                if not (isinstance(sec, int) and isinstance(nsec, int)):
                    raise BadInput("timestamp sec/nsec must be integers", path, where)
                stamps.append(sec * 1_000_000_000 + nsec)
                vals = []
                for part in ("position.x", "position.y", "position.z", "orientation.x",
                             "orientation.y", "orientation.z", "orientation.w"):
                    name = "pose." + part
                    vals.append(_number(_field(obj, name, path, where), name, path, where))
                rows.append(tuple(vals))
        except BadInput:
            raise
        except corrupt as e:
            raise BadInput(f"corrupt MCAP data ({type(e).__name__}: {e})", path,
                           f"topic '{topic}', after message {k}") from None
    if not stamps:
        raise BadInput("topic has no messages", path, f"topic '{topic}'")
    ns = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    ns = ns[order]
    dup = np.flatnonzero(np.diff(ns) == 0)
    if len(dup):
        raise BadInput(f"two messages with the same stamp ({int(ns[dup[0]])} ns)", path,
                       f"topic '{topic}', message {int(order[dup[0] + 1])}")
    vals = np.asarray(rows, dtype=float)[order]

    def meta_num(key: str, cast: Any) -> Any:
        if key not in meta_rec:
            return None
        try:
            return cast(meta_rec[key])
        except ValueError:
            raise BadInput(f"metadata '{key}' is not a number: {meta_rec[key]!r}", path,
                           f"metadata '{METADATA_NAME}'") from None

    t0 = meta_num("start_time_ns", int)
    if t0 is None or t0 > ns[0]:
        t0 = int(ns[0])
    frames = pd.DataFrame({"t": (ns - t0) / 1e9})
    frames["x"], frames["y"], frames["z"] = vals[:, 0], vals[:, 1], vals[:, 2]
    with_q = meta_rec.get("has_orientation", "true") != "false"
    if with_q:
        for j, c in enumerate(QUATERNION):
            frames[c] = vals[:, 3 + j]
    frames["valid"] = np.all(np.isfinite(vals[:, :3]), axis=1)
    episode_meta: dict[str, Any] = {}
    if "episode" in meta_rec:
        try:
            episode_meta = json.loads(meta_rec["episode"])
        except json.JSONDecodeError:
            raise BadInput("metadata 'episode' is not JSON", path,
                           f"metadata '{METADATA_NAME}'") from None
    return Track(
        frames=frames, source=str(path), fps=meta_num("fps", float),
        n_frames=meta_num("frame_count", int), start_time=t0 / 1e9, meta=episode_meta,
        info={"format": f"mcap-{kind}", "topic": topic, "start_time_ns": t0},
    )


def write_mcap(path: str | Path, frames: pd.DataFrame, fps: float, *, kind: str = "json",
               topic: str = DEFAULT_TOPIC, frame_id: str = "table", start_time_ns: int = 0,
               meta: dict[str, Any] | None = None) -> Path:
    """Write ``frames`` (t, x, y, z, [quaternion], valid) as one pose channel, atomically.

    ``kind`` ``"json"`` writes ``foxglove.PoseInFrame`` JSON messages, ``"ros2"`` writes
    ``geometry_msgs/msg/PoseStamped`` (CDR). Invalid frames get no message. Without a
    quaternion the identity orientation is written (and the metadata says so, so reading
    it back gives no orientation columns).
    """
    from mcap.writer import Writer

    if kind not in ("json", "ros2"):
        raise ValueError("kind must be 'json' or 'ros2'")
    n = len(frames)
    valid = frames["valid"].to_numpy(dtype=bool) if "valid" in frames else np.ones(n, bool)
    t_ns = start_time_ns + np.rint(frames["t"].to_numpy(dtype=float) * 1e9).astype(np.int64)
    pos = frames[["x", "y", "z"]].to_numpy(dtype=float)
    has_q = all(c in frames for c in QUATERNION)
    q = frames[list(QUATERNION)].to_numpy(dtype=float) if has_q else np.tile([0, 0, 0, 1.0],
                                                                             (n, 1))
    metadata = {
        "fps": repr(float(fps)), "frame_count": str(n), "start_time_ns": str(int(start_time_ns)),
        "has_orientation": "true" if has_q else "false",
        "episode": json.dumps(meta or {}, default=str),
    }
    with atomic_path(path) as tmp, tmp.open("wb") as f:
        if kind == "json":
            w = Writer(f)
            w.start(profile="", library="blindsearch")
            sid = w.register_schema(FOXGLOVE_POSE, "jsonschema",
                                    json.dumps(FOXGLOVE_POSE_SCHEMA).encode())
            cid = w.register_channel(topic, "json", sid)
            for i in np.flatnonzero(valid):
                sec, nsec = divmod(int(t_ns[i]), 1_000_000_000)
                msg = {"timestamp": {"sec": sec, "nsec": nsec}, "frame_id": frame_id,
                       "pose": {"position": dict(zip("xyz", pos[i].tolist(), strict=True)),
                                "orientation": dict(zip("xyzw", q[i].tolist(), strict=True))}}
                w.add_message(cid, log_time=int(t_ns[i]), publish_time=int(t_ns[i]),
                              data=json.dumps(msg).encode(), sequence=int(i))
            w.add_metadata(METADATA_NAME, metadata)
            w.finish()
        else:
            from mcap_ros2.writer import Writer as Ros2Writer

            w2 = Ros2Writer(f)
            schema = w2.register_msgdef(ROS2_POSE, POSE_STAMPED_MSGDEF)
            for i in np.flatnonzero(valid):
                sec, nsec = divmod(int(t_ns[i]), 1_000_000_000)
                msg = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
                       "pose": {"position": dict(zip("xyz", pos[i].tolist(), strict=True)),
                                "orientation": dict(zip("xyzw", q[i].tolist(), strict=True))}}
                w2.write_message(topic, schema, msg, log_time=int(t_ns[i]),
                                 publish_time=int(t_ns[i]), sequence=int(i))
            w2.add_metadata(METADATA_NAME, metadata)
            w2.finish()
    return Path(path)
