"""MCAP reader: files written by the mcap library itself (JSON foxglove.PoseInFrame and ROS 2
geometry_msgs/msg/PoseStamped via mcap-ros2-support), and dataset -> MCAP -> dataset."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.writer import Writer
from mcap_ros2.writer import Writer as Ros2Writer

from blindsearch.errors import BadInput
from blindsearch.ingest import EpisodeRecord, read_dataset, write_dataset
from blindsearch.ingest.export import export_dataset
from blindsearch.ingest.files import ingest_files
from blindsearch.ingest.mcap_io import read_mcap
from blindsearch.scene import Scene

T0_NS = 1_765_600_000_123_456_789  # an epoch stamp: exercises 64-bit ns arithmetic
DT_NS = 10_000_000  # 100 Hz
N = 25
DROPPED = {7}  # no message for this frame

# Our own copy of the message definition (what `ros2 bag record` embeds), so the test does
# not borrow the module's.
POSE_STAMPED = """std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""


def pose(i: int) -> tuple[list[float], list[float]]:
    p = [0.01 * i - 0.1, 0.2 - 0.003 * i, 0.05 + 0.001 * i]
    h = 0.05 * i
    return p, [0.0, 0.0, math.sin(h), math.cos(h)]


def write_json_mcap(path: Path, topics=("/hand/pose",), extra_channel=True, nan_at=()):
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema",
                                json.dumps({"type": "object"}).encode())
        cids = [w.register_channel(t, "json", sid) for t in topics]
        if extra_channel:
            lid = w.register_schema("foxglove.Log", "jsonschema", b"{}")
            log = w.register_channel("/log", "json", lid)
            w.add_message(log, log_time=T0_NS, publish_time=T0_NS, data=b'{"message": "hi"}')
        for i in range(N):
            if i in DROPPED:
                continue
            ns = T0_NS + i * DT_NS
            p, q = pose(i)
            if i in nan_at:
                p = [None, None, None]
            msg = {"timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9}, "frame_id": "mocap",
                   "pose": {"position": dict(zip("xyz", p, strict=True)),
                            "orientation": dict(zip("xyzw", q, strict=True))}}
            for k, cid in enumerate(cids):
                # log time a little later than the stamp: the reader must use the stamp
                w.add_message(cid, log_time=ns + 3_000_000 + k, publish_time=ns,
                              data=json.dumps(msg).encode())
        w.finish()
    return path


def write_ros2_mcap(path: Path, nan_at=()):
    with path.open("wb") as f:
        w = Ros2Writer(f)
        schema = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        for i in range(N):
            if i in DROPPED:
                continue
            ns = T0_NS + i * DT_NS
            p, q = pose(i)
            if i in nan_at:
                p = [math.nan] * 3
            msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                              "frame_id": "mocap"},
                   "pose": {"position": dict(zip("xyz", p, strict=True)),
                            "orientation": dict(zip("xyzw", q, strict=True))}}
            w.write_message("/pose", schema, msg, log_time=ns + 2_000_000, publish_time=ns)
        w.finish()
    return path


def check_track(tr, nan_at=()):
    kept = [i for i in range(N) if i not in DROPPED]
    f = tr.frames
    assert len(f) == len(kept)
    np.testing.assert_array_equal(np.rint(f["t"].to_numpy() * 1e9).astype(np.int64),
                                  np.asarray(kept) * DT_NS)
    assert tr.start_time == pytest.approx(T0_NS / 1e9, abs=1e-6)
    for row, i in zip(f.itertuples(), kept, strict=True):
        p, q = pose(i)
        if i in nan_at:
            assert not row.valid and math.isnan(row.x)
            continue
        assert row.valid
        assert (row.x, row.y, row.z) == tuple(p)
        np.testing.assert_allclose([row.qx, row.qy, row.qz, row.qw], q, atol=0)


def test_json_pose_in_frame(tmp_path):
    p = write_json_mcap(tmp_path / "a.mcap", nan_at={3})
    tr = read_mcap(p)  # the only pose topic; /log is not one
    assert tr.info["topic"] == "/hand/pose" and tr.info["format"] == "mcap-json"
    check_track(tr, nan_at={3})


def test_ros2_pose_stamped(tmp_path):
    p = write_ros2_mcap(tmp_path / "r.mcap", nan_at={10})
    tr = read_mcap(p, topic="/pose")
    assert tr.info["format"] == "mcap-ros2"
    check_track(tr, nan_at={10})


def test_dropped_message_is_a_gap(tmp_path):
    p = write_ros2_mcap(tmp_path / "r.mcap")
    scene = Scene.default()
    for max_gap, valid7 in ((0.0, False), (0.1, True)):
        out = ingest_files([p], tmp_path / f"ds{max_gap}", scene=scene, max_gap=max_gap)
        ep = read_dataset(out).episode(0)
        assert read_dataset(out).fps == 100.0
        assert len(ep) == N and bool(ep["valid"].iloc[7]) is valid7
        if valid7:  # linear in time, so the fill is exact
            np.testing.assert_allclose(ep[["x", "y", "z"]].iloc[7], pose(7)[0], atol=1e-12)
            assert bool(ep["interpolated"].iloc[7])


def test_topic_choice(tmp_path):
    p = write_json_mcap(tmp_path / "two.mcap", topics=("/left/pose", "/right/pose"))
    with pytest.raises(BadInput, match=r"2 pose topics \(/left/pose, /right/pose\).*--topic"):
        read_mcap(p)
    check_track(read_mcap(p, topic="/right/pose"))
    with pytest.raises(BadInput) as e:
        read_mcap(p, topic="/nope")
    assert "topic '/nope'" in str(e.value) and "unknown topic" in str(e.value)
    with pytest.raises(BadInput, match="foxglove.Log"):
        read_mcap(p, topic="/log")


def test_malformed_mcap(tmp_path):
    good = write_json_mcap(tmp_path / "a.mcap").read_bytes()
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(good[: len(good) // 2])
    with pytest.raises(BadInput, match="truncated"):
        read_mcap(bad)
    bad.write_bytes(b"")
    with pytest.raises(BadInput, match="empty file"):
        read_mcap(bad)
    bad.write_bytes(b"not an mcap file at all, just text" * 10)
    with pytest.raises(BadInput, match=str(bad)):
        read_mcap(bad)


def _dataset(path: Path, quat: bool) -> Path:
    rng = np.random.default_rng(3)
    eps = []
    for e in range(3):
        n = 40 + 7 * e
        f = pd.DataFrame({"t": np.arange(n) / 50.0})
        for c in "xyz":
            f[c] = rng.uniform(-0.3, 0.3, n)
        if quat:
            q = rng.normal(size=(n, 4))
            q /= np.linalg.norm(q, axis=1, keepdims=True)
            for j, c in enumerate(("qx", "qy", "qz", "qw")):
                f[c] = q[:, j]
        valid = rng.uniform(size=n) > 0.2
        valid[0] = valid[-1] = False  # invalid at both ends: must survive the trip
        f["valid"] = valid
        f.loc[~valid, ["x", "y", "z"]] = np.nan
        eps.append(EpisodeRecord(f, {"subject": f"s{e % 2}", "trial": e + 1,
                                     "start_region": "front", "start_time": 12.5 * e}))
    return write_dataset(path, eps, fps=50.0, scene=Scene.default())


@pytest.mark.parametrize("fmt", ["mcap", "mcap-ros2"])
@pytest.mark.parametrize("quat", [True, False])
def test_dataset_mcap_round_trip(tmp_path, fmt, quat):
    src = _dataset(tmp_path / "ds", quat)
    files = export_dataset(src, fmt, tmp_path / "out")
    assert [f.name for f in files] == [f"episode_{i:06d}.mcap" for i in range(3)]
    back = read_dataset(ingest_files(files, tmp_path / "back", max_gap=0.0))
    a = read_dataset(src)
    assert len(back) == len(a) and back.fps == a.fps
    for i in range(len(a)):
        ea, eb = a.episode(i), back.episode(i)
        assert len(ea) == len(eb)
        np.testing.assert_array_equal(ea["valid"], eb["valid"])
        v = ea["valid"].to_numpy()
        assert np.max(np.abs(ea[["x", "y", "z"]].to_numpy()[v]
                             - eb[["x", "y", "z"]].to_numpy()[v])) <= 1e-6
        assert np.max(np.abs(ea["t"] - eb["t"])) <= 1e-6
        assert ("qx" in eb) == quat
        ma, mb = a.meta(i), back.meta(i)
        for k in ("subject", "trial", "start_region", "start_time"):
            assert ma[k] == mb[k]
