"""Why blindsearch reads C3D with ``c3d`` (py-c3d) and not ``ezc3d``: damaged files.

A valid C3D file (two points, five frames, as ezc3d writes one) is damaged ``--cases``
times (every fourth case truncated at a random byte, the others with 1 to 8 random bytes
overwritten) and each library reads every case in a subprocess with a timeout. Counted:
read (no exception), error (an exception: what ``blindsearch.ingest.c3d_io`` turns into
a one-line error), hang (past the timeout) and crash (killed by a signal).

Usage (needs ``pip install ezc3d``, which blindsearch does not depend on)::

    python benchmarks/fuzz_c3d_readers.py [--cases 100] [--seed 1] [--timeout 8]
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import tempfile
from pathlib import Path

READERS = {
    "ezc3d": "import ezc3d, sys; ezc3d.c3d(sys.argv[1])['data']['points'].shape",
    "c3d": ("import c3d, sys, warnings\nwarnings.simplefilter('ignore')\n"
            "with open(sys.argv[1], 'rb') as f:\n"
            "    [p for _, p, _ in c3d.Reader(f).read_frames()]"),
}

SAMPLE = """
import ezc3d, numpy as np, sys
c = ezc3d.c3d()
c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
c["parameters"]["POINT"]["LABELS"]["value"] = ("hand", "S1:m2")
c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
pts = np.zeros((4, 2, 5)); pts[3] = 1; pts[0, 0] = np.arange(5) * 1.2345; pts[1:3, 0] = 2.0
c["data"]["points"] = pts
c.write(sys.argv[1])
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=8.0)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    sample = tmp / "sample.c3d"
    subprocess.run([sys.executable, "-c", SAMPLE, str(sample)], check=True)
    data = sample.read_bytes()
    rng = random.Random(args.seed)
    counts = {lib: {"read": 0, "error": 0, "hang": 0, "crash": 0} for lib in READERS}
    case = tmp / "case.c3d"
    for i in range(args.cases):
        b = bytearray(data)
        if i % 4 == 0:
            b = b[:rng.randrange(len(b))]
        else:
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        case.write_bytes(bytes(b))
        for lib, code in READERS.items():
            try:
                p = subprocess.run([sys.executable, "-c", code, str(case)],
                                   capture_output=True, timeout=args.timeout)
                kind = "read" if p.returncode == 0 else ("error" if p.returncode == 1
                                                         else "crash")
            except subprocess.TimeoutExpired:
                kind = "hang"
            counts[lib][kind] += 1
    print(json.dumps({"cases": args.cases, "seed": args.seed, **counts}))


if __name__ == "__main__":
    main()
