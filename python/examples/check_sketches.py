"""Runs layer l1 of each sketch of a folder (default /work/shared/sketches: NAME/layers/
l1.png and l1_mask.png) through ``bendfield.run`` and through the command line
(``cargo run --release -- run``), and compares normals.npy byte for byte: one line per
sketch.

    python check_sketches.py [SKETCHES_DIR] [--stop-after STAGE] [--work DIR]

The PNGs (8-bit gray or RGB, not interlaced) are decoded here with zlib alone.
"""

import argparse
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

import bendfield

REPO = Path(__file__).resolve().parents[2]


def read_png(path):
    """An 8-bit gray (H, W) or RGB (H, W, 3) non-interlaced PNG as uint8."""
    data = Path(path).read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos, idat, head = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        if kind == b"IHDR":
            head = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h, depth, color, _, _, interlace = head
    channels = {0: 1, 2: 3}.get(color)
    if depth != 8 or channels is None or interlace:
        raise ValueError(f"{path}: only 8-bit gray or RGB non-interlaced PNGs are read here")
    raw = zlib.decompress(idat)
    stride = w * channels
    out = np.zeros((h, stride), np.uint8)
    prev = np.zeros(stride, np.int32)
    for r in range(h):
        f = raw[r * (stride + 1)]
        line = np.frombuffer(raw, np.uint8, stride, r * (stride + 1) + 1).astype(np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 255
        else:
            cur = np.zeros(stride, np.int32)
            for i in range(stride):
                a = cur[i - channels] if i >= channels else 0
                b = prev[i]
                c = prev[i - channels] if i >= channels else 0
                if f == 1:
                    p = a
                elif f == 3:
                    p = (a + b) >> 1
                else:
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (line[i] + p) & 255
        out[r] = cur
        prev = cur
    return out.reshape(h, w) if channels == 1 else out.reshape(h, w, 3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sketches", nargs="?", default="/work/shared/sketches")
    ap.add_argument("--stop-after", default=None)
    ap.add_argument("--work", default=None)
    a = ap.parse_args()
    work = Path(a.work or tempfile.mkdtemp(prefix="check_sketches_"))
    failed = 0
    for d in sorted(p for p in Path(a.sketches).iterdir() if (p / "layers" / "l1.png").is_file()):
        sketch_png, mask_png = d / "layers" / "l1.png", d / "layers" / "l1_mask.png"
        t = time.time()
        r = bendfield.run(read_png(sketch_png), read_png(mask_png), stop_after=a.stop_after)
        t_py = time.time() - t
        py_dir = work / d.name / "python"
        r.save(py_dir)
        cli_dir = work / d.name / "cli"
        cmd = ["cargo", "run", "--release", "--quiet", "--", "--quiet", "run", "--sketch", str(sketch_png),
               "--mask", str(mask_png), "--out", str(cli_dir), "--force"]
        if a.stop_after:
            cmd += ["--stop-after", a.stop_after]
        t = time.time()
        subprocess.run(cmd, cwd=REPO, check=True)
        t_cli = time.time() - t
        ours = (py_dir / "normals.npy").read_bytes()
        theirs = (cli_dir / "normals.npy").read_bytes()
        same_bytes = ours == theirs
        same_values = np.array_equal(r.normals, np.load(cli_dir / "normals.npy"), equal_nan=True)
        failed += not same_bytes
        print(f"{d.name}: l1 {r.record['image_size'][0]}x{r.record['image_size'][1]}, "
              f"{r.record['masked_pixels']} masked px, normals.npy "
              f"{'identical' if same_bytes else 'DIFFERENT'} ({len(ours)} bytes; values "
              f"{'equal' if same_values else 'differ'}); python {t_py:.1f} s, cli {t_cli:.1f} s",
              flush=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
