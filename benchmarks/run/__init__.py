"""The sweep engine: N closed-loop episodes of one env + policy, resumable, on local processes or Ray.

Modules: ``sweep`` (:class:`SweepConfig`, :func:`run_sweep`), ``episode`` (one episode → its rows),
``rows`` (the typed attempt and episode rows), ``records`` (the crash-safe run folder), ``offline``
(the per-observation offline-metrics hook), ``local_backend`` (worker processes), ``ray_backend``,
``presets`` (protocol presets of ``--preset``).
"""
