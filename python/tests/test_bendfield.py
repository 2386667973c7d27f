"""The Python package: bad input refused with the command line's messages, normals equal
to the command line's normals.npy, and batch. Scenes are drawn here in numpy (no data
files); PNGs for the command line are written with a minimal encoder (zlib only)."""

import json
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
    # The record lists the files the run keeps for Result.save (none is on disk).
    assert sorted(r.record["outputs"]) == sorted(f for f in r.files if "/" not in f)
    assert "normal_map.png" in r.files and "run.json" in r.files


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


# ---- The term DSL (energy specs) from Python. ----

EXPR_H = "u_j.x - u.x; u_j.y - u.y; v_j.x - v.x; v_j.y - v.y"


def spec_dict(residuals=EXPR_H):
    """cross_field and bend2d of bendfield.toml, with E_bend2D replaced by an expr term."""
    return {
        "name": "expr_h",
        "stage": [
            {
                "name": "cross_field",
                "variables": ["alpha", "beta"],
                "solver": {"kind": "greedy_miq", "linear": "cholesky"},
                "term": [
                    {"kind": "cross_smooth", "weight": 1.0},
                    {"kind": "angle_strokes", "weight": 1.0},
                    {"kind": "beta", "weight": 1e-6},
                ],
            },
            {
                "name": "bend2d",
                "variables": ["u", "v"],
                "solver": {"kind": "gauss_newton", "iterations": 10, "plateau": 1e-4, "linear": "cholesky"},
                "term": [
                    {"kind": "vector_strokes", "weight": "preset"},
                    {"name": "my_h", "kind": "expr", "weight": 0.1,
                     "params": {"stencil": "edge", "residuals": residuals}},
                ],
            },
        ],
    }


def test_spec_reads_builtin_and_toml_text():
    s = bendfield.Spec.builtin("harmonic")
    assert s.name == "harmonic"
    assert s.stages == ["cross_field", "bend2d", "bend3d", "height", "param"]
    terms = {t["name"]: t for t in s.terms("bend2d")}
    assert terms["bend2d"]["weight"] == 0.0
    assert terms["vector_strokes"]["weight"] == "preset"
    assert terms["cross_harmonic"]["kind"] == "cross_harmonic"
    again = bendfield.Spec.from_toml(s.to_toml())
    assert again.stages == s.stages and again.terms("bend3d") == s.terms("bend3d")
    with pytest.raises(ValueError, match="no built-in spec"):
        bendfield.Spec.builtin("nope")
    with pytest.raises(ValueError, match="stage 'bend9'"):
        s.terms("bend9")


def test_spec_errors_are_the_command_lines():
    with pytest.raises(ValueError, match=r"^<python> line 1, column"):
        bendfield.Spec.from_toml("name = \n")
    bad = spec_dict("u.x + nope")
    with pytest.raises(ValueError, match="nope"):
        bendfield.Spec.from_dict(bad)
    with pytest.raises(ValueError, match="None"):
        bendfield.Spec.from_dict({"name": None, "stage": []})


def test_dict_spec_with_an_expr_term_runs_and_reports_energies():
    sketch, mask = scene()
    spec = bendfield.Spec.from_dict(spec_dict())
    assert spec.stages == ["cross_field", "bend2d"]
    assert [t["name"] for t in spec.terms("bend2d")] == ["vector_strokes", "my_h"]
    r = bendfield.run(sketch, mask, energy=spec)
    e = r.energies("bend2d")
    assert set(e) == {"vector_strokes", "my_h"}
    before, after = e["my_h"]
    assert np.isfinite(before) and np.isfinite(after)
    total_before = sum(b for b, _ in e.values())
    total_after = sum(a for _, a in e.values())
    assert total_after <= total_before
    assert r.energies(1) == e
    assert r.record["inputs"]["energy"] == "<dict>"
    # The same spec as a dict, as TOML text, and as a Spec: the same run.
    r2 = bendfield.run(sketch, mask, energy=spec.to_toml())
    r3 = bendfield.run(sketch, mask, energy=spec_dict())
    np.testing.assert_array_equal(r.u, r2.u)
    np.testing.assert_array_equal(r.u, r3.u)
    with pytest.raises(ValueError, match="stage 'bend3d'"):
        r.energies("bend3d")


def test_expr_term_equals_the_builtin_harmonic_term():
    """E_h written as an expr term gives the built-in cross_harmonic's energies."""
    sketch, mask = scene()
    d = spec_dict()
    r_expr = bendfield.run(sketch, mask, energy=d)
    d["stage"][1]["term"][1] = {"name": "my_h", "kind": "cross_harmonic", "weight": 0.1}
    r_builtin = bendfield.run(sketch, mask, energy=d)
    for (b1, a1), (b2, a2) in zip(r_expr.energies("bend2d").values(), r_builtin.energies("bend2d").values()):
        assert b1 == pytest.approx(b2, rel=1e-9, abs=1e-12)
        assert a1 == pytest.approx(a2, rel=1e-6, abs=1e-9)


# ---- Progress callback. ----


def test_progress_reports_stages_and_iterations():
    sketch, mask = scene()
    events = []
    r = bendfield.run(sketch, mask, stop_after="bend3d", progress=lambda *e: events.append(e))
    for stage, event, it, seconds in events:
        assert isinstance(stage, str) and event in ("start", "iter", "done")
        assert (it is None) == (event != "iter")
        assert seconds >= 0
    starts = [s for s, e, _, _ in events if e == "start"]
    dones = [s for s, e, _, _ in events if e == "done"]
    assert starts == dones
    assert {"cross_field", "bend2d", "bend3d"} <= set(starts)
    iters = [(s, i) for s, e, i, _ in events if e == "iter"]
    assert {s for s, _ in iters} >= {"bend2d", "bend3d"}
    bend2d = [i for s, i in iters if s == "bend2d"]
    assert bend2d == sorted(bend2d)
    # The same result as without a callback.
    plain = bendfield.run(sketch, mask, stop_after="bend3d")
    np.testing.assert_array_equal(r.normals, plain.normals)


def test_progress_exception_is_raised_after_the_run():
    sketch, mask = scene()
    calls = []

    def boom(*e):
        calls.append(e)
        raise KeyError("stop")

    with pytest.raises(KeyError, match="stop"):
        bendfield.run(sketch, mask, stop_after="bend2d", progress=boom)
    assert len(calls) == 1
    # The next run is quiet and unaffected.
    r = bendfield.run(sketch, mask, stop_after="bend2d")
    assert r.u.shape == (H, W, 2)


# ---- Result.save: the command line's files, byte for byte. ----


def folder_files(d):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def test_save_writes_the_command_lines_bytes(tmp_path):
    sketch, mask = scene()
    (tmp_path / "s.png").write_bytes(png_bytes(sketch))
    (tmp_path / "m.png").write_bytes(png_bytes(mask))
    cli = bendfield.run_files(tmp_path / "cli", sketch=tmp_path / "s.png", mask=tmp_path / "m.png")
    r = bendfield.run(sketch, mask)
    saved = r.save(tmp_path / "py")
    # The same folder: every file, pictures and surface.obj included, byte for byte; only
    # run.json differs (timings, and the command line's input digests and replay section).
    assert folder_files(saved) == folder_files(cli)
    assert "hatching.png" in r.files and "surface.obj" in r.files and "convergence.svg" in r.files
    for name in folder_files(cli):
        if name != "run.json":
            assert (saved / name).read_bytes() == (cli / name).read_bytes(), name
    record = json.loads((saved / "run.json").read_text())
    assert record["command"] == "python run"
    assert record["outputs"] == json.loads((cli / "run.json").read_text())["outputs"]
    # A run stopped early saves only what it has.
    early = bendfield.run(sketch, mask, stop_after="bend2d").save(tmp_path / "early")
    assert not (early / "depth.npy").exists()
    assert (early / "u.npy").read_bytes() == (cli / "u.npy").read_bytes()
    # A Result built by hand writes its arrays.
    hand = bendfield.Result(u=r.u, v=r.v, transitions=r.transitions, normals=None, field3d=None,
                            depth=None, st=None)
    assert (hand.save(tmp_path / "hand") / "u.npy").read_bytes() == (cli / "u.npy").read_bytes()


# ---- Layers: the composite and each layer, as `bendfield run --layers`. ----


def two_layers():
    """The scene's sketch split in two layers: the left and the right part of the mask."""
    sketch, mask = scene()
    left = mask.copy()
    left[:, W // 2:] = 0
    right = mask.copy()
    right[:, : W // 2 - 4] = 0  # overlaps the left layer by 4 columns: the right is in front
    return [(sketch, left), (sketch, right)]


def test_layers_equal_the_command_lines_layered_run(tmp_path):
    layers = two_layers()
    folder = tmp_path / "layers"
    folder.mkdir()
    for k, (s, m) in enumerate(layers, 1):
        (folder / f"l{k}.png").write_bytes(png_bytes(s))
        (folder / f"l{k}_mask.png").write_bytes(png_bytes(m))
    hint = {"hints": [{"pixel": [12, 24], "lean": [-1.0, 0.0]}]}
    (tmp_path / "hints.json").write_text(json.dumps(hint))
    cli = bendfield.run_files(tmp_path / "cli", layers=folder, hints=tmp_path / "hints.json")
    r = bendfield.run(layers=[{"sketch": s, "mask": m} for s, m in layers], hints=hint)
    assert len(r.layers) == 2 and r.depth is None and r.st is None
    for name in ("u", "v", "normals", "field3d", "transitions"):
        assert getattr(r, name).tobytes() == np.load(cli / f"{name}.npy").tobytes(), name
    for k, layer in enumerate(r.layers, 1):
        assert layer.depth is not None
        for name in ("u", "normals", "depth", "st"):
            cli_layer = np.load(cli / f"layer_{k}" / f"{name}.npy")
            assert getattr(layer, name).tobytes() == cli_layer.tobytes(), (k, name)
    saved = r.save(tmp_path / "py")
    assert folder_files(saved) == folder_files(cli)
    for name in folder_files(cli):
        if not name.endswith("run.json"):
            assert (saved / name).read_bytes() == (cli / name).read_bytes(), name
    # Pairs as tuples give the same composite.
    assert bendfield.run(layers=layers, hints=hint, stop_after="bend2d").u.tobytes() == r.u.tobytes()


def test_layers_bad_input():
    sketch, mask = scene()
    with pytest.raises(ValueError, match="either sketch and mask or layers"):
        bendfield.run(sketch, mask, layers=two_layers())
    with pytest.raises(ValueError, match="sketch and mask are required"):
        bendfield.run(sketch)
    with pytest.raises(ValueError, match="no layers given"):
        bendfield.run(layers=[])
    with pytest.raises(ValueError, match=r"layers\[2\]: no 'mask' array"):
        bendfield.run(layers=[{"sketch": sketch, "mask": mask}, {"sketch": sketch}])
    with pytest.raises(ValueError, match=r"layers\[2\].mask: expected a uint8 or float32"):
        bendfield.run(layers=[(sketch, mask), (sketch, mask.astype(np.int32))])
    with pytest.raises(ValueError, match="layer 2 is 32x48 but layer 1 is 64x48"):
        bendfield.run(layers=[(sketch, mask), (sketch[:, :32], mask[:, :32])])
    with pytest.raises(ValueError, match="theta applies to a single layer"):
        bendfield.run(layers=two_layers(), theta=np.zeros((H, W), np.float32))
    with pytest.raises(ValueError, match="outside the mask"):
        bendfield.run(layers=two_layers(), hints=[{"pixel": [0, 0], "lean": [1.0, 0.0]}])
