"""Builds, before a data set is generated, what its views need of every object: hulls, SDF, surface samples
and the annotator's labels, one object per process (cached; the generator then only loads them).

    python -m benchmarks.datagen.prebuild --views 4000 --workers 2        # the same flags as benchmarks.datagen

A new procedural seed brings 8 new shapes, each a few minutes of CoACD and labelling on one core; building
them up front on both cores keeps that out of the (single-core) generation run. The object sets are those
the views' plans use (:func:`benchmarks.datagen.scenes.view_plan`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from benchmarks.datagen.config import DatagenConfig
from benchmarks.datagen.scenes import view_plan


def object_sets(cfg: DatagenConfig) -> list[str]:
    """The object-set strings the views of ``cfg`` use, in first-use order."""
    seen: dict[str, None] = {}
    for view in range(cfg.views):
        seen.setdefault(view_plan(cfg, view).object_set, None)
    return list(seen)


def _build_one(job: tuple[str, str, DatagenConfig]) -> tuple[str, float]:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from assets.sdf import object_grasp_labels, object_sdf, surface_samples
    from envs.objects import resolve_object_set

    spec, name, cfg = job
    t0 = time.perf_counter()
    asset = resolve_object_set(spec).get(name)
    asset.collision  # noqa: B018  (hulls are built with the asset)
    object_sdf(asset)
    surface_samples(asset)
    object_grasp_labels(asset, cfg.annotator(), progress=False)
    return f"{spec}/{name}", time.perf_counter() - t0


def prebuild(cfg: DatagenConfig, workers: int = 1) -> Iterator[tuple[str, float]]:
    """Builds every object of :func:`object_sets`, yielding (set/name, seconds) as each is done."""
    from envs.objects import resolve_object_set

    jobs = []
    for spec in object_sets(cfg):
        names = cfg.objects if cfg.objects is not None and spec == cfg.object_set else resolve_object_set(spec).names
        jobs.extend((spec, n, cfg) for n in names)
    if workers <= 1:
        yield from map(_build_one, jobs)
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        yield from pool.map(_build_one, jobs)


def main(argv: list[str] | None = None) -> int:
    from benchmarks.datagen.sim_views import config_from_args, config_parser

    parser = config_parser("python -m benchmarks.datagen.prebuild", __doc__.split("\n")[0])
    parser.add_argument("--workers", type=int, default=1)
    args = vars(parser.parse_args(argv))
    cfg = config_from_args(args)
    t0 = time.perf_counter()
    for name, seconds in prebuild(cfg, args["workers"]):
        print(f"{name}: {seconds:.1f} s", flush=True)
    print(f"prebuilt {len(object_sets(cfg))} object sets in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
