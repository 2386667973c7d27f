"""The Python package: bad input refused with the command line's messages, normals equal
to the command line's normals.npy, and batch. Scenes are drawn here in numpy (no data
files); PNGs for the command line are written with a minimal encoder (zlib only)."""

import struct
import zlib

import numpy as np
import pytest

import bendfield

H, W = 48, 64


def png_bytes(a: np.ndarray) -> bytes:
    """An 8-bit gray or RGB PNG of `a` (uint8, (H, W) or (H, W, 3))."""
    color = 0 if a.ndim == 2 else 2
    raw = b"".join(b"\x00" + row.tobytes() for row in a)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    head = struct.pack(">IIBBBBB", a.shape[1], a.shape[0], 8, color, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", head) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def scene():
    """Gray curvature strokes on white over an elliptic mask."""
    yy, xx = np.mgrid[0:H, 0:W]
    inside = ((xx - W / 2) / (W * 0.42)) ** 2 + ((yy - H / 2) / (H * 0.42)) ** 2 < 1
    mask = np.where(inside, 255, 0).astype(np.uint8)
    sketch = np.full((H, W), 255, np.uint8)
    for k in range(-2, 3):
        y = (H / 2 + k * 7 + 3 * np.sin(xx / 9.0)).round()
        sketch[(np.abs(yy - y) < 1) & inside] = 60
    for k in (-1, 1):
        x = (W / 2 + k * 12 + 2 * np.cos(yy / 7.0)).round()
        sketch[(np.abs(xx - x) < 1) & inside] = 60
    return sketch, mask


def test_run_returns_the_documented_arrays():
    sketch, mask = scene()
    r = bendfield.run(sketch, mask, stop_after="bend3d")
    assert r.u.shape == (H, W, 2) and r.u.dtype == np.float32
    assert r.v.shape == (H, W, 2)
    assert r.transitions.shape == (H, W, 2) and r.transitions.dtype == np.int8
    assert r.normals.shape == (H, W, 3)
    assert r.field3d.shape == (H, W, 6)
    assert np.isnan(r.normals[0, 0]).all()
    inside = mask > 127
    assert np.isfinite(r.normals[inside]).all()
    assert r.record["masked_pixels"] == int(inside.sum())
    assert r.record["outputs"] == []


def test_normals_match_the_command_line(tmp_path):
    sketch, mask = scene()
    (tmp_path / "s.png").write_bytes(png_bytes(sketch))
    (tmp_path / "m.png").write_bytes(png_bytes(mask))
    out = bendfield.run_files(tmp_path / "out", sketch=tmp_path / "s.png", mask=tmp_path / "m.png")
    r = bendfield.run(sketch, mask)
    for name in ("normals", "u", "v", "field3d", "transitions", "depth", "st"):
        cli = np.load(out / f"{name}.npy")
        mine = getattr(r, name)
        assert cli.dtype == mine.dtype and cli.shape == mine.shape, name
        assert cli.tobytes() == mine.tobytes(), name
    # RGB input, float32 input: the same normals.
    rgb = np.repeat(sketch[:, :, None], 3, axis=2)
    assert bendfield.run(rgb, mask).normals.tobytes() == r.normals.tobytes()
    f = bendfield.run(sketch.astype(np.float32) / 255, mask.astype(np.float32) / 255)
    assert f.normals.tobytes() == r.normals.tobytes()


def test_wrong_dtype():
    sketch, mask = scene()
    with pytest.raises(ValueError, match="sketch: expected a uint8 or float32 numpy array, found <i8|int64"):
        bendfield.run(sketch.astype(np.int64), mask)


def test_shape_mismatch():
    sketch, mask = scene()
    with pytest.raises(ValueError, match=r"sketch is 64x48 but the mask is 32x48"):
        bendfield.run(sketch, mask[:, :32].copy())
    with pytest.raises(ValueError, match=r"expected an \(H, W\) gray or \(H, W, 3\) RGB array"):
        bendfield.run(sketch[:, :, None].repeat(4, axis=2), mask)


def test_theta_without_any_finite_angle_and_with_infinity():
    sketch, mask = scene()
    nan = np.full((H, W), np.nan, np.float32)
    with pytest.raises(ValueError, match="theta: no finite angle inside the mask"):
        bendfield.run(sketch, mask, theta=nan)
    bad = np.zeros((H, W), np.float32)
    bad[3, 5] = np.inf
    with pytest.raises(ValueError, match=r"theta: infinite angle at pixel \[5, 3\]; use NaN for no constraint"):
        bendfield.run(sketch, mask, theta=bad)
    with pytest.raises(ValueError, match=r"theta: shape \[48, 63\], expected \[48, 64\]"):
        bendfield.run(sketch, mask, theta=np.zeros((H, W - 1), np.float32))


def test_a_hint_outside_the_mask():
    sketch, mask = scene()
    with pytest.raises(ValueError, match=r"hints: hint 0: pixel \[0, 0\] is outside the mask"):
        bendfield.run(sketch, mask, hints=[{"pixel": [0, 0], "lean": [1, 0]}])
    with pytest.raises(ValueError, match=r"hints: hint 0: pixel \[99, 0\] is outside the 64x48 image"):
        bendfield.run(sketch, mask, hints=[{"pixel": [99, 0], "lean": [1, 0]}])


def test_bad_options():
    sketch, mask = scene()
    with pytest.raises(ValueError, match="preset \"nope\": expected clean, default or sketchy"):
        bendfield.run(sketch, mask, preset="nope")
    with pytest.raises(ValueError, match="strokes.nope"):
        bendfield.run(sketch, mask, set={"strokes.nope": 1})
    with pytest.raises(ValueError, match="mask: mask is empty"):
        bendfield.run(sketch, np.zeros_like(mask))


def test_batch(tmp_path):
    sketch, mask = scene()
    inp = tmp_path / "in"
    inp.mkdir()
    (inp / "a.png").write_bytes(png_bytes(sketch))
    (inp / "a_mask.png").write_bytes(png_bytes(mask))
    (inp / "b.png").write_bytes(png_bytes(sketch))
    rows = None
    with pytest.raises(ValueError, match=r"batch: 1 of 2 drawings failed \(b\)"):
        bendfield.batch(inp, tmp_path / "out", jobs=2, stop_after="bend2d")
    (inp / "b_mask.png").write_bytes(png_bytes(mask))
    rows = bendfield.batch(inp, tmp_path / "out", resume=True, stop_after="bend2d")
    assert [(r["drawing"], r["status"]) for r in rows] == [("a", "skipped (resumed)"), ("b", "ok")]
