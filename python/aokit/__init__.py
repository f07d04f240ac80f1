"""aokit: ambient occlusion for triangle meshes (visibility: 1 = open, 0 = blocked).

Every function runs the ``aokit`` command's own code in this process, so values are the
command's for the same mesh and options, bit for bit (``aokit bake`` writes them as the PLY's
float ``visibility``). The GIL is released while aokit works; results depend on ``seed``, never
on ``threads``. Errors raise :class:`AokitError` with the command's one-line message.

>>> import aokit, numpy as np
>>> mesh = aokit.load("bunny.obj")
>>> v = aokit.bake(mesh.vertices, mesh.faces, samples=64)
>>> v = aokit.bake(trimesh.load("bunny.obj", process=False))  # a trimesh.Trimesh

trimesh splits vertices at UV seams even with ``process=False``, so a ``Trimesh`` of a file
with texture coordinates has more vertices than the file, in another order. Values that must
line up with the file come from :func:`load`; :func:`by_position` carries them onto trimesh's
vertices (or any others at the same positions).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _aokit
from ._aokit import AokitError

__version__ = _aokit.__version__
__all__ = [
    "AokitError",
    "Mesh",
    "bake",
    "bake_points",
    "bake_texture",
    "render",
    "compare",
    "methods",
    "load",
    "by_position",
    "batch",
]


@dataclass
class Mesh:
    """A mesh as aokit reads it: world-space positions, triangles, unit vertex normals and,
    where the file has them, texture coordinates per triangle corner (glTF's convention: v
    down, (0, 0) the image's top-left corner)."""

    vertices: np.ndarray  # float32 (n, 3)
    faces: np.ndarray  # uint32 (m, 3)
    normals: np.ndarray  # float32 (n, 3)
    uvs: Optional[np.ndarray] = None  # float32 (m, 3, 2)


def load(path: Union[str, os.PathLike]) -> Mesh:
    """Reads an OBJ, PLY, glTF/GLB or aokit scene file as ``aokit bake`` does (every part in
    world space, in the file's vertex order)."""
    v, f, n, uv = _aokit.load(os.fspath(path))
    return Mesh(v, f, n, uv)


def by_position(values, vertices, to_vertices) -> np.ndarray:
    """``values`` given per row of ``vertices``, carried to the rows of ``to_vertices`` at the
    same positions (compared as float32, as aokit reads them): for instance from the file's
    vertices (:func:`load`) to a ``trimesh.Trimesh``'s, which trimesh splits at UV seams.
    Where several of ``vertices`` share a position, the first one's value is taken; a row of
    ``to_vertices`` at no position of ``vertices`` raises ``ValueError``."""
    values = np.asarray(values)
    src = np.ascontiguousarray(np.asarray(vertices, dtype=np.float32))
    dst = np.ascontiguousarray(np.asarray(to_vertices, dtype=np.float32))
    if len(values) != len(src):
        raise ValueError(f"{len(values)} values for {len(src)} vertices")
    both = np.concatenate([src, dst])
    _, first, inverse = np.unique(both, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    if (first[inverse[len(src):]] >= len(src)).any():
        k = int(np.argmax(first[inverse[len(src):]] >= len(src)))
        raise ValueError(f"vertex {k} of to_vertices ({dst[k].tolist()}) is at no position of vertices")
    return values[first[inverse[len(src):]]]


def _options(method, samples, max_distance, seed, preset, invert, environment, params) -> str:
    listed = ",".join(f"{k}={_param_text(v)}" for k, v in params.items())
    return json.dumps(
        {
            "method": method,
            "samples": samples,
            "max_distance": None if max_distance is None else float(max_distance),
            "seed": seed,
            "preset": preset,
            "invert": bool(invert),
            "environment": None if environment is None else os.fspath(environment),
            "params": listed,
        }
    )


def _param_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def _mesh_arrays(vertices, faces, normals):
    """(vertices, faces, normals) from arrays or from a trimesh.Trimesh."""
    if faces is None:
        if hasattr(vertices, "vertices") and hasattr(vertices, "faces"):
            m = vertices
            given = normals
            # trimesh computes normals lazily; aokit computes its own (angle-weighted) unless
            # the caller passes them.
            return np.asarray(m.vertices), np.asarray(m.faces), given
        raise TypeError("bake(vertices, faces) or bake(trimesh.Trimesh)")
    return np.asarray(vertices), np.asarray(faces), None if normals is None else np.asarray(normals)


def _floats(a):
    """Integer coordinates as float64; float32/float64 as they are (no copy); anything else
    goes on to the native code, which refuses it with a TypeError."""
    a = np.asarray(a)
    return a.astype(np.float64) if a.dtype.kind in "iub" else a


def bake(
    vertices,
    faces=None,
    *,
    method: str = "reference",
    samples: Optional[int] = None,
    max_distance: Optional[float] = None,
    normals=None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    preset: Optional[str] = None,
    invert: bool = False,
    environment: Optional[Union[str, os.PathLike]] = None,
    **params,
) -> np.ndarray:
    """Per-vertex visibility (float32, one per input vertex, input order), as ``aokit bake``
    writes it; occlusion with ``invert=True``. ``vertices`` may be a ``trimesh.Trimesh``
    (then ``faces`` is left out). ``samples``, ``max_distance`` and ``seed`` are refused by
    methods without them, as on the command line; other method parameters go as keywords
    (``aokit.methods()`` lists them). With ``environment`` (an equirectangular map), the
    result is (n, 3) linear RGB radiance."""
    v, f, n = _mesh_arrays(vertices, faces, normals)
    opts = _options(method, samples, max_distance, seed, preset, invert, environment, params)
    return _aokit.bake(_floats(v), f, None if n is None else _floats(n), opts, threads)


def bake_points(
    vertices,
    faces,
    points,
    point_normals,
    *,
    method: str = "reference",
    samples: Optional[int] = None,
    max_distance: Optional[float] = None,
    normals=None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    preset: Optional[str] = None,
    invert: bool = False,
    **params,
) -> np.ndarray:
    """Visibility at arbitrary points with normals (float32, one per point): methods with
    point receivers (``reference``, ``hemiraster``, ...)."""
    v, f, n = _mesh_arrays(vertices, faces, normals)
    opts = _options(method, samples, max_distance, seed, preset, invert, None, params)
    return _aokit.bake_points(
        _floats(v), f, None if n is None else _floats(n), _floats(points), _floats(point_normals), opts, threads
    )


def bake_texture(
    vertices,
    faces,
    uvs,
    size: int,
    *,
    margin: int = 16,
    supersample: int = 1,
    denoise: bool = False,
    method: str = "reference",
    samples: Optional[int] = None,
    max_distance: Optional[float] = None,
    normals=None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    preset: Optional[str] = None,
    invert: bool = False,
    flip_v: bool = False,
    **params,
) -> np.ndarray:
    """A ``size`` x ``size`` float32 AO texture (rows from the top) in the mesh's UV layout, the
    values ``aokit bake --texture SIZE`` quantizes into its PNG. ``uvs``: (n, 2) per vertex or
    (m, 3, 2) per triangle corner, in glTF's convention (v down; ``aokit.load`` gives them so);
    ``flip_v=True`` takes OBJ/OpenGL's (v up, as trimesh's ``visual.uv``). With a
    ``trimesh.Trimesh`` as ``vertices``, pass ``faces=None`` and ``uvs=None``."""
    if faces is None and hasattr(vertices, "visual"):
        m = vertices
        uvs = np.asarray(m.visual.uv) if uvs is None else uvs
        flip_v = True if uvs is not None else flip_v
    v, f, n = _mesh_arrays(vertices, faces, normals)
    if uvs is None:
        raise AokitError("bake_texture needs texture coordinates (uvs)")
    uv = _floats(uvs)
    if flip_v:
        uv = uv.copy()
        uv[..., 1] = 1.0 - uv[..., 1]
    opts = _options(method, samples, max_distance, seed, preset, invert, None, params)
    return _aokit.bake_texture(
        _floats(v), f, None if n is None else _floats(n), uv, int(size), int(margin), int(supersample), bool(denoise), opts, threads
    )


def render(
    vertices,
    faces=None,
    *,
    width: int = 640,
    height: int = 480,
    eye: Optional[Sequence[float]] = None,
    target: Optional[Sequence[float]] = None,
    up: Optional[Sequence[float]] = None,
    fov: float = 40.0,
    method: str = "reference",
    samples: Optional[int] = None,
    max_distance: Optional[float] = None,
    normals=None,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    preset: Optional[str] = None,
    invert: bool = False,
    **params,
) -> np.ndarray:
    """Per-pixel AO of a camera view, float32 (height, width), rows from the top: the values
    ``aokit render`` quantizes into its PNG. Without ``eye``/``target`` the mesh is framed, +Y
    up unless ``up`` says otherwise."""
    v, f, n = _mesh_arrays(vertices, faces, normals)
    opts = _options(method, samples, max_distance, seed, preset, invert, None, params)
    vec = lambda x: None if x is None else [float(c) for c in x]  # noqa: E731
    return _aokit.render(
        _floats(v), f, None if n is None else _floats(n), int(width), int(height), vec(eye), vec(target), vec(up), float(fov), opts, threads
    )


def _flags(options: Dict[str, Any]) -> List[str]:
    out = []
    for k, v in options.items():
        flag = "--" + k.replace("_", "-")
        if v is None or v is False:
            continue
        if v is True:
            out.append(flag)
        elif isinstance(v, (list, tuple)):
            out.append(f"{flag}={','.join(str(x) for x in v)}")
        else:
            out.append(f"{flag}={v}")
    return out


def compare(path: Union[str, os.PathLike], *, threads: Optional[int] = None, **options) -> dict:
    """``aokit compare PATH`` with its options as keywords (``methods="discs,gtao"``,
    ``reference_samples=1024``, ``max_distance=0.5``, ``view=True``, ...): the table as the
    dict its ``--json`` file holds."""
    for k in ("json", "no_table", "quiet", "threads"):
        if k in options:
            raise AokitError(f"compare: '{k}' is set by aokit.compare itself")
    with tempfile.TemporaryDirectory(prefix="aokit-compare-") as d:
        out = os.path.join(d, "compare.json")
        argv = ["aokit", "compare", os.fspath(path), *_flags(options), "--json", out, "--no-table", "--quiet"]
        _aokit.run_command(argv, threads)
        with open(out, encoding="utf-8") as fh:
            return json.load(fh)


def methods() -> List[dict]:
    """The registered methods (name, title, paper, receivers, params with defaults and help,
    presets) and the pose models, as ``aokit methods`` lists them."""
    return json.loads(_aokit.methods())


def batch(
    manifest: Union[str, os.PathLike],
    out_dir: Union[str, os.PathLike],
    *,
    ray: bool = False,
    shard: Optional[str] = None,
    seed: Optional[int] = None,
    force: bool = False,
    threads: Optional[int] = None,
    cpus_per_task: int = 1,
    **defaults,
) -> dict:
    """``aokit batch MANIFEST|DIR -o OUT_DIR``: every asset baked, the summary written to
    ``OUT_DIR/summary.json`` and returned. ``defaults`` are ``--set`` options for every asset
    (``samples=64``, ``texture=1024``). With ``ray=True``, the assets run as Ray tasks
    (``cpus_per_task`` cores each) on the cluster ``ray.init()`` reaches; outputs and summary
    are byte-identical to the single-process run. Failing assets are in the summary (status
    ``failed``); nothing is raised for them."""
    if ray:
        from .ray import batch as ray_batch

        return ray_batch(
            manifest, out_dir, shard=shard, seed=seed, force=force, cpus_per_task=cpus_per_task, **defaults
        )
    plan = _plan(manifest, out_dir, defaults, seed, shard)
    results = [
        _aokit.batch_asset(json.dumps(a), os.fspath(out_dir), force, threads) for a in plan["assets"]
    ]
    return json.loads(_aokit.batch_summary(json.dumps(plan), results, os.fspath(out_dir)))


def _plan(manifest, out_dir, defaults, seed, shard) -> dict:
    sets = [f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in defaults.items()]
    return json.loads(_aokit.batch_plan(os.fspath(manifest), os.fspath(out_dir), sets, seed, shard))
