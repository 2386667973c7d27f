"""Trace one streamline of a bendfield run in numpy, following the exported transitions.

    python3 examples/trace_streamline.py OUT X Y [FAMILY]

OUT is a `bendfield run` output folder, (X, Y) an image point (x = column, y = row, rows
down) and FAMILY 0 (u) or 1 (v). Prints how often the line crossed the cut and its
largest turn per step: a line that follows the transitions turns smoothly across the cut,
one that ignores them (pass --ignore-transitions) turns by about 90 degrees there.
Needs numpy only. See docs/outputs.md.
"""
import sys
import numpy as np


def load(out):
    u = np.load(f"{out}/u.npy")            # (H, W, 2), x right, y up, NaN outside
    v = np.load(f"{out}/v.npy")
    T = np.load(f"{out}/transitions.npy")  # (H, W, 2) int8: right edge, upper edge; -1 none
    return u, v, T


def direction(u, v, r, c, k):
    """w_k at pixel (r, c) with w0 = u, w1 = v, w2 = -u, w3 = -v, as a unit (dx, dy) in
    image axes (y down)."""
    w = (u, v)[k % 2][r, c] * (1 - 2 * (k // 2))
    return np.array([w[0], -w[1]]) / np.linalg.norm(w)


def next_label(T, r, c, rr, cc, k):
    """The label of the same line family after a move from pixel (r, c) to its
    4-neighbour (rr, cc). For an edge i -> j with transition t, w_k(i) ~ w_{k-t}(j);
    `None` where no edge joins the two pixels (a discontinuity, the mask border)."""
    if (rr, cc) == (r, c + 1):
        t, sign = T[r, c, 0], -1
    elif (rr, cc) == (r, c - 1):
        t, sign = T[r, c - 1, 0], 1
    elif (rr, cc) == (r - 1, c):
        t, sign = T[r, c, 1], -1
    else:
        t, sign = T[r + 1, c, 1], 1
    return None if t < 0 else (k + sign * int(t)) % 4


def trace(u, v, T, x, y, k, steps=4000, h=0.5, follow=True):
    """Euler steps of h pixels from (x, y) along family k; returns the points."""
    pts, r, c = [(x, y)], int(round(y)), int(round(x))
    for _ in range(steps):
        x, y = np.array([x, y]) + h * direction(u, v, r, c, k)
        rr, cc = int(round(y)), int(round(x))
        if not (0 <= rr < u.shape[0] and 0 <= cc < u.shape[1]):
            break
        if (rr, cc) != (r, c):
            # A diagonal move goes through the pixel of the column move.
            path = [(r, cc), (rr, cc)] if rr != r and cc != c else [(rr, cc)]
            for r2, c2 in path:
                k2 = next_label(T, r, c, r2, c2, k)
                if k2 is None:
                    return np.array(pts)
                k = k2 if follow else k
                r, c = r2, c2
        pts.append((x, y))
    return np.array(pts)


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    follow = "--ignore-transitions" not in sys.argv
    out, x, y = args[0], float(args[1]), float(args[2])
    family = int(args[3]) if len(args) > 3 else 0
    u, v, T = load(out)
    p = trace(u, v, T, x, y, family, follow=follow)
    seg = np.diff(p, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    turn = np.degrees(np.arccos(np.clip(np.sum(seg[1:] * seg[:-1], 1), -1, 1)))
    crossed = 0
    for a, b in zip(p[:-1], p[1:]):
        (ra, ca), (rb, cb) = (int(round(a[1])), int(round(a[0]))), (int(round(b[1])), int(round(b[0])))
        if ra == rb and abs(ca - cb) == 1 and T[ra, min(ca, cb), 0] > 0:
            crossed += 1
        if ca == cb and abs(ra - rb) == 1 and T[max(ra, rb), ca, 1] > 0:
            crossed += 1
    print(f"{len(p)} points, crossed the cut {crossed} times, "
          f"largest turn per step {turn.max() if len(turn) else 0:.1f} deg")


if __name__ == "__main__":
    main()
