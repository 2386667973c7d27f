from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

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
    def save(self, directory: Union[str, Path]) -> Path: ...

_Set = Union[None, Mapping[str, Any], Sequence[str]]

def run(
    sketch: np.ndarray,
    mask: np.ndarray,
    *,
    hints: Union[None, Sequence[Mapping[str, Any]], Mapping[str, Any]] = None,
    theta: Optional[np.ndarray] = None,
    preset: str = "default",
    energy: Optional[str] = None,
    set: _Set = None,
    stop_after: Optional[str] = None,
    layers: None = None,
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
