"""bendfield from numpy: BendFields (Iarussi, Bommes, Bousseau, TOG 2015).

``run`` solves one sketch in memory (no files unless ``out`` is given to ``run_files``)
and returns a :class:`Result` of numpy arrays in the conventions of docs/outputs.md:
x right, y up, NaN outside the mask, u/v combed, transitions int8 (H, W, 2).
Errors are ``ValueError`` with the command line's one-line messages (the argument's name
in place of a file name). The GIL is released while the pipeline runs.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native

__version__ = _native.__version__
__all__ = ["run", "Result", "Spec", "batch", "run_files"]


class Spec:
    """An energy spec (the term DSL of ``energies/*.toml``, docs/spec_reference.md), read
    and checked as ``bendfield run --energy`` reads it; pass it as ``run(..., energy=spec)``.

    Build one with :meth:`from_toml` (the text of a spec file), :meth:`from_dict` (the same
    tables as a dict: ``{"name": ..., "stage": [{"name": "bend2d", "variables": [...],
    "solver": {"kind": ...}, "term": [{"kind": "expr", "weight": 0.1, "params": {...}}]}]}``,
    converted to TOML), :meth:`builtin` or :meth:`from_file`. A bad spec raises ValueError
    with the command line's message (its place in the TOML text included).
    """

    def __init__(self, text: str, origin: str = "<python>") -> None:
        self.text = str(text)
        self.origin = str(origin)
        self._info: Dict[str, Any] = json.loads(_native.spec_json(self.text, self.origin))

    @classmethod
    def from_toml(cls, text: str, origin: str = "<python>") -> "Spec":
        """A spec from TOML text; ``origin`` names it in messages and in run.json."""
        return cls(text, origin)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], origin: str = "<dict>") -> "Spec":
        """A spec from a dict of the TOML layout (``stage`` a list of stages, each with a
        ``term`` list); it is converted to TOML text (:attr:`text`) and read as such."""
        if not isinstance(d, Mapping):
            raise ValueError(f"spec: expected a dict, found {type(d).__name__}")
        return cls(_native.toml_of_json(json.dumps(d)), origin)

    @classmethod
    def from_file(cls, path: Union[str, Path]) -> "Spec":
        """A spec file (``energies/harmonic.toml``)."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as e:
            raise ValueError(f"{p}: cannot read the spec ({e.strerror})") from None
        return cls(text, str(p))

    @classmethod
    def builtin(cls, name: str = "bendfield") -> "Spec":
        """A built-in spec by name (bendfield, paper, harmonic, quadmesh, refine3d, integrable)."""
        text, origin = _native.builtin_spec(name)
        return cls(text, origin)

    @property
    def name(self) -> str:
        return self._info["name"]

    @property
    def description(self) -> str:
        return self._info["description"]

    @property
    def stages(self) -> List[str]:
        """The stage names in order (cross_field, bend2d, bend3d, ...)."""
        return [st["name"] for st in self._info["stages"]]

    def stage(self, stage: str) -> Dict[str, Any]:
        """One stage: name, variables, constraints, solver (kind and settings), terms."""
        for st in self._info["stages"]:
            if st["name"] == stage:
                return st
        raise ValueError(f"stage {stage!r}: the spec has {', '.join(self.stages)}")

    def terms(self, stage: str) -> List[Dict[str, Any]]:
        """The terms of ``stage``: dicts with name, kind, weight ("preset" or a number) and
        params."""
        return self.stage(stage)["terms"]

    def to_toml(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"Spec(name={self.name!r}, stages={self.stages!r})"


@dataclass
class Result:
    """One run's result. Arrays are float32 (transitions int8), shape (H, W, C);
    ``normals``/``field3d`` are None when the run stopped before the 3D lift, ``depth``/
    ``st`` when it stopped before the height / param stage (and always for the composite
    of a layered run, as the command line writes none there). ``layers``: one Result per
    layer of a layered run (empty otherwise); the arrays above are then the composite's,
    later layers in front."""

    u: np.ndarray
    v: np.ndarray
    transitions: np.ndarray
    normals: Optional[np.ndarray]
    field3d: Optional[np.ndarray]
    depth: Optional[np.ndarray]
    st: Optional[np.ndarray]
    singularities: List[Dict[str, Any]] = field(default_factory=list)
    record: Dict[str, Any] = field(default_factory=dict)
    layers: List["Result"] = field(default_factory=list)
    _files: Optional[Dict[str, bytes]] = field(default=None, repr=False, compare=False)

    @property
    def files(self) -> List[str]:
        """The names of the files :meth:`save` writes (``layer_K/...`` for layers)."""
        return sorted(self._files) if self._files is not None else []

    def save(self, directory: Union[str, Path]) -> Path:
        """Writes the command line's output folder: every file ``bendfield run --out``
        writes for the same inputs and options (the .npy arrays, singularities.json,
        hatching.png, cuts.png, orientation.png, normal_map.png, shading.png, texture.png,
        surface.obj and its material, convergence.svg, ``layer_K/`` for layers), made by
        the same writers during the run, so byte for byte the command line's. run.json is
        this run's record (command "python run"; no input digests of files, no replay
        arguments). Files are written one at a time, each atomically; ``directory`` is
        created if needed. A Result built by hand (no run behind it) writes its arrays
        and singularities.json only."""
        d = Path(directory)
        if self._files is not None:
            _native.save_files(str(d), list(self._files.items()))
            return d
        d.mkdir(parents=True, exist_ok=True)
        for name in ("u", "v", "transitions", "normals", "field3d", "depth", "st"):
            a = getattr(self, name)
            if a is not None:
                _native.save_npy(str(d / f"{name}.npy"), np.ascontiguousarray(a))
        (d / "singularities.json").write_text(json.dumps(self.singularities, indent=2) + "\n")
        (d / "run.json").write_text(json.dumps(self.record, indent=2) + "\n")
        return d

    def energies(self, stage: Union[str, int]) -> Dict[str, Tuple[float, float]]:
        """Per-term energies of a stage (its name, or its index in ``record["stages"]``):
        ``{term name: (energy before, energy after)}``, each weight * sum of squared
        residuals, as run.json's ``stages[k].energy_before`` / ``energy_after``."""
        stages = self.record.get("stages", [])
        if isinstance(stage, int):
            if not -len(stages) <= stage < len(stages):
                raise ValueError(f"stage {stage}: the run has {len(stages)} stages")
            st = stages[stage]
        else:
            found = [s for s in stages if s["name"] == stage]
            if not found:
                names = ", ".join(s["name"] for s in stages)
                raise ValueError(f"stage {stage!r}: the run has {names}")
            st = found[0]
        before = {t["name"]: t["energy"] for t in st["energy_before"]}
        after = {t["name"]: t["energy"] for t in st["energy_after"]}
        return {n: (before.get(n, float("nan")), after.get(n, float("nan"))) for n in {**before, **after}}


def _set_list(set: Union[None, Mapping[str, Any], Sequence[str]]) -> List[str]:
    if set is None:
        return []
    if isinstance(set, Mapping):
        return [f"{k}={v}" for k, v in set.items()]
    return [str(s) for s in set]


def _result(out: Dict[str, Any], files: Optional[Dict[str, bytes]]) -> Result:
    return Result(
        u=out["u"],
        v=out["v"],
        transitions=out["transitions"],
        normals=out.get("normals"),
        field3d=out.get("field3d"),
        depth=out.get("depth"),
        st=out.get("st"),
        singularities=json.loads(out["singularities_json"]),
        record=json.loads(out["record_json"]),
        _files=files,
    )


_Pair = Union[Tuple[np.ndarray, np.ndarray], Mapping[str, np.ndarray]]


def _layer_pairs(layers: Sequence[_Pair]) -> List[Tuple[np.ndarray, np.ndarray]]:
    if isinstance(layers, (str, Path)) or not isinstance(layers, Sequence):
        raise ValueError(
            "layers: expected a list of (sketch, mask) pairs or {'sketch', 'mask'} dicts"
            " (a folder of PNG layers runs through run_files(..., layers=DIR))"
        )
    pairs = []
    for k, layer in enumerate(layers):
        if isinstance(layer, Mapping):
            missing = [key for key in ("sketch", "mask") if key not in layer]
            if missing:
                raise ValueError(f"layers[{k + 1}]: no {missing[0]!r} array")
            pairs.append((layer["sketch"], layer["mask"]))
        elif isinstance(layer, Sequence) and len(layer) == 2:
            pairs.append((layer[0], layer[1]))
        else:
            raise ValueError(f"layers[{k + 1}]: expected a (sketch, mask) pair")
    return pairs


def run(
    sketch: Optional[np.ndarray] = None,
    mask: Optional[np.ndarray] = None,
    *,
    hints: Union[None, Sequence[Mapping[str, Any]], Mapping[str, Any]] = None,
    theta: Optional[np.ndarray] = None,
    preset: str = "default",
    energy: Union[None, str, "Spec", Mapping[str, Any]] = None,
    set: Union[None, Mapping[str, Any], Sequence[str]] = None,
    stop_after: Optional[str] = None,
    layers: Optional[Sequence[_Pair]] = None,
    progress: Optional[Callable[[str, str, Optional[int], float], Any]] = None,
) -> Result:
    """Runs the pipeline on a sketch and its mask, in memory.

    sketch, mask: uint8 or float32 arrays, (H, W) gray or (H, W, 3) RGB (mask: inside
    where the luminance is above one half). layers: instead of sketch and mask, the layers
    of one drawing (Sec. 8) as a list of (sketch, mask) pairs or ``{"sketch": ..., "mask":
    ...}`` dicts, later layers in front, each solved on its own and composited as
    ``bendfield run --layers`` does; the Result holds the composite and ``.layers``.
    hints: ``[{"pixel": [col, row], "lean": [dx, dy]}]`` (or the hints.json dict); with
    layers each hint goes to the layers whose mask holds it. theta: float32 (H, W) stroke
    angles (rad, NaN = none; one layer only). preset: clean, default or sketchy. energy: a
    :class:`Spec`, a dict (as :meth:`Spec.from_dict`), TOML text (a string with a line
    break), or a built-in spec name or TOML file. set: spec overrides,
    ``{"strokes.sigma_s": 3}`` or ``["strokes.sigma_s=3"]``. stop_after: cross_field,
    bend2d, bend3d, height or param.
    progress: called as ``progress(stage, event, iteration, seconds)`` while the pipeline
    runs, from the thread that called ``run``: event ``"start"`` and ``"done"`` of each
    stage (iteration None; a stage that fails has no ``"done"``) and ``"iter"`` for every
    iteration of the iterative solvers; seconds since the stage started. Stage keys are
    run.json's (strokes, cross_field, bend2d, lift, bend3d, ...). An exception raised by the
    callback stops further calls and is raised when the run ends. Runs with callbacks in
    several threads take turns (the library's progress sink is one for the process).

    Nothing is written to disk; the output files are kept in memory for
    :meth:`Result.save`.
    """
    pairs = None
    if layers is not None:
        if sketch is not None or mask is not None:
            raise ValueError("give either sketch and mask or layers, not both")
        pairs = _layer_pairs(layers)
    elif sketch is None or mask is None:
        raise ValueError("sketch and mask are required (or layers)")
    hints_json = None
    if hints is not None:
        doc = hints if isinstance(hints, Mapping) else {"hints": list(hints)}
        hints_json = json.dumps(doc)
    energy_text = None
    if isinstance(energy, Mapping):
        energy = Spec.from_dict(energy)
    elif isinstance(energy, str) and "\n" in energy:
        energy = Spec.from_toml(energy)
    if isinstance(energy, Spec):
        energy_text = (energy.origin, energy.text)
        energy = None
    out = _native.run(
        sketch,
        mask,
        layers=pairs,
        hints_json=hints_json,
        theta=theta,
        preset=preset,
        energy=None if energy is None else str(energy),
        energy_text=energy_text,
        set=_set_list(set),
        stop_after=stop_after,
        progress=progress,
    )
    result = _result(out, dict(out["files"]))
    result.layers = [_result(layer, None) for layer in out["layers"]]
    return result


def _common(preset: str, energy, set, stop_after) -> List[str]:
    args = ["--preset", preset]
    if energy is not None:
        args += ["--energy", str(energy)]
    for s in _set_list(set):
        args += ["--set", s]
    if stop_after is not None:
        args += ["--stop-after", stop_after]
    return args


def run_files(
    out: Union[str, Path],
    *,
    sketch: Union[None, str, Path] = None,
    mask: Union[None, str, Path] = None,
    layers: Union[None, str, Path] = None,
    hints: Union[None, str, Path] = None,
    preset: str = "default",
    energy: Optional[str] = None,
    set: Union[None, Mapping[str, Any], Sequence[str]] = None,
    stop_after: Optional[str] = None,
) -> Path:
    """``bendfield run`` on files, writing its whole output folder ``out``."""
    args = ["run", "--out", str(out)]
    if layers is not None:
        args += ["--layers", str(layers)]
    else:
        args += ["--sketch", str(sketch), "--mask", str(mask)]
    if hints is not None:
        args += ["--hints", str(hints)]
    _native.cli(args + _common(preset, energy, set, stop_after))
    return Path(out)


def batch(
    input_dir: Union[str, Path],
    out: Union[str, Path],
    *,
    jobs: int = 1,
    resume: bool = False,
    preset: str = "default",
    energy: Optional[str] = None,
    set: Union[None, Mapping[str, Any], Sequence[str]] = None,
    stop_after: Optional[str] = None,
) -> List[Dict[str, str]]:
    """``bendfield batch``: every drawing of ``input_dir`` into ``out/NAME/``. Returns the
    rows of ``out/summary.csv``; raises ValueError (after every drawing ran) when any
    drawing failed, or up front for a bad folder."""
    args = ["batch", str(input_dir), "--out", str(out), "--jobs", str(jobs)]
    if resume:
        args.append("--resume")
    _native.cli(args + _common(preset, energy, set, stop_after))
    with open(Path(out) / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))
