"""A predicted triangle mesh (torch-free, so policies and metrics can pass meshes around cheaply)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PredictedMesh:
    """Attributes: vertices (V, 3) float64 camera frame [m]; faces (F, 3) int64, outward winding."""

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def is_empty(self) -> bool:
        return len(self.faces) == 0


def empty_mesh() -> PredictedMesh:
    return PredictedMesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), dtype=np.int64))


def volume_centroid(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(3,) centre of mass of a closed, consistently wound triangle mesh of uniform density (signed tetrahedra
    from the origin), in the vertices' frame; the mean vertex when the mesh encloses no volume."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    if len(tri) == 0:
        raise ValueError("volume_centroid needs a mesh with at least one face, got 0 faces")
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    if abs(vol.sum()) < 1e-15:
        return tri.reshape(-1, 3).mean(axis=0)
    return (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol.sum()


def _face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) each face's edge cross product (b − a) × (c − a): outward for outward winding, twice its area long."""
    tri = vertices[faces]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted normals of a mesh with outward winding (zero for a vertex in no face)."""
    fn = _face_cross(vertices, faces)
    # the faces' normals summed onto their corners in the order first corners, second, third (np.add.at's order
    # corner by corner, so the same sums to the bit; bincount is ~3x faster)
    corners, weights = np.asarray(faces).T.reshape(-1), np.tile(fn, (3, 1))
    n = np.stack([np.bincount(corners, weights=weights[:, a], minlength=len(vertices)) for a in range(3)], axis=1)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def surface_points(mesh: PredictedMesh) -> np.ndarray:
    """(V + F, 3) points on the mesh's surface (its frame, metres): the vertices and the face centroids.

    Deterministic and as dense as the mesh (a marching-cubes mesh spaces them by about half a voxel).
    """
    if mesh.is_empty:
        return np.zeros((0, 3))
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces)
    # (a + b + c) / 3 corner by corner: the sum and division mean(axis=1) does, without the (F, 3, 3) gather
    return np.concatenate([v, (v[f[:, 0]] + v[f[:, 1]] + v[f[:, 2]]) / 3.0])


def oriented_surface_points(mesh: PredictedMesh) -> tuple[np.ndarray, np.ndarray]:
    """:func:`surface_points` (the vertices, then the face centroids) and their unit outward normals (the vertices'
    area-weighted normals, the faces' own)."""
    if mesh.is_empty:
        return np.zeros((0, 3)), np.zeros((0, 3))
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces)
    fn = _face_cross(v, f)
    fn = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    return surface_points(mesh), np.concatenate([vertex_normals(v, f), fn])
