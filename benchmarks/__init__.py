"""Benchmarking on top of the envs: ``metrics`` (offline AP, reconstruction), ``policies``, ``run`` (the
sweep engine and its backends), ``analysis`` (summaries, reports, videos), ``speed`` (figure scripts),
``datagen`` (training-data production), and the ``graspfom-bench`` CLI (``cli``)."""
