"""Content-addressed cache for derived data (CoACD hulls, SDFs, grasp labels, training sets).

A cache entry is keyed by the sha256 of its inputs and parameters and lives under
``$GRASPFOM_CACHE`` (default ``~/.cache/graspfom``) as ``<kind>/<key>.npz``. Writes are atomic
(temp file in the same folder, then ``os.replace``), so a killed process never leaves half a file.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import numpy.typing as npt

from graspfom.errors import CacheError


#: (``$GRASPFOM_CACHE``, ``$HOME``) → the cache folder they name: a scene build asks for it once per mesh part
#: (hundreds per reset), and building the path each time cost ~25 ms of a reset.
_roots: dict[tuple[str | None, str | None], Path] = {}


def cache_root() -> Path:
    """The cache folder: ``$GRASPFOM_CACHE`` or ``~/.cache/graspfom``."""
    key = (os.environ.get("GRASPFOM_CACHE"), os.environ.get("HOME"))
    root = _roots.get(key)
    if root is None:
        root = _roots[key] = Path(key[0] or Path.home() / ".cache" / "graspfom")
    return root


def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float):
        return repr(value)
    return value


#: Mantissa bits kept by :func:`quantized` (~9 significant digits; float64 carries 52).
KEY_MANTISSA_BITS = 30


#: Magnitudes below this count as 0 in keys (SI units: a picometre, 1e-12 kg m²): a centre of mass that is 0
#: by symmetry comes out of a sum as ±1e-18.
KEY_ZERO = 1e-12


def quantized(values: npt.ArrayLike, bits: int = KEY_MANTISSA_BITS) -> np.ndarray:
    """float64 ``values`` rounded to ``bits`` mantissa bits (magnitudes below :data:`KEY_ZERO` to 0), for keys
    of computed quantities.

    Mass properties and other sums over a mesh differ in their last bits between numpy builds (summation
    order, SIMD); rounded to ~9 significant digits they key the same on every machine while any change a
    physics engine could tell apart (1e-9 relative) still changes the key.
    """
    a = np.asarray(values, dtype=np.float64)
    mantissa, exponent = np.frexp(np.where(np.abs(a) < KEY_ZERO, 0.0, a))
    return np.ldexp(np.round(mantissa * 2.0**bits) / 2.0**bits, exponent)


def cache_key(*parts: bytes | str | Mapping | np.ndarray) -> str:
    """sha256 hex digest of the parts: bytes, strings, JSON-able mappings or arrays (dtype+shape+bytes)."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            data = np.ascontiguousarray(part)
            h.update(f"ndarray:{data.dtype.str}:{data.shape}".encode())
            h.update(data.tobytes())
        elif isinstance(part, bytes):
            h.update(b"bytes:" + part)
        elif isinstance(part, str):
            h.update(b"str:" + part.encode())
        else:
            h.update(b"json:" + json.dumps(_canonical(part), sort_keys=True).encode())
        h.update(b"\x00")
    return h.hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` atomically (creating parent folders)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_npz(path: Path, arrays: Mapping[str, np.ndarray], key: str, compress: bool = True) -> None:
    """Atomically stores ``arrays`` plus the cache ``key`` they were built for; ``compress``: zip-deflated (shipped
    data, which the repository holds) or stored as they are (the user's cache, read by every worker: an SDF grid
    does not compress, and inflating 23 of them cost a worker 0.26 s against 0.05 s)."""
    import io

    buf = io.BytesIO()
    write = np.savez_compressed if compress else np.savez
    write(buf, __cache_key__=np.array(key), **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buf.getvalue())


def _is_compressed(path: Path) -> bool:
    """Whether any member of the npz file ``path`` is zip-deflated."""
    import zipfile

    with zipfile.ZipFile(path) as z:
        return any(info.compress_type != zipfile.ZIP_STORED for info in z.infolist())


def load_npz(path: Path, key: str) -> dict[str, np.ndarray] | None:
    """Loads an entry written by :func:`save_npz`.

    Returns None when the file is absent. Raises :class:`CacheError` when it is unreadable or was built
    for another key (callers rebuild and overwrite).
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as e:  # zip/npy corruption surfaces as many exception types
        raise CacheError(f"cache file {path} is unreadable ({type(e).__name__}: {e}); it will be rebuilt") from e
    stored = str(data.pop("__cache_key__", ""))
    if stored != key:
        raise CacheError(f"cache file {path} was built for key {stored[:12]}…, expected {key[:12]}…")
    return data


def cached_npz(kind: str, key: str, build: Callable[[], Mapping[str, np.ndarray]], root: Path | None = None
               ) -> tuple[dict[str, np.ndarray], bool]:
    """Returns ``(arrays, hit)``: the cached entry for (kind, key), building and storing it on a miss.

    ``build()`` must return a mapping of arrays. A corrupt or mismatched file counts as a miss and is
    overwritten. Entries are stored uncompressed (fast to read); one written compressed by an earlier release is
    rewritten uncompressed when it is first read (same arrays).
    """
    path = (root or cache_root()) / kind / f"{key}.npz"
    try:
        data = load_npz(path, key)
    except CacheError:
        data = None
    if data is not None:
        try:
            if _is_compressed(path):
                save_npz(path, data, key, compress=False)
        except OSError:  # a read-only or shared cache keeps its compressed entry
            pass
        return data, True
    data = {k: np.asarray(v) for k, v in build().items()}
    save_npz(path, data, key, compress=False)
    return data, False
