"""The parameters of a rendered training set (:mod:`benchmarks.datagen.sim_views`), all part of its cache hash."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from assets.cache import cache_key
from graspfom.errors import ConfigError
from graspfom.grasp.annotate import AnnotatorConfig
from graspfom.model import MODEL_PRESETS
from graspfom.validation import check_choice, check_int, check_number

DATAGEN_VERSION = "datagen-v1"
SCENES = ("pile", "packed")
CAMERA_MODES = ("jitter", "cycle")
HANDS = ("physical", "graspnet")
GRASPNESS_MODES = ("global", "object")
POSE_TIES = ("deeper", "random")
OCCUPANCY_LABELS = ("exact", "sdf")
#: Fields added after v1 and their v1 behaviour: a field enters the parameter hash only when it differs from
#: this value, so a v1 data set keeps its hash (and folder) under this code.
LEGACY_VALUES = {"label_views": 300, "label_points": 400, "scenes": ("pile",), "procedural_fraction": 0.0,
                 "procedural_seeds": 6, "noise_fraction": 0.0, "camera": "cycle", "camera_jitter": 0.04,
                 "target_jitter": 0.03, "hand": "graspnet", "physical_labels": False, "graspness": "object",
                 "graspness_scale": 0.004, "pose_tests": 2, "fraction_tests": 1, "pose_ties": "random",
                 "occupancy": "sdf", "thin_samples": 0, "thin_sigma": 0.0025,
                 "occupancy_dilation": 0.0}


@dataclass(frozen=True)
class DatagenConfig:
    """Data-set parameters (all enter the cache hash).

    Attributes:
        object_set: object-set string for the env (``"ycb:seen"``). objects: fixed names or None (sample).
        views: number of rendered views; seed: the env seed (view k = episode k).
        num_objects: objects per scene. width, height: camera resolution [px].
        cameras: distinct camera poses cycled over views with ``camera="cycle"`` (:func:`camera_poses`).
        robot: env robot ("floating" renders fastest; the robot is masked out either way). The positives are
            judged for the Panda (its reach) with ``hand="physical"`` whatever renders them.
        min_points, max_points: pixels an object needs to be kept / points stored per sample.
        num_occupancy: occupancy samples per sample. surface_sigma: near-surface noise [m].
        cube_margin: factor on the latent cube side for the uniform occupancy samples.
        label_radius: largest distance [m] from an observed point to the label point it takes targets from.
        anchor_poses: valid candidate poses kept per sample for the anchor bank.
        views_per_shard: views per shard file. preset: model preset whose normalisation the cube follows.
        label_views, label_points: the annotator's approach views and grasp-point cap
            (:class:`graspfom.grasp.annotate.AnnotatorConfig` ``num_views`` / ``max_points``).
        scenes: scene types cycled over views: "pile" (``GraspFoM-Clutter-v0``), "packed" (``GraspFoM-Packed-v0``).
        procedural_fraction: share of views whose objects come from ``procedural:<s>`` instead of ``object_set``,
            s one of ``procedural_seeds`` seeds (1..procedural_seeds) — each seed is a set of 8 new shapes.
        noise_fraction: share of views rendered with GIGA-style depth noise (``sim.DepthNoise()``).
        camera: "jitter" — every view's camera is the env's default one with its eye moved by N(0, camera_jitter²)
            per axis and its look-at target by N(0, target_jitter²) [m]; "cycle" — ``cameras`` fixed poses (v1).
        hand: which candidates are positives: "physical" — executable by the attempt
            (:mod:`benchmarks.datagen.executable`: physical swept hand free of every object and the table, in the
            Panda's reach); "graspnet" — free of the other objects for the GraspNet box hand and of the table (v1).
        physical_labels: drop label grasps that failed physically (the physics-validated labels, where built).
        graspness: "global" — s_i = min(executable fraction / graspness_scale, 1), comparable across objects
            (an occluded, hard object scores lower); "object" — divided by the object's largest fraction (v1).
        pose_tests, fraction_tests: candidates per label point tested with the physical hand (executable).
        pose_ties: which of a label point's equally good candidates the physical hand tests first for its pose
            target: "deeper" (the deepest, as the "graspnet" hand's targets) or "random" (data sets made before
            this field, e.g. wave 2's 4000 views; their pose targets came out shallower).
        occupancy: how the prior's occupancy samples are labelled: "exact" — inside the object's mesh
            (:func:`assets.sdf.inside_mesh`: the SDF's sign away from the surface, the closest triangle's side
            within two cells of it), on the float32 points the shard stores; "sdf" — the 2 mm SDF's sign
            everywhere (data sets made before this field): it reads the inside of walls thinner than a cell as
            outside — 94 % of the bowl's inside samples at ``surface_sigma`` = 1 cm, 9 % of the mug's.
        thin_samples, thin_sigma: occupancy samples added per sample within ~``thin_sigma`` [m] of the true surface
            (surface samples moved by N(0, thin_sigma²) per axis), after the ``num_occupancy`` above, from their own
            stream (the ``occupancy`` stream of the view's :class:`graspfom.seeding.EpisodeStreams`, keyed by the
            sample's index in its view): every other draw of the view is unchanged. At 1 cm only ~12 % of the near
            samples fall inside a 3 mm wall (the bowl's, the cups'): the prior learnt such walls as empty. 0: none
            (data sets made before these fields).
        occupancy_dilation: the occupancy samples are labelled against the object grown by this much [m] — inside
            it or closer than this to its surface (``occupancy="exact"``: the closest triangle's distance; "sdf": the
            SDF below it). A wall thinner than the latent resolves (the bowl's 1 mm in its ~25 cm cube) is learnt
            as empty; grown by 1.5 mm it is 4 mm thick (the shipped checkpoint's data; wave 4's 2.5 mm completed
            more material than is there around thin, flat objects). The model trained on it shrinks its meshes
            back by the same amount (``ModelConfig.occupancy_dilation``, which the trainer takes from the data).
            0: the object itself (data sets made before this field).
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
    scenes: tuple[str, ...] = SCENES
    procedural_fraction: float = 0.5
    procedural_seeds: int = 6
    noise_fraction: float = 0.5
    camera: str = "jitter"
    camera_jitter: float = 0.04
    target_jitter: float = 0.03
    hand: str = "physical"
    physical_labels: bool = True
    graspness: str = "global"
    graspness_scale: float = 0.004
    pose_tests: int = 2
    fraction_tests: int = 1
    pose_ties: str = "deeper"
    occupancy: str = "exact"
    thin_samples: int = 1024
    thin_sigma: float = 0.0025
    occupancy_dilation: float = 0.0015

    def __post_init__(self) -> None:
        for name in ("views", "num_objects", "cameras", "min_points", "max_points", "num_occupancy", "anchor_poses",
                     "views_per_shard", "label_views", "label_points", "procedural_seeds", "pose_tests"):
            check_int("DatagenConfig", name, getattr(self, name), minimum=1)
        check_int("DatagenConfig", "fraction_tests", self.fraction_tests, minimum=0)
        check_int("DatagenConfig", "thin_samples", self.thin_samples, minimum=0)
        check_number("DatagenConfig", "thin_sigma", self.thin_sigma, 0.0, 0.02)
        check_number("DatagenConfig", "occupancy_dilation", self.occupancy_dilation, 0.0, 0.004, low_inclusive=True)
        check_choice("DatagenConfig", "preset", self.preset, tuple(sorted(MODEL_PRESETS)))
        check_number("DatagenConfig", "label_radius", self.label_radius, 0.0, 0.1)
        for name in ("procedural_fraction", "noise_fraction"):
            check_number("DatagenConfig", name, getattr(self, name), 0.0, 1.0, low_inclusive=True, high_inclusive=True)
        for name in ("camera_jitter", "target_jitter"):
            check_number("DatagenConfig", name, getattr(self, name), 0.0, 0.2, low_inclusive=True)
        check_number("DatagenConfig", "graspness_scale", self.graspness_scale, 0.0, 1.0, high_inclusive=True)
        check_choice("DatagenConfig", "camera", self.camera, CAMERA_MODES)
        check_choice("DatagenConfig", "hand", self.hand, HANDS)
        check_choice("DatagenConfig", "graspness", self.graspness, GRASPNESS_MODES)
        check_choice("DatagenConfig", "pose_ties", self.pose_ties, POSE_TIES)
        check_choice("DatagenConfig", "occupancy", self.occupancy, OCCUPANCY_LABELS)
        if not isinstance(self.physical_labels, bool):
            raise ConfigError(f"DatagenConfig.physical_labels must be a bool, got {self.physical_labels!r}")
        scenes = tuple(self.scenes)
        if not scenes or any(s not in SCENES for s in scenes):
            raise ConfigError(f"DatagenConfig.scenes must be a non-empty tuple of {SCENES}, got {self.scenes!r}")
        object.__setattr__(self, "scenes", scenes)
        if "ycb:novel" in self.object_set:
            raise ConfigError(f"DatagenConfig.object_set {self.object_set!r}: ycb:novel is held out for evaluation")
        if self.objects is not None:
            object.__setattr__(self, "objects", tuple(self.objects))

    def params_hash(self) -> str:
        """sha256 of the parameters; fields added after v1 (:data:`LEGACY_VALUES`) enter it only when they
        differ from their v1 value, so older data sets keep their hash."""
        params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()
                  if not (k in LEGACY_VALUES and v == LEGACY_VALUES[k])}
        return cache_key(DATAGEN_VERSION, params)

    def legacy(self) -> "DatagenConfig":
        """This config with every post-v1 behaviour at its v1 value (post-v1 parameters of v1 behaviour kept)."""
        defaults = {f.name: f.default for f in fields(self)}
        return replace(self, **{k: v for k, v in LEGACY_VALUES.items() if v != defaults[k]})

    def annotator(self) -> AnnotatorConfig:
        return AnnotatorConfig(num_views=self.label_views, max_points=self.label_points)
