import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
_Path = Union[str, os.PathLike]
_Floats = npt.ArrayLike

class AokitError(Exception): ...

@dataclass
class Mesh:
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    uvs: Optional[np.ndarray] = ...

def load(path: _Path) -> Mesh: ...
def by_position(
    values: npt.ArrayLike, vertices: npt.ArrayLike, to_vertices: npt.ArrayLike
) -> npt.NDArray[Any]: ...
def bake(
    vertices: Any,
    faces: Optional[npt.ArrayLike] = ...,
    *,
    method: str = ...,
    samples: Optional[int] = ...,
    max_distance: Optional[float] = ...,
    normals: Optional[_Floats] = ...,
    seed: Optional[int] = ...,
    threads: Optional[int] = ...,
    preset: Optional[str] = ...,
    invert: bool = ...,
    environment: Optional[_Path] = ...,
    **params: Any,
) -> np.ndarray: ...
def bake_points(
    vertices: Any,
    faces: Optional[npt.ArrayLike],
    points: _Floats,
    point_normals: _Floats,
    *,
    method: str = ...,
    samples: Optional[int] = ...,
    max_distance: Optional[float] = ...,
    normals: Optional[_Floats] = ...,
    seed: Optional[int] = ...,
    threads: Optional[int] = ...,
    preset: Optional[str] = ...,
    invert: bool = ...,
    **params: Any,
) -> np.ndarray: ...
def bake_texture(
    vertices: Any,
    faces: Optional[npt.ArrayLike],
    uvs: Optional[_Floats],
    size: int,
    *,
    margin: int = ...,
    supersample: int = ...,
    denoise: bool = ...,
    method: str = ...,
    samples: Optional[int] = ...,
    max_distance: Optional[float] = ...,
    normals: Optional[_Floats] = ...,
    seed: Optional[int] = ...,
    threads: Optional[int] = ...,
    preset: Optional[str] = ...,
    invert: bool = ...,
    flip_v: bool = ...,
    **params: Any,
) -> np.ndarray: ...
def render(
    vertices: Any,
    faces: Optional[npt.ArrayLike] = ...,
    *,
    width: int = ...,
    height: int = ...,
    eye: Optional[Sequence[float]] = ...,
    target: Optional[Sequence[float]] = ...,
    up: Optional[Sequence[float]] = ...,
    fov: float = ...,
    method: str = ...,
    samples: Optional[int] = ...,
    max_distance: Optional[float] = ...,
    normals: Optional[_Floats] = ...,
    seed: Optional[int] = ...,
    threads: Optional[int] = ...,
    preset: Optional[str] = ...,
    invert: bool = ...,
    **params: Any,
) -> np.ndarray: ...
def compare(path: _Path, *, threads: Optional[int] = ..., **options: Any) -> Dict[str, Any]: ...
def methods() -> List[Dict[str, Any]]: ...
def batch(
    manifest: _Path,
    out_dir: _Path,
    *,
    ray: bool = ...,
    shard: Optional[str] = ...,
    seed: Optional[int] = ...,
    force: bool = ...,
    threads: Optional[int] = ...,
    cpus_per_task: int = ...,
    **defaults: Any,
) -> Dict[str, Any]: ...
