"""Training-data production for :mod:`graspfom.train` (not benchmarking): rendered sim views and
GraspNet-1B images → dataset shards, and the held-out validation of a checkpoint.

    python -m benchmarks.datagen.prebuild --views 4000 --workers 2                  # objects' labels, both cores
    python -m benchmarks.datagen --out data/sim --views 4000 --seed 0               # = benchmarks.datagen.sim_views
    python -m benchmarks.datagen.graspnet --root /data/graspnet --out data/gn --scenes 0-99
    python -m benchmarks.datagen.train_eval --checkpoint assets/data/checkpoints/graspfom-S.pt

Modules: ``config`` (:class:`DatagenConfig`), ``scenes`` (what each view shows and its env), ``executable``
(which label candidates an attempt can carry out), ``targets`` (per-object targets), ``shards`` (the resumable
shard writer), ``sim_views`` (rendered views), ``prebuild`` (objects' hulls, SDFs and labels ahead of a run),
``graspnet`` (GraspNet-1B images), ``train_eval``. This
package may import envs and below (and the offline metrics and policies of ``benchmarks``), never the
sweep engine ``benchmarks.run``.
"""
