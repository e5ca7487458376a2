"""Object meshes as content-addressed MuJoCo ``.msh`` files, so the compiler's mesh cache can reuse them.

MuJoCo processes every mesh when a spec compiles (normals, convex hull, inertia, bounding-volume tree):
~0.25 s for a 5-object scene of 16k-face YCB meshes, paid again at every episode's reset. Meshes given
as vertex arrays are processed every time; meshes read from a file are kept, processed, in MuJoCo's
in-process cache (``mj_getCache``, 500 MB) and reused by the next compile that reads the same file
with the same settings. So each mesh is written once to ``<cache>/mesh/<sha256>.msh`` (the name is the
hash of its float32 vertices and int32 faces, so a file never changes) and the spec names that file.

The compiled model is the same either way (``.msh`` holds the float32 vertices MuJoCo stores; only
``mesh_pathadr`` and the path strings differ, see ``tests/test_sim_mesh_files.py``).
"""

from __future__ import annotations

import warnings
import weakref
from pathlib import Path

import numpy as np

from assets.cache import atomic_write_bytes, cache_key, cache_root
from assets.types import MeshData

#: Sub-folder of the cache holding the ``.msh`` files.
MESH_DIR = "mesh"
#: id(mesh) → (weak reference to it, its file): assets live for a whole sweep, so each mesh is hashed once.
_known: dict[int, tuple[weakref.ref, Path]] = {}
_warned = False


def msh_bytes(mesh: MeshData) -> bytes:
    """MuJoCo's binary mesh format: int32 (nvertex, nnormal, ntexcoord, nface), float32 vertices, int32 faces."""
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float32)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    header = np.array([len(vertices), 0, 0, len(faces)], dtype=np.int32)
    return header.tobytes() + vertices.tobytes() + faces.tobytes()


def mesh_file(mesh: MeshData, root: Path | None = None) -> Path | None:
    """The ``.msh`` file holding ``mesh`` (written on first use), or None where the cache is not writable.

    None means "give MuJoCo the vertex arrays": the model is the same, only its compile is not cached.
    """
    global _warned
    root = cache_root() if root is None else Path(root)
    known = _known.get(id(mesh))
    if known is not None and known[0]() is mesh and known[1].parent.parent == root:
        return known[1]
    data = msh_bytes(mesh)
    path = root / MESH_DIR / f"{cache_key(data)}.msh"
    try:
        if not path.is_file() or path.stat().st_size != len(data):
            atomic_write_bytes(path, data)
    except OSError as e:
        if not _warned:
            warnings.warn(f"mesh files cannot be written under {path.parent} ({e}); scenes compile without "
                          "MuJoCo's mesh cache (same model, ~0.25 s slower per reset)", stacklevel=2)
            _warned = True
        return None
    _known[id(mesh)] = (weakref.ref(mesh, lambda _, key=id(mesh): _known.pop(key, None)), path)
    return path
