"""The golden AP scene of ``graspnet-eval-spec.md`` §3.9, written in GraspNet-1B's on-disk layout.

Two spheres (r = 0.02 m at camera (0, 0, 0.48); r = 0.03 m at (0.1, 0, 0.47)) on a table whose top is
the plane z = 0.5 of the camera (camera 0.5 m above it, looking down); analytic SDFs (|p| − r) at 1.5 mm
resolution with 20 mm padding. Five predictions per image; official graspnetAPI gives AP 0.159968213533.
Used by the tests, the CLI test and ``benchmarks/ap_speed.py`` (which runs graspnetAPI on the same root).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from graspfom.grasp.sdf import SdfGrid

if TYPE_CHECKING:
    import trimesh

GOLDEN_AP = 0.159968213533
GOLDEN_SCENE = 100
SPHERES: tuple[tuple[int, float, tuple[float, float, float]], ...] = (
    (0, 0.02, (0.0, 0.0, 0.48)),
    (1, 0.03, (0.1, 0.0, 0.47)),
)
#: cam0_wrt_table: the camera 0.5 m above the table top, optical axis pointing down.
T_TABLE_CAM = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0.5], [0, 0, 0, 1.0]])
#: Approach +z_cam, closing +x_cam.
R_DOWN = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])


def sphere_sdf(radius: float, resolution: float = 0.0015, padding: float = 0.02) -> SdfGrid:
    """Analytic SDF |p| − r of a sphere centred at the object origin."""
    origin = -(radius + padding)
    n = int(np.ceil(2 * (radius + padding) / resolution)) + 1
    ax = origin + resolution * np.arange(n)
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    return SdfGrid(np.sqrt(X**2 + Y**2 + Z**2) - radius, np.full(3, origin), resolution)


def sphere_mesh(radius: float) -> "trimesh.Trimesh":
    """trimesh icosphere (2562 vertices) of the given radius [m]."""
    import trimesh

    return trimesh.creation.icosphere(subdivisions=4, radius=radius)


def golden_predictions() -> np.ndarray:
    """(5, 17) the five camera-frame predictions of every golden image."""
    rows = [(0.9, 0.05, 0.02, (0.0, 0.0, 0.46)), (0.8, 0.05, 0.02, (0.0, 0.01, 0.46)),
            (0.7, 0.08, 0.03, (0.1, 0.0, 0.44)), (0.6, 0.08, 0.02, (0.1, 0.0, 0.44)),
            (0.5, 0.05, 0.02, (0.0, 0.1, 0.46))]
    out = np.zeros((len(rows), 17))
    for i, (score, width, depth, t) in enumerate(rows):
        out[i, :4] = (score, width, 0.02, depth)
        out[i, 4:13] = R_DOWN.reshape(-1)
        out[i, 13:16] = t
        out[i, 16] = -1
    return out


def _annotation_xml(objects: list[tuple[int, tuple[float, float, float]]]) -> str:
    parts = ["<scene>"]
    for obj_id, pos in objects:
        parts.append(
            f"<obj><obj_id>{obj_id}</obj_id><obj_name>{obj_id:03d}.ply</obj_name>"
            f"<obj_path>models/{obj_id:03d}/nontextured.ply</obj_path>"
            f"<pos_in_world>{pos[0]!r} {pos[1]!r} {pos[2]!r}</pos_in_world>"
            f"<ori_in_world>1.0 0.0 0.0 0.0</ori_in_world></obj>")
    parts.append("</scene>")
    return "\n".join(parts) + "\n"


def write_golden_root(root: str | Path, n_images: int = 256, cameras: tuple[str, ...] = ("realsense",),
                      spheres: tuple[tuple[int, float, tuple[float, float, float]], ...] = SPHERES,
                      scene_id: int = GOLDEN_SCENE) -> Path:
    """Writes models/, scenes/scene_0100/<camera>/ (annotations, poses, camK) for the golden scene.

    ``spheres`` (object id, radius [m], camera-frame centre [m]) replaces the golden pair, for other fixtures.
    """
    root = Path(root)
    for obj_id, radius, _ in spheres:
        d = root / "models" / f"{obj_id:03d}"
        d.mkdir(parents=True, exist_ok=True)
        mesh = sphere_mesh(radius)
        mesh.export(d / "nontextured.ply")
        mesh.export(d / "textured.obj")
        sphere_sdf(radius).write_dexnet(d / "textured.sdf")
    scene = root / "scenes" / f"scene_{scene_id:04d}"
    scene.mkdir(parents=True, exist_ok=True)
    (scene / "object_id_list.txt").write_text("".join(f"{i}\n" for i, _, _ in spheres))
    xml = _annotation_xml([(i, c) for i, _, c in spheres])
    K = np.array([[927.17, 0, 651.32], [0, 927.37, 349.62], [0, 0, 1.0]])
    for cam in cameras:
        cam_dir = scene / cam
        (cam_dir / "annotations").mkdir(parents=True, exist_ok=True)
        for ann in range(n_images):
            (cam_dir / "annotations" / f"{ann:04d}.xml").write_text(xml)
        np.save(cam_dir / "camera_poses.npy", np.tile(np.eye(4), (n_images, 1, 1)))
        np.save(cam_dir / "cam0_wrt_table.npy", T_TABLE_CAM)
        np.save(cam_dir / "camK.npy", K)
    return root


def write_golden_dump(dump: str | Path, n_images: int = 256, camera: str = "realsense",
                      predictions: np.ndarray | None = None, scene_id: int = GOLDEN_SCENE) -> Path:
    """Writes ``dump/scene_%04d/<camera>/%04d.npy`` (the golden predictions unless given)."""
    d = Path(dump) / f"scene_{scene_id:04d}" / camera
    d.mkdir(parents=True, exist_ok=True)
    rows = golden_predictions() if predictions is None else predictions
    for ann in range(n_images):
        np.save(d / f"{ann:04d}.npy", rows)
    return Path(dump)
