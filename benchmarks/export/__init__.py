"""Export of sim scenes as a GraspNet-1B-layout dataset (``python -m benchmarks.cli export``).

* :mod:`benchmarks.export.graspnet_layout` — writing GraspNet-1B's files (images, meta, XML poses,
  camera poses, models with SDFs), read back by :mod:`assets.graspnet_dataset`.
* :mod:`benchmarks.export.sim_scenes` — the first observation of each episode of a seed, as scenes.
"""

from benchmarks.export.sim_scenes import ExportConfig, export_object_ids, export_scenes

__all__ = ["ExportConfig", "export_object_ids", "export_scenes"]
