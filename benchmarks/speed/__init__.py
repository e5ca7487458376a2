"""Scripts that print the speed figures of the README (``python -m benchmarks.speed.<name>``).

``sim_speed``, ``env_speed``, ``sweep_speed``, ``model_speed``, ``ap_speed``, ``annotate_speed``,
``asset_stats``, ``remote_speed``. Speed is measured here, never asserted; nothing imports these modules.
"""
