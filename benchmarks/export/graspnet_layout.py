"""Writing GraspNet-1B's on-disk layout (``graspnet-eval-spec.md`` §1), read back by
:mod:`assets.graspnet_dataset` and graspnetAPI.

    write_model(root, object_id, asset)                       models/%03d/{nontextured.ply, textured.obj, textured.sdf}
    write_scene_objects(root, scene_id, object_ids)           scenes/scene_%04d/object_id_list.txt
    write_camera(root, scene_id, camera, K, T_table_cams)     <camera>/{camK, camera_poses, cam0_wrt_table}.npy
    write_image(root, scene_id, camera, ann_id, image)        <camera>/{rgb,depth,label,meta,annotations}/%04d.*

Conventions as GraspNet-1B's: object ids 0-indexed in ``models/``, ``object_id_list.txt`` and the XML,
1-indexed in the ``label/`` PNG and ``meta`` ``cls_indexes``; depth PNG uint16 millimetres (0 = no
return); the XML pose of an object is ``T_cam_obj`` of that image (``pos_in_world`` metres,
``ori_in_world`` quaternion w x y z, w >= 0), written with 9 significant digits (GraspNet's own files
round to 4 decimals).
``camera_poses[a]`` is camera a in the frame of camera 0 and ``cam0_wrt_table`` camera 0 in the table
frame (table top z = 0).
"""

from __future__ import annotations

import xml.dom.minidom
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import trimesh
from scipy.io import savemat
from scipy.spatial.transform import Rotation

from assets.graspnet_dataset import DEPTH_SCALE
from assets.sdf import object_sdf
from assets.types import ObjectAsset


@dataclass(frozen=True)
class GraspNetImage:
    """One image and its ground truth, camera frame (OpenCV).

    Attributes:
        rgb: (H, W, 3) uint8. depth: (H, W) metric z-depth [m], 0 = no return.
        object_mask: (H, W) int, −1 = background, else the 0-indexed object id seen at the pixel.
        intrinsics: (3, 3) K [px].
        object_ids: 0-indexed ids in XML order. object_names: their names (the XML's ``obj_name``).
        T_cam_obj: (n, 4, 4) object poses in this camera's frame [m].
    """

    rgb: np.ndarray
    depth: np.ndarray
    object_mask: np.ndarray
    intrinsics: np.ndarray
    object_ids: tuple[int, ...]
    object_names: tuple[str, ...]
    T_cam_obj: np.ndarray


def scene_dir(root: str | Path, scene_id: int) -> Path:
    return Path(root) / "scenes" / f"scene_{int(scene_id):04d}"


def model_dir(root: str | Path, object_id: int) -> Path:
    return Path(root) / "models" / f"{int(object_id):03d}"


def write_model(root: str | Path, object_id: int, asset: ObjectAsset) -> Path:
    """``models/%03d/``: the asset's visual mesh (file frame, metres) as ``nontextured.ply`` and
    ``textured.obj``, and its SDF (``assets.sdf.object_sdf``, cached) as the dex-net ``textured.sdf``."""
    d = model_dir(root, object_id)
    d.mkdir(parents=True, exist_ok=True)
    mesh = trimesh.Trimesh(asset.visual.vertices, asset.visual.faces, process=False)
    mesh.export(d / "nontextured.ply")
    mesh.export(d / "textured.obj")
    object_sdf(asset).write_dexnet(d / "textured.sdf")
    return d


def write_scene_objects(root: str | Path, scene_id: int, object_ids: tuple[int, ...]) -> Path:
    """``object_id_list.txt``: one 0-indexed id per line, in XML order."""
    d = scene_dir(root, scene_id)
    d.mkdir(parents=True, exist_ok=True)
    path = d / "object_id_list.txt"
    path.write_text("".join(f"{int(i)}\n" for i in object_ids))
    return path


def write_camera(root: str | Path, scene_id: int, camera: str, intrinsics: np.ndarray,
                 T_table_cams: np.ndarray) -> Path:
    """``camK.npy``, ``camera_poses.npy`` (``T_cam0_cami``) and ``cam0_wrt_table.npy`` from the (n, 4, 4)
    camera poses of the scene's images in the table frame."""
    d = scene_dir(root, scene_id) / camera
    d.mkdir(parents=True, exist_ok=True)
    T = np.asarray(T_table_cams, dtype=np.float64).reshape(-1, 4, 4)
    np.save(d / "camK.npy", np.asarray(intrinsics, dtype=np.float64))
    np.save(d / "cam0_wrt_table.npy", T[0])
    np.save(d / "camera_poses.npy", np.linalg.inv(T[0]) @ T)
    return d


def annotation_xml(object_ids: tuple[int, ...], object_names: tuple[str, ...], T_cam_obj: np.ndarray) -> str:
    """The ``annotations/%04d.xml`` text: one ``<obj>`` per object, children in GraspNet's order."""
    top = ET.Element("scene")
    for obj_id, name, T in zip(object_ids, object_names, np.asarray(T_cam_obj, dtype=np.float64)):
        obj = ET.SubElement(top, "obj")
        q = Rotation.from_matrix(T[:3, :3]).as_quat(scalar_first=True)
        w, x, y, z = q if q[0] >= 0 else -q  # the same rotation, written with w >= 0
        for tag, text in (("obj_id", str(int(obj_id))), ("obj_name", name),
                          ("obj_path", f"models/{int(obj_id):03d}/nontextured.ply"),
                          ("pos_in_world", " ".join(f"{v:.9g}" for v in T[:3, 3])),
                          ("ori_in_world", " ".join(f"{v:.9g}" for v in (w, x, y, z)))):
            ET.SubElement(obj, tag).text = text
    pretty = xml.dom.minidom.parseString(ET.tostring(top)).toprettyxml(indent="    ")
    return "".join(line for line in pretty.splitlines(True) if line.strip())


def depth_png(depth: np.ndarray) -> np.ndarray:
    """Metric depth [m] → GraspNet's uint16 millimetres (rounded; 0 stays "no return")."""
    mm = np.rint(np.nan_to_num(np.asarray(depth, dtype=np.float64), nan=0.0) * DEPTH_SCALE)
    return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)


def write_image(root: str | Path, scene_id: int, camera: str, ann_id: int, image: GraspNetImage) -> Path:
    """rgb / depth / label PNGs, ``meta/%04d.mat`` and ``annotations/%04d.xml`` of one image."""
    d = scene_dir(root, scene_id) / camera
    for sub in ("rgb", "depth", "label", "meta", "annotations"):
        (d / sub).mkdir(parents=True, exist_ok=True)
    name = f"{int(ann_id):04d}"
    label = np.asarray(image.object_mask, dtype=np.int64) + 1  # 0 = background, k = object id k − 1
    label_dtype = np.uint8 if label.max(initial=0) <= np.iinfo(np.uint8).max else np.uint16
    cv2.imwrite(str(d / "rgb" / f"{name}.png"), np.ascontiguousarray(np.asarray(image.rgb, np.uint8)[:, :, ::-1]))
    cv2.imwrite(str(d / "depth" / f"{name}.png"), depth_png(image.depth))
    cv2.imwrite(str(d / "label" / f"{name}.png"), label.astype(label_dtype))
    poses = np.asarray(image.T_cam_obj, dtype=np.float64).reshape(-1, 4, 4)
    savemat(str(d / "meta" / f"{name}.mat"), {
        "cls_indexes": np.asarray(image.object_ids, dtype=np.int64).reshape(1, -1) + 1,
        "poses": poses[:, :3, :].transpose(1, 2, 0).astype(np.float32),
        "intrinsic_matrix": np.asarray(image.intrinsics, dtype=np.float64),
        "factor_depth": np.array([[DEPTH_SCALE]]),
    })
    (d / "annotations" / f"{name}.xml").write_text(annotation_xml(image.object_ids, image.object_names, poses))
    return d
