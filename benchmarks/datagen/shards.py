"""Writing a sharded training set (the format of :mod:`graspfom.train.dataset`), resumable shard by shard.

Shared by the producers of :mod:`benchmarks.datagen.sim_views` (rendered sim views) and
:mod:`benchmarks.datagen.graspnet` (GraspNet-1B images).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Iterator

from graspfom.errors import ConfigError
from graspfom.train.dataset import ObjectSample, read_manifest, write_manifest, write_shard

#: Maps the shards to do, ``[(first, stop), ...]``, to ``((first, stop), samples)`` as they finish.
ShardMap = Callable[[list[tuple[int, int]]], Iterator[tuple[tuple[int, int], list[ObjectSample]]]]


def build_dataset(root: Path, params: dict[str, Any], params_hash: str, bounds: list[tuple[int, int]],
                  produce: Callable[[int], list[ObjectSample]], progress: bool = True,
                  budget_s: float | None = None, produce_shards: ShardMap | None = None) -> Path:
    """Writes one shard per ``(first, stop)`` view range with ``produce(view)``'s samples, resuming at the
    first missing shard; the manifest is rewritten after each shard (crash-safe). Ranges without any
    sample are listed under ``empty_views``. After each shard the measured seconds per view are printed;
    with ``budget_s`` no shard is started that would, at the mean shard time so far, end past the budget
    (the manifest then says ``complete: false`` and a rerun resumes).

    ``produce_shards`` (e.g. a process pool) maps the shards still to do to ``((first, stop), samples)`` in
    any order, instead of calling ``produce`` view by view here; the budget then stops at the first shard
    that finishes past it (the shards in flight are dropped, a rerun makes them).
    """
    shards: list[dict[str, Any]] = []
    empty: list[list[int]] = []
    if (root / "manifest.json").exists():
        manifest = read_manifest(root)
        if manifest.get("params_hash") != params_hash:
            raise ConfigError(f"{root} holds a data set with other parameters ({manifest.get('params')}); "
                              f"choose another --out or delete it")
        shards = [s for s in manifest["shards"] if (root / s["file"]).exists()]
        empty = [list(v) for v in manifest.get("empty_views", [])]
    done = {tuple(s["views"]) for s in shards} | {tuple(v) for v in empty}
    todo = [b for b in bounds if b not in done]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=sum(b - a for a, b in todo), desc=f"datagen {root.name}", unit="view")

    def write() -> None:
        write_manifest(root, {"params": params, "params_hash": params_hash, "views": bounds[-1][1] if bounds else 0,
                              "complete": len(shards) + len(empty) == len(bounds), "shards": shards,
                              "empty_views": sorted(empty)})

    t_start, views_done = time.perf_counter(), 0

    def stop_for_budget() -> None:
        print(f"datagen {root.name}: budget of {budget_s:.0f} s reached after {views_done} views; rerun to resume",
              flush=True)

    def sequential(todo: list[tuple[int, int]]) -> Iterator[tuple[tuple[int, int], list[ObjectSample]]]:
        for first, stop in todo:
            elapsed = time.perf_counter() - t_start
            if budget_s is not None and views_done and elapsed + elapsed / views_done * (stop - first) > budget_s:
                stop_for_budget()
                return
            samples = []
            for view in range(first, stop):
                samples.extend(produce(view))
                if bar is not None:
                    bar.update(1)
            yield (first, stop), samples

    for (first, stop), samples in (produce_shards(todo) if produce_shards is not None else sequential(todo)):
        if produce_shards is not None and bar is not None:
            bar.update(stop - first)
        if samples:
            name = f"shard-{first:06d}.npz"
            shards.append({"file": name, "sha256": write_shard(root / name, samples), "views": [first, stop],
                           "samples": len(samples)})
            shards.sort(key=lambda s: s["views"][0])
        else:
            empty.append([first, stop])
        write()
        views_done += stop - first
        print(f"datagen {root.name}: views {first}-{stop - 1} done, {(time.perf_counter() - t_start) / views_done:.2f} "
              f"s per view (mean over {views_done} views this run)", flush=True)
        if produce_shards is not None and budget_s is not None and time.perf_counter() - t_start > budget_s:
            stop_for_budget()
            break
    if bar is not None:
        bar.close()
    if not todo:
        write()
    return root
