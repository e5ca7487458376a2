"""Training-data production for :mod:`graspfom.train` (not benchmarking): rendered sim views and
GraspNet-1B images → dataset shards, and the held-out validation of a checkpoint.

    python -m benchmarks.datagen --out data/sim-seen --views 200 --seed 0          # = benchmarks.datagen.sim_views
    python -m benchmarks.datagen.graspnet --root /data/graspnet --out data/gn --scenes 0-99
    python -m benchmarks.datagen.train_eval --checkpoint assets/data/checkpoints/graspfom-S.pt

Modules: ``config`` (:class:`DatagenConfig`), ``targets`` (per-object targets), ``shards`` (the resumable
shard writer), ``sim_views`` (rendered views), ``graspnet`` (GraspNet-1B images), ``train_eval``. This
package may import envs and below (and the offline metrics and policies of ``benchmarks``), never the
sweep engine ``benchmarks.run``.
"""
