"""Process-level defaults that must be set before MuJoCo (or a numeric library) is first imported."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from typing import Iterator


def default_mujoco_gl() -> str | None:
    """Selects headless EGL rendering when nothing else was asked for.

    ``MUJOCO_GL`` is left alone when the user set it. On Linux without ``DISPLAY``/``WAYLAND_DISPLAY``
    it becomes ``egl`` (Mesa llvmpipe on CPU machines, the NVIDIA driver on GPU ones), so a user never
    has to know the variable exists. Returns the value in force.
    """
    if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux"):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL")


#: The thread pools a worker's libraries start — OpenMP (torch), OpenBLAS, MKL and Mesa's llvmpipe renderer,
#: each one thread per core by default — sized to one count (``WorkerSpec.torch_threads`` in sweeps) in every
#: worker unless the user set them: with a pool per core in each worker, two workers on two cores contend for both.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS")


@contextmanager
def worker_threads(threads: int) -> Iterator[None]:
    """Sets the unset :data:`THREAD_VARS` to ``threads`` while workers are started (they read them at start)."""
    added = [v for v in THREAD_VARS if v not in os.environ]
    for v in added:
        os.environ[v] = str(threads)
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)
