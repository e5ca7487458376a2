"""Grasp groups: graspnetAPI's 17-float rows behind named accessors.

Row layout (the wire format of the action space and of dump files, float64)::

    [score, width, height, depth, R00 R01 R02 R10 R11 R12 R20 R21 R22, tx, ty, tz, object_id]

R is row-major; its columns are the gripper axes (x approach, y closing, z = x × y) expressed in the
group's frame — by convention the camera frame (OpenCV) of the observation the grasps came from.
``t`` is the gripper origin (midway between the fingers), in metres. Code outside this module reads
rows through the accessors below, never through column slices.

A :class:`GraspGroup` owns a private read-only copy of its rows; every method returns a new group.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np
import numpy.typing as npt

from graspfom.grasp.gripper import DEFAULT_GRIPPER, GripperGeometry
from graspfom.grasp.rotations import ORTHONORMAL_TOL, orthonormality_error, orthonormalize
from graspfom.grasp.transforms import check_transform, make_transform

ROW_SIZE = 17
#: Column index of each field; the only place these numbers appear.
COLUMNS: dict[str, slice] = {
    "score": slice(0, 1),
    "width": slice(1, 2),
    "height": slice(2, 3),
    "depth": slice(3, 4),
    "rotation": slice(4, 13),
    "translation": slice(13, 16),
    "object_id": slice(16, 17),
}
#: Largest group for which :meth:`GraspGroup.nms` builds the (N, N) pairwise matrices at once.
PAIRWISE_NMS_MAX = 3000
#: graspnetAPI's label/eval height [m]; rows built without a height get it.
DEFAULT_HEIGHT = 0.02

#: Permutation taking GraspNet gripper axes (x approach, y closing, z) to the robot TCP convention
#: (x closing, y = GraspNet z, z approach): ``R_tcp = R_grasp @ R_GRASP_TCP``.
R_GRASP_TCP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _column(rows: np.ndarray, name: str) -> np.ndarray:
    return rows[:, COLUMNS[name]]


@dataclass(frozen=True)
class RotationCheck:
    """Result of checking a group's rotations against SO(3).

    Attributes:
        error: (N,) ``orthonormality_error`` of each input rotation.
        valid: (N,) bool, ``error <= tol``; those rotations were re-orthonormalised.
    """

    error: np.ndarray
    valid: np.ndarray


class GraspGroup:
    """An ordered set of parallel-jaw grasps in one frame.

    Args:
        rows: (N, 17) array-like in graspnetAPI layout (a single row of 17 is accepted as N = 1). It is
            copied; NaN/inf or a wrong shape raise ``ValueError`` naming the field.
    """

    __slots__ = ("_rows",)

    def __init__(self, rows: npt.ArrayLike | None = None) -> None:
        arr = np.zeros((0, ROW_SIZE)) if rows is None else np.array(rows, dtype=np.float64, copy=True)
        if arr.ndim == 1 and arr.shape[0] == ROW_SIZE:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != ROW_SIZE:
            raise ValueError(f"grasp rows must have shape (N, {ROW_SIZE}), got {arr.shape}")
        bad = ~np.isfinite(arr)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            field = next(k for k, s in COLUMNS.items() if s.start <= col < s.stop)
            raise ValueError(f"grasp row {row} has a non-finite `{field}` (column {col}): {arr[row, col]}")
        arr.setflags(write=False)
        self._rows = arr

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_poses(
        cls,
        rotations: npt.ArrayLike,
        translations: npt.ArrayLike,
        widths: npt.ArrayLike,
        depths: npt.ArrayLike = 0.02,
        scores: npt.ArrayLike = 1.0,
        heights: npt.ArrayLike = DEFAULT_HEIGHT,
        object_ids: npt.ArrayLike = -1,
    ) -> "GraspGroup":
        """Builds rows from (N,3,3) rotations, (N,3) translations [m] and per-grasp scalars."""
        R = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
        n = R.shape[0]
        t = np.asarray(translations, dtype=np.float64).reshape(n, 3)
        rows = np.empty((n, ROW_SIZE))
        for name, value in (
            ("score", scores), ("width", widths), ("height", heights), ("depth", depths), ("object_id", object_ids)
        ):
            rows[:, COLUMNS[name]] = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,))[:, None]
        rows[:, COLUMNS["rotation"]] = R.reshape(n, 9)
        rows[:, COLUMNS["translation"]] = t
        return cls(rows)

    @classmethod
    def concatenate(cls, groups: Iterable["GraspGroup"]) -> "GraspGroup":
        arrays = [g._rows for g in groups]
        return cls(np.concatenate(arrays, axis=0)) if arrays else cls()

    @classmethod
    def load_npy(cls, path: str) -> "GraspGroup":
        """Reads a graspnetAPI dump (``np.save`` of an (N, 17) array)."""
        return cls(np.load(path, allow_pickle=False))

    def save_npy(self, path: str) -> None:
        np.save(path, self._rows)

    # ------------------------------------------------------------------ accessors
    def __len__(self) -> int:
        return self._rows.shape[0]

    def __getitem__(self, index: int | slice | npt.ArrayLike) -> "GraspGroup":
        if isinstance(index, (int, np.integer)):
            return GraspGroup(self._rows[int(index)][None, :])
        return GraspGroup(self._rows[index])

    def __repr__(self) -> str:
        return f"GraspGroup(n={len(self)})"

    @property
    def array(self) -> np.ndarray:
        """(N, 17) float64 rows, read-only view."""
        return self._rows

    @property
    def scores(self) -> np.ndarray:
        return _column(self._rows, "score")[:, 0]

    @property
    def widths(self) -> np.ndarray:
        """(N,) distance between the inner finger faces [m]."""
        return _column(self._rows, "width")[:, 0]

    @property
    def heights(self) -> np.ndarray:
        return _column(self._rows, "height")[:, 0]

    @property
    def depths(self) -> np.ndarray:
        """(N,) fingertip distance beyond the origin along the approach axis [m]."""
        return _column(self._rows, "depth")[:, 0]

    @property
    def rotations(self) -> np.ndarray:
        """(N, 3, 3) R whose columns are the gripper axes in this group's frame."""
        return _column(self._rows, "rotation").reshape(-1, 3, 3)

    @property
    def translations(self) -> np.ndarray:
        """(N, 3) gripper origins [m]."""
        return _column(self._rows, "translation")

    @property
    def object_ids(self) -> np.ndarray:
        """(N,) int64 object ids (−1 = unknown)."""
        return np.rint(_column(self._rows, "object_id")[:, 0]).astype(np.int64)

    @property
    def approaches(self) -> np.ndarray:
        """(N, 3) unit approach axes (palm → fingertips)."""
        return self.rotations[:, :, 0]

    @property
    def poses(self) -> np.ndarray:
        """(N, 4, 4) ``T_frame_grasp`` with the origin at the grasp point."""
        return make_transform(self.rotations, self.translations)

    # ------------------------------------------------------------------ new groups
    def _with(self, name: str, values: npt.ArrayLike) -> "GraspGroup":
        rows = self._rows.copy()
        if len(rows) == 0:
            return GraspGroup(rows)
        rows[:, COLUMNS[name]] = np.asarray(values, dtype=np.float64).reshape(len(self), -1)
        return GraspGroup(rows)

    def with_scores(self, scores: npt.ArrayLike) -> "GraspGroup":
        return self._with("score", np.broadcast_to(scores, (len(self),)))

    def with_depths(self, depths: npt.ArrayLike) -> "GraspGroup":
        return self._with("depth", np.broadcast_to(depths, (len(self),)))

    def with_widths(self, widths: npt.ArrayLike) -> "GraspGroup":
        return self._with("width", np.broadcast_to(widths, (len(self),)))

    def with_object_ids(self, object_ids: npt.ArrayLike) -> "GraspGroup":
        return self._with("object_id", np.broadcast_to(object_ids, (len(self),)))

    def transformed(self, T_new_old: npt.ArrayLike) -> "GraspGroup":
        """The same grasps expressed in another frame: ``T_new_old`` maps this group's frame into it."""
        T = check_transform("T_new_old", T_new_old)
        rows = self._rows.copy()
        rows[:, COLUMNS["rotation"]] = (T[:3, :3] @ self.rotations).reshape(len(self), 9)
        rows[:, COLUMNS["translation"]] = self.translations @ T[:3, :3].T + T[:3, 3]
        return GraspGroup(rows)

    def sorted(self) -> "GraspGroup":
        """Best first (descending score); ties keep their input order."""
        return GraspGroup(self._rows[np.argsort(-self.scores, kind="stable")])

    def top(self, k: int) -> "GraspGroup":
        return self.sorted()[: max(int(k), 0)]

    def clipped_widths(self, max_width: float = DEFAULT_GRIPPER.max_opening) -> tuple["GraspGroup", np.ndarray]:
        """Widths clipped to [0, max_width] as graspnetAPI's evaluator does; returns the mask of clipped rows."""
        w = self.widths
        clipped = (w < 0.0) | (w > max_width)
        return self._with("width", np.clip(w, 0.0, max_width)), clipped

    def checked_rotations(self, tol: float = ORTHONORMAL_TOL) -> tuple["GraspGroup", RotationCheck]:
        """Re-orthonormalises rotations within ``tol`` of SO(3); rows beyond it are left as they are.

        Returns the new group and a :class:`RotationCheck` (callers decide what to do with invalid rows:
        the env marks the attempt ``invalid``, AP drops the row with a warning).
        """
        R = self.rotations
        err = orthonormality_error(R) if len(self) else np.zeros(0)
        valid = err <= tol
        rows = self._rows.copy()
        if valid.any():
            rows[valid, COLUMNS["rotation"]] = orthonormalize(R[valid]).reshape(-1, 9)
        return GraspGroup(rows), RotationCheck(error=err, valid=valid)

    def nms(self, translation_thresh: float = 0.03, rotation_thresh: float = np.pi / 6) -> "GraspGroup":
        """Greedy pose NMS as in graspnetAPI (``grasp_nms``); best first (see :meth:`nms_indices`)."""
        return self[self.nms_indices(translation_thresh, rotation_thresh)]

    def nms_indices(self, translation_thresh: float = 0.03, rotation_thresh: float = np.pi / 6,
                    accept: Callable[[np.ndarray], np.ndarray] | None = None, batch: int = 16) -> np.ndarray:
        """Indices into this group of the grasps greedy pose NMS keeps (graspnetAPI ``grasp_nms``), best first.

        A later grasp is dropped when both ``|t_a − t_b| < translation_thresh`` [m] and the geodesic
        rotation distance ``< rotation_thresh`` [rad] (strict). Width and depth play no part and there
        is no symmetry handling; equal scores keep their input order. Up to :data:`PAIRWISE_NMS_MAX`
        grasps the pairwise matrices are computed at once, above it row by row (same result).

        ``accept(indices) -> bool array``: NMS over the accepted grasps only (the same result as NMS of the
        group filtered by ``accept``), asked lazily, ``batch`` unsuppressed grasps at a time in score order,
        so an expensive test (a collision check) runs on few more grasps than NMS keeps.
        """
        order = np.argsort(-self.scores, kind="stable")
        if accept is not None:
            return self._nms_accepted(order, translation_thresh, rotation_thresh, accept, batch)
        n = len(order)
        if n <= 1:
            return order
        t, R = self.translations[order], self.rotations[order].reshape(n, 9)
        alive = np.ones(n, dtype=bool)
        if n <= PAIRWISE_NMS_MAX:
            close_t = np.linalg.norm(t[:, None, :] - t[None, :, :], axis=-1) < translation_thresh
            close_r = np.arccos(np.clip((R @ R.T - 1.0) / 2.0, -1.0, 1.0)) < rotation_thresh
            suppress = close_t & close_r
            for i in range(n):
                if alive[i]:
                    alive[i + 1 :] &= ~suppress[i, i + 1 :]
            return order[alive]
        for i in range(n):
            if not alive[i]:
                continue
            rest = np.nonzero(alive[i + 1 :])[0] + i + 1
            if rest.size == 0:
                break
            close_t = np.linalg.norm(t[rest] - t[i], axis=1) < translation_thresh
            close_r = np.arccos(np.clip((R[rest] @ R[i] - 1.0) / 2.0, -1.0, 1.0)) < rotation_thresh
            alive[rest[close_t & close_r]] = False
        return order[alive]

    def _nms_accepted(self, order: np.ndarray, translation_thresh: float, rotation_thresh: float,
                      accept: Callable[[np.ndarray], np.ndarray], batch: int) -> np.ndarray:
        t, R = self.translations[order], self.rotations[order].reshape(-1, 9)
        n = len(order)
        alive = np.ones(n, dtype=bool)
        verdict = np.zeros(n, dtype=np.int8)  # 0 untested, 1 accepted, -1 refused
        kept = []
        for i in range(n):
            if not alive[i]:
                continue
            if verdict[i] == 0:
                ask = np.nonzero(alive[i:] & (verdict[i:] == 0))[0][: max(int(batch), 1)] + i
                verdict[ask] = np.where(np.asarray(accept(order[ask]), dtype=bool), 1, -1)
            if verdict[i] < 0:
                continue
            kept.append(i)
            rest = np.nonzero(alive[i + 1 :])[0] + i + 1
            if rest.size:
                close_t = np.linalg.norm(t[rest] - t[i], axis=1) < translation_thresh
                close_r = np.arccos(np.clip((R[rest] @ R[i] - 1.0) / 2.0, -1.0, 1.0)) < rotation_thresh
                alive[rest[close_t & close_r]] = False
        return order[np.asarray(kept, dtype=np.int64)]

    # ------------------------------------------------------------------ robot TCP
    def tcp_poses(self) -> np.ndarray:
        """(N, 4, 4) ``T_frame_tcp``: robot TCP convention (z approach, x closing, y = grasp z).

        The TCP origin is the fingertip centre ``t + depth · x`` — fingers of fixed length are placed
        so their tips reach the grasp's depth (graspnet-baseline#101: "add depth").
        """
        return make_transform(self.rotations @ R_GRASP_TCP, self.tcp_positions())

    def tcp_positions(self) -> np.ndarray:
        """(N, 3) the fingertip centres ``t + depth · x`` (the origins of :meth:`tcp_poses`; where the pads close)."""
        return self.translations + self.depths[:, None] * self.approaches

    @classmethod
    def from_tcp_poses(
        cls,
        T_frame_tcp: npt.ArrayLike,
        widths: npt.ArrayLike,
        depths: npt.ArrayLike = 0.02,
        scores: npt.ArrayLike = 1.0,
        object_ids: npt.ArrayLike = -1,
    ) -> "GraspGroup":
        """Inverse of :meth:`tcp_poses` for the given depths [m]."""
        T = np.asarray(T_frame_tcp, dtype=np.float64).reshape(-1, 4, 4)
        R = T[:, :3, :3] @ R_GRASP_TCP.T
        d = np.broadcast_to(np.asarray(depths, dtype=np.float64), (T.shape[0],))
        t = T[:, :3, 3] - d[:, None] * R[:, :, 0]
        return cls.from_poses(R, t, widths, depths=d, scores=scores, object_ids=object_ids)


def validate_gripper_fit(group: GraspGroup, gripper: GripperGeometry = DEFAULT_GRIPPER) -> np.ndarray:
    """(N,) bool: depth within (0, finger_length − depth_base] so the physical fingers can realise it."""
    d = group.depths
    return (d > 0.0) & (d <= gripper.max_depth + 1e-9)
