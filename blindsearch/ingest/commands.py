"""CLI sub-commands of the ingest stage: ``ingest``, ``export``, ``info``."""

from __future__ import annotations

import argparse

DESCRIPTION_INGEST = """\
Read recordings (one episode per file) and write them as a blindsearch dataset.
Formats: OptiTrack Motive CSV exports (.csv starting with 'Format Version'), plain
(t, x, y, z) tables (.csv with a header row, .parquet), MCAP (.mcap) with a
foxglove.PoseInFrame (JSON) or geometry_msgs/msg/PoseStamped (ROS 2) channel, and C3D
(.c3d: a point, or a segment NAME = the centroid of the markers NAME:...).
Episode metadata: the options below, else a sidecar FILE.meta.json, else the file's own.
Nothing is written unless every file reads cleanly."""


def _ingest(args: argparse.Namespace) -> int:
    from blindsearch.ingest.files import ingest_files
    from blindsearch.ingest.info import format_summary, summarize

    out = ingest_files(args.files, args.out, scene=args.scene, transform=args.transform,
                       body=args.body, topic=args.topic, fps=args.fps, max_gap=args.max_gap,
                       up=args.up, subject=args.subject, trial=args.trial,
                       start_region=args.start_region)
    if not args.quiet:
        print(format_summary(summarize(out)))
    return 0


def _export(args: argparse.Namespace) -> int:
    from blindsearch.ingest.export import export_dataset

    files = export_dataset(args.dataset, args.format, args.out, up=args.up, topic=args.topic,
                           body=args.body)
    print(f"wrote {len(files)} {args.format} file(s) to {args.out}")
    return 0


def _info(args: argparse.Namespace) -> int:
    import json

    from blindsearch.ingest.info import format_summary, summarize

    s = summarize(args.dataset)
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``ingest``, ``export`` and ``info`` to the ``blindsearch`` command line."""
    p = sub.add_parser("ingest", help="recordings (Motive CSV, C3D, MCAP, CSV/Parquet) -> dataset",
                       description=DESCRIPTION_INGEST,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="FILE", help="recordings, one episode each")
    p.add_argument("--out", required=True, metavar="DATASET", help="dataset directory to write")
    p.add_argument("--scene", metavar="S", help="scene TOML (default: the original experiment)")
    p.add_argument("--transform", metavar="T",
                   help="calibration TOML: capture frame -> table frame (4x4 'matrix', or "
                        "'translation' + 'quaternion' x,y,z,w), applied after --up")
    p.add_argument("--body", metavar="NAME",
                   help="Motive rigid body or marker (default: the only rigid body); C3D "
                        "point, or segment NAME (the markers NAME:...; default: the only "
                        "point)")
    p.add_argument("--topic", metavar="TOPIC", help="MCAP pose topic (default: the only one)")
    p.add_argument("--fps", type=float, metavar="HZ",
                   help="dataset frame rate; recordings at another rate are resampled "
                        "(default: the recordings' own rate)")
    p.add_argument("--max-gap", type=float, default=0.1, metavar="S",
                   help="fill gaps (occlusions) up to this many seconds by linear "
                        "interpolation; longer ones stay invalid; 0 = fill none (default 0.1)")
    p.add_argument("--up", choices=("y", "z"),
                   help="up axis of the recordings (default: y for Motive CSV, which is "
                        "remapped to z-up; C3D: its POINT:Y_SCREEN; z for the others)")
    p.add_argument("--subject", help="subject of every episode")
    p.add_argument("--trial", type=int, help="trial number of the first file (then +1 each)")
    p.add_argument("--start-region", metavar="NAME",
                   help="start region of every episode (default: the one containing the "
                        "first valid position)")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print the summary")
    p.set_defaults(func=_ingest)

    p = sub.add_parser("export", help="dataset -> Motive CSV, C3D or MCAP files (one per "
                                      "episode)",
                       description="Write every episode of a dataset as a Motive CSV export, "
                                   "a C3D file or an MCAP file, so that every reader has a "
                                   "writer.")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--format", required=True, choices=("motive-csv", "c3d", "mcap", "mcap-ros2"),
                   help="motive-csv: Motive 1.23 CSV (Y-up); c3d: one point in mm (Z-up); "
                        "mcap: foxglove.PoseInFrame JSON; mcap-ros2: "
                        "geometry_msgs/msg/PoseStamped")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="motive-csv and c3d: up axis written (default y for Motive, "
                        "Motive's default; z for C3D)")
    p.add_argument("--topic", metavar="TOPIC", help="mcap: topic (default /hand/pose)")
    p.add_argument("--body", default="hand", metavar="NAME",
                   help="motive-csv and c3d: rigid body / marker / point name (default hand)")
    p.set_defaults(func=_export)

    p = sub.add_parser("info", help="summary of a dataset",
                       description="Episodes, frames, duration, invalid frames and gaps, "
                                   "counts per subject and start region; the reached rate "
                                   "and strategy counts when the dataset has them.")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_info)
