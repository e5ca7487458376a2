"""The parameters of a rendered training set (:mod:`benchmarks.datagen.sim_views`), all part of its cache hash."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from assets.cache import cache_key
from graspfom.grasp.annotate import AnnotatorConfig
from graspfom.model import MODEL_PRESETS
from graspfom.validation import check_choice, check_int, check_number

DATAGEN_VERSION = "datagen-v1"
LATER_FIELDS = ("label_views", "label_points")


@dataclass(frozen=True)
class DatagenConfig:
    """Data-set parameters (all enter the cache hash).

    Attributes:
        object_set: object-set string for the env (``"ycb:seen"``). objects: fixed names or None (sample).
        views: number of rendered views; seed: the env seed (view k = episode k).
        num_objects: objects per pile. width, height: camera resolution [px].
        cameras: distinct camera poses, cycled over views (:func:`camera_poses`).
        robot: env robot ("floating" renders fastest; the robot is masked out either way).
        min_points, max_points: pixels an object needs to be kept / points stored per sample.
        num_occupancy: occupancy samples per sample. surface_sigma: near-surface noise [m].
        cube_margin: factor on the latent cube side for the uniform occupancy samples.
        label_radius: largest distance [m] from an observed point to the label point it takes targets from.
        anchor_poses: valid candidate poses kept per sample for the anchor bank.
        views_per_shard: views per shard file. preset: model preset whose normalisation the cube follows.
        label_views, label_points: the annotator's approach views and grasp-point cap
            (:class:`graspfom.grasp.annotate.AnnotatorConfig` ``num_views`` / ``max_points``).
    """

    object_set: str = "ycb:seen"
    objects: tuple[str, ...] | None = None
    views: int = 100
    seed: int = 0
    num_objects: int = 5
    width: int = 320
    height: int = 240
    cameras: int = 4
    robot: str = "floating"
    min_points: int = 64
    max_points: int = 2048
    num_occupancy: int = 2048
    surface_sigma: float = 0.01
    cube_margin: float = 1.1
    label_radius: float = 0.015
    anchor_poses: int = 256
    views_per_shard: int = 10
    preset: str = "gfom-S"
    label_views: int = 300
    label_points: int = 400

    def __post_init__(self) -> None:
        for name in ("views", "num_objects", "cameras", "min_points", "max_points", "num_occupancy", "anchor_poses",
                     "views_per_shard", "label_views", "label_points"):
            check_int("DatagenConfig", name, getattr(self, name), minimum=1)
        check_choice("DatagenConfig", "preset", self.preset, tuple(sorted(MODEL_PRESETS)))
        check_number("DatagenConfig", "label_radius", self.label_radius, 0.0, 0.1)
        if self.objects is not None:
            object.__setattr__(self, "objects", tuple(self.objects))

    def params_hash(self) -> str:
        """sha256 of the parameters; fields added after v1 (:data:`LATER_FIELDS`) enter it only when they
        differ from their defaults, so older data sets keep their hash."""
        params = {k: v for k, v in asdict(self).items()
                  if not (k in LATER_FIELDS and v == DatagenConfig.__dataclass_fields__[k].default)}
        return cache_key(DATAGEN_VERSION, params)

    def annotator(self) -> AnnotatorConfig:
        return AnnotatorConfig(num_views=self.label_views, max_points=self.label_points)
