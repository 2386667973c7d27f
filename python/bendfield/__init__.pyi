from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

__version__: str

class Result:
    """One layer's result (float32 arrays, transitions int8; x right, y up, NaN outside)."""

    u: np.ndarray  # (H, W, 2) combed
    v: np.ndarray  # (H, W, 2) combed
    transitions: np.ndarray  # (H, W, 2) int8
    normals: Optional[np.ndarray]  # (H, W, 3)
    field3d: Optional[np.ndarray]  # (H, W, 6)
    depth: Optional[np.ndarray]  # (H, W)
    st: Optional[np.ndarray]  # (H, W, 2)
    singularities: List[Dict[str, Any]]
    record: Dict[str, Any]
    layers: List[Result]  # one per layer of a layered run; the arrays above: the composite
    @property
    def files(self) -> List[str]:
        """Names of the files save() writes (layer_K/... for layers)."""
    def save(self, directory: Union[str, Path]) -> Path:
        """The command line's whole output folder (arrays, pictures, surface.obj,
        convergence.svg, layer_K/), byte for byte its files; run.json is this record."""
    def energies(self, stage: Union[str, int]) -> Dict[str, Tuple[float, float]]:
        """{term name: (energy before, energy after)} of a stage of ``record["stages"]``
        (by name or index); ValueError for a stage the run lacks."""

class Spec:
    """An energy spec (the term DSL of energies/*.toml), checked as ``--energy`` checks it;
    bad specs raise ValueError with the command line's located message."""

    text: str  # the TOML text
    origin: str  # its name in messages and run.json
    def __init__(self, text: str, origin: str = "<python>") -> None: ...
    @classmethod
    def from_toml(cls, text: str, origin: str = "<python>") -> Spec: ...
    @classmethod
    def from_dict(cls, d: Mapping[str, Any], origin: str = "<dict>") -> Spec:
        """The TOML layout as a dict: ``stage`` a list, each stage's ``term`` a list;
        ``expr`` terms take ``params = {"residuals": ..., "stencil": ...}``."""
    @classmethod
    def from_file(cls, path: Union[str, Path]) -> Spec: ...
    @classmethod
    def builtin(cls, name: str = "bendfield") -> Spec: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def stages(self) -> List[str]: ...
    def stage(self, stage: str) -> Dict[str, Any]: ...
    def terms(self, stage: str) -> List[Dict[str, Any]]:
        """Dicts with name, kind, weight (a number or "preset") and params."""
    def to_toml(self) -> str: ...

_Energy = Union[None, str, Spec, Mapping[str, Any]]

_Set = Union[None, Mapping[str, Any], Sequence[str]]

_Pair = Union[Tuple[np.ndarray, np.ndarray], Mapping[str, np.ndarray]]

def run(
    sketch: Optional[np.ndarray] = None,
    mask: Optional[np.ndarray] = None,
    *,
    hints: Union[None, Sequence[Mapping[str, Any]], Mapping[str, Any]] = None,
    theta: Optional[np.ndarray] = None,
    preset: str = "default",
    energy: _Energy = None,  # Spec, dict, TOML text (with a line break), name or file
    set: _Set = None,
    stop_after: Optional[str] = None,
    layers: Optional[Sequence[_Pair]] = None,  # instead of sketch, mask: (sketch, mask) pairs
    # progress(stage, event, iteration, seconds): event "start", "iter" or "done"
    progress: Optional[Callable[[str, str, Optional[int], float], Any]] = None,
) -> Result: ...
def run_files(
    out: Union[str, Path],
    *,
    sketch: Union[None, str, Path] = None,
    mask: Union[None, str, Path] = None,
    layers: Union[None, str, Path] = None,
    hints: Union[None, str, Path] = None,
    preset: str = "default",
    energy: Optional[str] = None,
    set: _Set = None,
    stop_after: Optional[str] = None,
) -> Path: ...
def batch(
    input_dir: Union[str, Path],
    out: Union[str, Path],
    *,
    jobs: int = 1,
    resume: bool = False,
    preset: str = "default",
    energy: Optional[str] = None,
    set: _Set = None,
    stop_after: Optional[str] = None,
) -> List[Dict[str, str]]: ...
