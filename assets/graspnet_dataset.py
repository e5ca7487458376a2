"""GraspNet-1Billion reader: scenes, per-image annotations, object models, grasp labels, splits.

Layout (``graspnet-eval-spec.md`` §1)::

    <root>/models/%03d/{nontextured.ply, textured.obj, textured.sdf}
    <root>/grasp_label/%03d_labels.npz                 <root>/collision_label/scene_%04d/collision_labels.npz
    <root>/scenes/scene_%04d/object_id_list.txt
    <root>/scenes/scene_%04d/<camera>/{rgb,depth,label}/%04d.png, meta/%04d.mat, annotations/%04d.xml,
                                      camK.npy, camera_poses.npy, cam0_wrt_table.npy

Object ids are **0-indexed** in ``models/``, ``grasp_label/``, ``object_id_list.txt`` and the XML; they
are **1-indexed** in the ``label/`` PNGs (0 = background, k = object k − 1) and in ``meta`` ``cls_indexes``.
This reader returns 0-indexed ids everywhere. Frames: ``T_cam_obj`` is the object in the camera frame of
that image (the XML pose), ``T_table_cam = cam0_wrt_table @ camera_poses[ann]``; metres.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from graspfom.grasp.sdf import SdfGrid

#: Scene ids of each split — defined here and nowhere else.
SPLITS: dict[str, tuple[int, ...]] = {
    "train": tuple(range(0, 100)),
    "test": tuple(range(100, 190)),
    "test_seen": tuple(range(100, 130)),
    "test_similar": tuple(range(130, 160)),
    "test_novel": tuple(range(160, 190)),
}
CAMERAS: tuple[str, ...] = ("realsense", "kinect")
NUM_ANNOTATIONS = 256
NUM_OBJECTS = 88
DEPTH_SCALE = 1000.0  # depth PNG units per metre (millimetres)


def split_scene_ids(split: str) -> tuple[int, ...]:
    """Scene ids of ``split`` (one of :data:`SPLITS`)."""
    if split not in SPLITS:
        raise ValueError(f"unknown GraspNet split {split!r}; valid splits: {sorted(SPLITS)}")
    return SPLITS[split]


def split_of_scene(scene_id: int) -> str:
    """The narrowest split holding ``scene_id`` (train, test_seen, test_similar or test_novel)."""
    for name in ("train", "test_seen", "test_similar", "test_novel"):
        if scene_id in SPLITS[name]:
            return name
    raise ValueError(f"scene id {scene_id} is outside GraspNet-1B's 0..189")


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion w, x, y, z (transforms3d convention, any norm) → (3, 3) rotation."""
    w, x, y, z = (float(v) for v in q)
    n = w * w + x * x + y * y + z * z
    if n < np.finfo(np.float64).eps:
        return np.eye(3)
    s = 2.0 / n
    X, Y, Z = x * s, y * s, z * s
    wX, wY, wZ, xX, xY, xZ, yY, yZ, zZ = w * X, w * Y, w * Z, x * X, x * Y, x * Z, y * Y, y * Z, z * Z
    return np.array([[1.0 - (yY + zZ), xY - wZ, xZ + wY],
                     [xY + wZ, 1.0 - (xX + zZ), yZ - wX],
                     [xZ - wY, yZ + wX, 1.0 - (xX + yY)]])


def _require(path: Path, what: str) -> Path:
    if not path.exists():
        raise FileNotFoundError(f"GraspNet-1B {what} not found: {path}")
    return path


@dataclass(frozen=True)
class Annotation:
    """One image's ground truth.

    Attributes:
        object_ids: 0-indexed object ids, in XML order (the order every per-object array uses).
        T_cam_obj: (n, 4, 4) object poses in this image's camera frame (float32 values, as graspnetAPI).
        T_table_cam: (4, 4) camera in the table frame (table top is z = 0).
    """

    object_ids: tuple[int, ...]
    T_cam_obj: np.ndarray
    T_table_cam: np.ndarray


def read_annotation_xml(path: Path) -> tuple[tuple[int, ...], np.ndarray]:
    """Object ids and (n, 4, 4) ``T_cam_obj`` from an ``annotations/%04d.xml`` (children read by position)."""
    root = ET.parse(_require(Path(path), "annotation file")).getroot()
    ids, poses = [], []
    for obj in root:
        try:
            ids.append(int(obj[0].text))
            t = np.array([float(v) for v in obj[3].text.split()])
            q = np.array([float(v) for v in obj[4].text.split()])
        except (IndexError, ValueError, AttributeError, TypeError) as e:
            raise ValueError(f"{path}: malformed <obj> (expected obj_id, obj_name, obj_path, pos_in_world, "
                             f"ori_in_world in that order)") from e
        T = np.eye(4, dtype=np.float32)
        T[:3, :3] = quat_wxyz_to_matrix(q)
        T[:3, 3] = t
        poses.append(T)
    return tuple(ids), np.asarray(poses, dtype=np.float32).reshape(-1, 4, 4).astype(np.float64)


class GraspNetScene:
    """One scene seen by one camera: ``GraspNetRoot(root).scene(100, "realsense")``."""

    def __init__(self, root: "GraspNetRoot", scene_id: int, camera: str) -> None:
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; valid cameras: {list(CAMERAS)}")
        self.root, self.scene_id, self.camera = root, int(scene_id), camera
        self.scene_dir = root.path / "scenes" / f"scene_{self.scene_id:04d}"
        self.camera_dir = self.scene_dir / camera
        _require(self.camera_dir, f"scene {self.scene_id} camera folder")

    def __repr__(self) -> str:
        return f"GraspNetScene({self.scene_id}, {self.camera!r})"

    def _file(self, sub: str, ann_id: int, ext: str) -> Path:
        if not 0 <= int(ann_id) < NUM_ANNOTATIONS:
            raise ValueError(f"annId must be in 0..{NUM_ANNOTATIONS - 1}, got {ann_id}")
        return _require(self.camera_dir / sub / f"{int(ann_id):04d}.{ext}", f"{sub} file")

    @cached_property
    def object_ids(self) -> tuple[int, ...]:
        """0-indexed object ids from ``object_id_list.txt``."""
        text = _require(self.scene_dir / "object_id_list.txt", "object list").read_text().split()
        return tuple(int(v) for v in text)

    @cached_property
    def camera_poses(self) -> np.ndarray:
        """(256, 4, 4) ``T_cam0_cami``: camera i in the frame of camera 0."""
        return np.load(_require(self.camera_dir / "camera_poses.npy", "camera poses"))

    @cached_property
    def T_table_cam0(self) -> np.ndarray:
        """(4, 4) ``cam0_wrt_table``: camera 0 in the table frame."""
        return np.load(_require(self.camera_dir / "cam0_wrt_table.npy", "cam0_wrt_table"))

    @cached_property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] [px] from ``camK.npy``."""
        return np.load(_require(self.camera_dir / "camK.npy", "camK"))

    def T_table_cam(self, ann_id: int) -> np.ndarray:
        """(4, 4) camera of image ``ann_id`` in the table frame."""
        return self.T_table_cam0 @ self.camera_poses[int(ann_id)]

    def annotation(self, ann_id: int) -> Annotation:
        ids, poses = read_annotation_xml(self._file("annotations", ann_id, "xml"))
        return Annotation(ids, poses, self.T_table_cam(ann_id))

    def rgb(self, ann_id: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        import cv2

        bgr = cv2.imread(str(self._file("rgb", ann_id, "png")), cv2.IMREAD_COLOR)
        return bgr[:, :, ::-1].copy()

    def depth_mm(self, ann_id: int) -> np.ndarray:
        """(H, W) uint16 depth [mm], 0 = no return."""
        import cv2

        return cv2.imread(str(self._file("depth", ann_id, "png")), cv2.IMREAD_UNCHANGED)

    def depth(self, ann_id: int) -> np.ndarray:
        """(H, W) float32 metric z-depth [m]."""
        return (self.depth_mm(ann_id).astype(np.float32) / DEPTH_SCALE).astype(np.float32)

    def label(self, ann_id: int) -> np.ndarray:
        """(H, W) int32 instance mask as stored: 0 = background, k = object id k − 1 (1-indexed)."""
        import cv2

        return cv2.imread(str(self._file("label", ann_id, "png")), cv2.IMREAD_UNCHANGED).astype(np.int32)

    def meta(self, ann_id: int) -> dict[str, np.ndarray]:
        """``meta/%04d.mat`` with ``object_ids`` (0-indexed, from 1-indexed ``cls_indexes``), ``T_cam_obj``
        (n, 4, 4), ``intrinsics`` (3, 3) and ``factor_depth``."""
        from scipy.io import loadmat

        m = loadmat(str(self._file("meta", ann_id, "mat")))
        poses = np.asarray(m["poses"], dtype=np.float64).reshape(3, 4, -1).transpose(2, 0, 1)
        T = np.tile(np.eye(4), (poses.shape[0], 1, 1))
        T[:, :3, :] = poses
        return {"object_ids": np.asarray(m["cls_indexes"]).reshape(-1).astype(np.int64) - 1, "T_cam_obj": T,
                "intrinsics": np.asarray(m["intrinsic_matrix"], dtype=np.float64),
                "factor_depth": np.asarray(m["factor_depth"], dtype=np.float64).reshape(-1)}

    def collision_labels(self) -> list[np.ndarray]:
        """Per-object (Np, 300, 12, 4) bool scene-collision masks, in ``object_id_list.txt`` order."""
        path = _require(self.root.path / "collision_label" / self.scene_dir.name / "collision_labels.npz",
                        "collision labels")
        with np.load(path) as z:
            return [z[f"arr_{j}"] for j in range(len(z.files))]


class GraspNetRoot:
    """A GraspNet-1B download (or a fixture in the same layout)."""

    def __init__(self, root: str | Path) -> None:
        self.path = Path(root)
        if not self.path.is_dir():
            raise FileNotFoundError(f"GraspNet-1B root not found: {self.path}")

    def __repr__(self) -> str:
        return f"GraspNetRoot({str(self.path)!r})"

    def scene(self, scene_id: int, camera: str = "realsense") -> GraspNetScene:
        return GraspNetScene(self, scene_id, camera)

    def model_dir(self, object_id: int) -> Path:
        """``models/%03d``; ids above 87 only where that folder exists (exports of sim scenes give objects
        without a GraspNet id 88, 89, ...; see ``benchmarks.export``)."""
        path = self.path / "models" / f"{int(object_id):03d}"
        if not (0 <= int(object_id) < NUM_OBJECTS or (int(object_id) >= NUM_OBJECTS and path.is_dir())):
            raise ValueError(f"GraspNet object id must be in 0..{NUM_OBJECTS - 1} (or name a models/ folder "
                             f"of an export), got {object_id}")
        return path

    def model_points(self, object_id: int) -> np.ndarray:
        """(V, 3) float64 vertices of ``nontextured.ply`` [m], object frame (no processing)."""
        import trimesh

        path = _require(self.model_dir(object_id) / "nontextured.ply", "model")
        geom = trimesh.load(str(path), process=False)
        return np.asarray(geom.vertices, dtype=np.float64)

    def model_sdf(self, object_id: int) -> SdfGrid:
        """The dex-net SDF ``textured.sdf`` of an object."""
        return SdfGrid.read_dexnet(_require(self.model_dir(object_id) / "textured.sdf", "model SDF"))

    def grasp_label(self, object_id: int) -> dict[str, np.ndarray]:
        """``grasp_label/%03d_labels.npz``: points, offsets, collision, scores (object frame)."""
        path = _require(self.path / "grasp_label" / f"{int(object_id):03d}_labels.npz", "grasp label")
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
