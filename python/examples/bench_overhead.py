"""The cost of the Python binding: ``bendfield.run`` on numpy arrays against the command
line (``target/release/bendfield run``) on the same layer, medians of N runs each,
interleaved (CLI, Python, CLI, Python, ...) so that a change of load hits both alike.

    python bench_overhead.py SKETCH.png MASK.png [--runs 3] [--stop-after STAGE]
        [--binary target/release/bendfield] [--json]

The Python time is the call ``bendfield.run(sketch, mask)``: arrays in, arrays (and the
output files, kept in memory) out. The command line's is the process's: start, PNG
decoding, the run and its files on disk. Both are measured as wall time and as CPU time
(user + system of all threads: ``os.times`` of this process around the call, of the
child for the command line), the latter robust to other load on the machine. The overhead
is (python - cli) / cli of the medians; normals of both are checked byte for byte.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import bendfield

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_sketches import read_png  # noqa: E402  (the zlib-only PNG reader)

REPO = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sketch", type=Path)
    ap.add_argument("mask", type=Path)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--stop-after", default=None)
    ap.add_argument("--binary", type=Path, default=REPO / "target" / "release" / "bendfield")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of text")
    a = ap.parse_args()
    if not a.binary.exists():
        print(f"{a.binary}: build it first (cargo build --release)", file=sys.stderr)
        return 2
    sketch, mask = read_png(a.sketch), read_png(a.mask)
    stage = [] if a.stop_after is None else ["--stop-after", a.stop_after]
    cli_s, py_s, cli_cpu, py_cpu = [], [], [], []
    with tempfile.TemporaryDirectory() as work:
        for k in range(a.runs):
            out = Path(work) / f"cli{k}"
            t, c = time.perf_counter(), os.times()
            subprocess.run(
                [str(a.binary), "--quiet", "run", "--sketch", str(a.sketch), "--mask", str(a.mask),
                 "--out", str(out), *stage],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            cli_s.append(time.perf_counter() - t)
            e = os.times()
            cli_cpu.append(e.children_user + e.children_system - c.children_user - c.children_system)
            t, c = time.perf_counter(), os.times()
            r = bendfield.run(sketch, mask, stop_after=a.stop_after)
            py_s.append(time.perf_counter() - t)
            e = os.times()
            py_cpu.append(e.user + e.system - c.user - c.system)
            name = "normals.npy" if r.normals is not None else "u.npy"
            same = np.load(out / name).tobytes() == (r.normals if r.normals is not None else r.u).tobytes()
            if not same:
                print(f"run {k}: {name} differs between Python and the command line", file=sys.stderr)
                return 1
            if not a.json:
                print(
                    f"run {k + 1}: wall cli {cli_s[-1]:.2f} s, python {py_s[-1]:.2f} s; "
                    f"cpu cli {cli_cpu[-1]:.2f} s, python {py_cpu[-1]:.2f} s ({name} identical)",
                    flush=True,
                )
    cli_m, py_m = statistics.median(cli_s), statistics.median(py_s)
    cli_c, py_c = statistics.median(cli_cpu), statistics.median(py_cpu)
    summary = {
        "sketch": str(a.sketch),
        "pixels": int((mask.reshape(mask.shape[0], mask.shape[1], -1).mean(axis=2) > 127).sum()),
        "size": [int(mask.shape[1]), int(mask.shape[0])],
        "stop_after": a.stop_after,
        "runs": a.runs,
        "cli_seconds": cli_s,
        "python_seconds": py_s,
        "cli_median": cli_m,
        "python_median": py_m,
        "overhead_percent": 100.0 * (py_m - cli_m) / cli_m,
        "cli_cpu_seconds": cli_cpu,
        "python_cpu_seconds": py_cpu,
        "cli_cpu_median": cli_c,
        "python_cpu_median": py_c,
        "cpu_overhead_percent": 100.0 * (py_c - cli_c) / cli_c,
    }
    if a.json:
        print(json.dumps(summary))
    else:
        print(
            f"medians of {a.runs}: wall cli {cli_m:.2f} s, python {py_m:.2f} s, "
            f"overhead {summary['overhead_percent']:+.2f}%; cpu cli {cli_c:.2f} s, "
            f"python {py_c:.2f} s, overhead {summary['cpu_overhead_percent']:+.2f}%"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
