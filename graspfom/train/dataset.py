"""The training-set format (sharded npz + ``manifest.json``) and its reader (numpy and json; the per-point
targets are :class:`graspfom.model.targets.PointTargets`).

A dataset folder holds ``manifest.json`` and shards ``shard-00000.npz``, ... . One *sample* is one
object seen in one camera view. Frames: every geometric array is in that view's camera frame (OpenCV,
metres). Per shard, with M samples, P = total points, Q occupancy samples per sample, A anchor poses:

=================  ==================  =================================================================
points, normals    (P, 3) float32      observed object points and unit normals (towards the camera)
rgb                (P, 3) uint8        their colours
graspness          (P,) float32        s_i (see :mod:`graspfom.model.targets`)
quality            (P,) float32        q_i
affordance         (P,) float32        a_i
positive           (P,) bool           Ω⁺ (at least one valid, scene-collision-free grasp)
pose               (P, 7) float32      x0_i, canonical normalised [6-D rotation, depth] (0 off Ω⁺)
point_offsets      (M + 1,) int64      sample j owns rows point_offsets[j]:point_offsets[j+1]
occ_points         (M, Q, 3) float32   full-shape occupancy samples
occ_labels         (M, Q) uint8        1 inside the true mesh, 0 outside
anchor_poses       (A, 7) float32      normalised poses of valid candidates (the anchor bank's input)
anchor_offsets     (M + 1,) int64      sample j owns anchor rows anchor_offsets[j]:anchor_offsets[j+1]
view               (M,) int64          view index in the dataset
object_id          (M,) int64          GraspNet id (-1 if none)
name               (M,) str            object name
T_cam_obj          (M, 4, 4) float64   object pose (file frame) in the camera frame
=================  ==================  =================================================================

``manifest.json``: ``{"format": FORMAT, "params": {...}, "params_hash": str, "views": int,
"shards": [{"file", "sha256", "views": [first, stop], "samples"}]}``. The dataset hash
(:attr:`ObjectViewDataset.data_hash`) is the sha256 of the params hash and every shard's sha256, so it
changes whenever any shard's bytes change.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspfom.errors import CacheError
from graspfom.model.targets import PointTargets

FORMAT = "graspfom-objviews-v1"
MANIFEST = "manifest.json"
POINT_FIELDS = ("points", "normals", "rgb", "graspness", "quality", "affordance", "positive", "pose")
_DTYPES = {"points": np.float32, "normals": np.float32, "rgb": np.uint8, "graspness": np.float32,
           "quality": np.float32, "affordance": np.float32, "positive": np.bool_, "pose": np.float32}


class DatasetError(CacheError):
    """A dataset folder is missing, incomplete, corrupt or of another format."""


@dataclass(frozen=True)
class ObjectSample(PointTargets):
    """One object in one view: its observed points and their :class:`PointTargets` (graspness, quality,
    affordance, positive, pose, occupancy), shapes as in the module table, n = its number of points."""

    points: np.ndarray
    normals: np.ndarray
    rgb: np.ndarray
    anchor_poses: np.ndarray
    view: int
    object_id: int
    name: str
    T_cam_obj: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.points)
        for name in POINT_FIELDS:
            arr = getattr(self, name)
            if len(arr) != n:
                raise ValueError(f"ObjectSample.{name} has {len(arr)} rows, `points` has {n}")
        if self.pose.shape != (n, 7) or self.anchor_poses.ndim != 2 or self.anchor_poses.shape[1] != 7:
            raise ValueError(f"ObjectSample.pose must be ({n}, 7) and anchor_poses (A, 7), got {self.pose.shape} "
                             f"and {self.anchor_poses.shape}")
        if self.occ_points.ndim != 2 or self.occ_points.shape[1] != 3 or len(self.occ_labels) != len(self.occ_points):
            raise ValueError(f"ObjectSample.occ_points must be (Q, 3) with (Q,) occ_labels, got "
                             f"{self.occ_points.shape} and {self.occ_labels.shape}")


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_shard(path: str | os.PathLike[str], samples: Sequence[ObjectSample]) -> str:
    """Writes samples (all with the same Q) as one shard (a deflated ``.npz``, byte-reproducible) atomically;
    returns the file's sha256."""
    if not samples:
        raise ValueError("write_shard needs at least one sample")
    q = {len(s.occ_points) for s in samples}
    if len(q) != 1:
        raise ValueError(f"all samples of a shard need the same number of occupancy samples, got {sorted(q)}")
    arrays: dict[str, np.ndarray] = {
        name: np.concatenate([np.asarray(getattr(s, name)) for s in samples]).astype(_DTYPES[name])
        for name in POINT_FIELDS
    }
    arrays["point_offsets"] = np.cumsum([0] + [len(s.points) for s in samples]).astype(np.int64)
    arrays["occ_points"] = np.stack([s.occ_points for s in samples]).astype(np.float32)
    arrays["occ_labels"] = np.stack([s.occ_labels for s in samples]).astype(np.uint8)
    arrays["anchor_poses"] = np.concatenate([s.anchor_poses for s in samples]).astype(np.float32).reshape(-1, 7)
    arrays["anchor_offsets"] = np.cumsum([0] + [len(s.anchor_poses) for s in samples]).astype(np.int64)
    arrays["view"] = np.array([s.view for s in samples], dtype=np.int64)
    arrays["object_id"] = np.array([s.object_id for s in samples], dtype=np.int64)
    arrays["name"] = np.array([s.name for s in samples], dtype=np.str_)
    arrays["T_cam_obj"] = np.stack([s.T_cam_obj for s in samples]).astype(np.float64)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, value in arrays.items():  # fixed timestamps: the same samples give the same bytes
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(value), allow_pickle=False)
    data = buf.getvalue()
    _atomic_write(Path(path), data)
    return hashlib.sha256(data).hexdigest()


def write_manifest(root: str | os.PathLike[str], manifest: dict[str, Any]) -> None:
    """Writes ``manifest.json`` atomically (``format`` is filled in)."""
    body = dict(manifest, format=FORMAT)
    _atomic_write(Path(root) / MANIFEST, json.dumps(body, indent=1, sort_keys=True).encode())


def read_manifest(root: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest of a dataset folder; raises :class:`DatasetError` naming the problem."""
    path = Path(root) / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise DatasetError(f"{path} does not exist; generate the data with `python -m benchmarks.datagen "
                           f"--out {root}`") from err
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path} is not valid JSON: {err}") from err
    if manifest.get("format") != FORMAT:
        raise DatasetError(f"{path} has format {manifest.get('format')!r}; this reader reads {FORMAT!r}")
    return manifest


def _load_shard(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError) as err:
        raise DatasetError(f"shard {path} is corrupt: {err}") from err


class ObjectViewDataset:
    """All samples of a dataset folder, in memory (shards are small: ~1 MB per 10 views).

    Args:
        root: the dataset folder.
        verify: check every shard's sha256 against the manifest (default on).
        views: keep only samples whose view index is in this collection (e.g. a train/val split).

    Raises:
        DatasetError: no manifest, another format, a missing/corrupt shard or a hash mismatch.
    """

    def __init__(self, root: str | os.PathLike[str], verify: bool = True, views: Sequence[int] | None = None) -> None:
        self.root = Path(root)
        self.manifest = read_manifest(self.root)
        if not self.manifest.get("shards"):
            raise DatasetError(f"{self.root / MANIFEST} lists no shards; the generation did not finish")
        self._shards: list[dict[str, np.ndarray]] = []
        for entry in self.manifest["shards"]:
            path = self.root / entry["file"]
            if not path.exists():
                raise DatasetError(f"shard {path} listed in the manifest is missing")
            if verify and _sha256_file(path) != entry["sha256"]:
                raise DatasetError(f"shard {path} has sha256 {_sha256_file(path)}, the manifest says {entry['sha256']}")
            self._shards.append(_load_shard(path))
        keep = None if views is None else set(int(v) for v in views)
        self._index = [(s, j) for s, shard in enumerate(self._shards) for j in range(len(shard["view"]))
                       if keep is None or int(shard["view"][j]) in keep]
        digest = hashlib.sha256(self.manifest.get("params_hash", "").encode())
        for entry in self.manifest["shards"]:
            digest.update(entry["sha256"].encode())
        self.data_hash = digest.hexdigest()

    def __len__(self) -> int:
        return len(self._index)

    @property
    def view_ids(self) -> np.ndarray:
        """(M,) view index of every sample, in sample order."""
        return np.array([int(self._shards[s]["view"][j]) for s, j in self._index], dtype=np.int64)

    def __getitem__(self, i: int) -> ObjectSample:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample index {i} out of range for {len(self)} samples")
        s, j = self._index[i]
        sh = self._shards[s]
        p0, p1 = sh["point_offsets"][j], sh["point_offsets"][j + 1]
        a0, a1 = sh["anchor_offsets"][j], sh["anchor_offsets"][j + 1]
        return ObjectSample(
            **{name: sh[name][p0:p1] for name in POINT_FIELDS}, occ_points=sh["occ_points"][j],
            occ_labels=sh["occ_labels"][j], anchor_poses=sh["anchor_poses"][a0:a1], view=int(sh["view"][j]),
            object_id=int(sh["object_id"][j]), name=str(sh["name"][j]), T_cam_obj=sh["T_cam_obj"][j],
        )

    def anchor_targets(self) -> np.ndarray:
        """(A, 7) float64 pose targets of every kept sample (the input of ``fit_anchor_bank``)."""
        rows = [self._shards[s]["anchor_poses"][self._shards[s]["anchor_offsets"][j]:
                                                self._shards[s]["anchor_offsets"][j + 1]] for s, j in self._index]
        return np.concatenate(rows).astype(np.float64) if rows else np.zeros((0, 7))
