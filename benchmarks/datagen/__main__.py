"""``python -m benchmarks.datagen``: renders a training set (see :mod:`benchmarks.datagen.sim_views`)."""

from benchmarks.datagen.sim_views import main

if __name__ == "__main__":
    raise SystemExit(main())
