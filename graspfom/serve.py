"""Serve a grasp model to GraspFoM-Bench: the model side of ``--policy remote:HOST:PORT``.

Run it in the model's own environment (a CUDA torch, another Python, another machine). It needs only
numpy and pyzmq (``pip install numpy pyzmq``) and imports nothing else — no MuJoCo, no torch, no other
module of this project — so this one file may also be copied next to the model::

    from graspfom.serve import serve

    def policy(obs):                      # obs: the env's observation, dict of numpy arrays
        return my_model(obs["rgb"], obs["depth"], obs["intrinsics"])   # (N, 17) graspnetAPI rows

    serve(policy, host="0.0.0.0", port=5555)   # blocks; Ctrl-C (or PolicyServer.stop()) ends it

``policy`` is a callable ``policy(obs) -> rows``: an (N, 17) array of graspnetAPI rows
``[score, width, height, depth, R00..R22, tx, ty, tz, object_id]`` in the camera frame of ``obs``
(OpenCV, metres), best first — a graspnetAPI ``GraspGroup`` (``.grasp_group_array``) or an object with an
``.array`` of rows also works. It may return ``(rows, meshes)`` or ``{"rows": rows, "meshes": meshes}``
with ``meshes`` = mask label → ``(vertices (V, 3) [m, camera frame], faces (F, 3))`` so reconstruction
metrics score them; the dict form may also hold ``"collision_meshes"`` (same form): surfaces the hand must keep
clear of where they differ from the meshes (the approach filter tests them instead of that label's mesh). An object with that ``__call__`` may define ``reset(seed: int)``, called at the start
of every episode with that episode's policy seed. ``obs`` holds the env's own keys: ``rgb`` (H, W, 3)
uint8, ``depth`` (H, W) float32 [m], ``mask`` (H, W) int32 (0 = background, k = object slot k − 1),
``intrinsics`` (3, 3), ``T_world_cam`` (4, 4); extra cameras as ``obs["views"][name]``. The arrays are
read-only views of the received buffers (copy one to modify it).

Why ZeroMQ: one small, long-maintained dependency besides numpy (wheels for every platform); REQ/REP
gives request/reply framing, multipart messages carry arrays as raw buffers without copies, the sockets
reconnect by themselves, and the model's process needs no event loop.

Protocol, version :data:`PROTOCOL_VERSION` (ZeroMQ REQ in the benchmark, REP here; one request, one reply):

* Every message is multipart. Frame 0 is a UTF-8 JSON object (the header); frames 1..n are raw C-order
  array buffers, described in order by ``header["arrays"]`` = ``[{"name", "dtype", "shape"}, ...]``
  (``dtype`` a numpy dtype string such as ``"<f4"``; only bool, integer and float kinds). No array ever
  travels as a JSON list. Nested observation dicts travel flattened as ``"views/<name>/rgb"``.
* ``{"op": "hello", "protocol": 1, "client": TOKEN}`` → ``{"op": "hello", "protocol": 1, "name": NAME}``:
  sent by each benchmark worker when it connects; a version mismatch is answered with an error.
* ``{"op": "reset", "client", "episode": int, "seed": int}`` → ``{"op": "ok"}``: a new episode; the
  server calls ``policy.reset(seed)`` when the policy has one. The seed is an int derived from the
  episode's policy stream (``graspfom.seeding.EpisodeStreams(seed, episode).int_seed("policy")``).
* ``{"op": "act", "client", "episode", "attempt", "arrays": [...]}`` + observation frames →
  ``{"op": "rows", "episode", "attempt", "seconds", "arrays": [...]}`` + frames ``rows`` (N, 17) and, per
  mesh, ``mesh/<label>/vertices`` and ``mesh/<label>/faces`` (collision meshes as ``collision_mesh/<label>/...``);
  ``seconds`` is the time spent in ``policy``.
* Any request may be answered ``{"op": "error", "error": "Type: message", "traceback": "..."}``: the
  policy raised (the traceback is the model side's), or the request was malformed or out of order
  (an ``act`` without a ``reset`` of that client, e.g. after the server was restarted mid-episode).

The server answers one request at a time, in arrival order, for any number of connected workers (one
connection each). With several workers an episode's ``act`` requests interleave with other episodes'
``reset``; a policy whose output depends on random state carried across calls then gives rows that
depend on that order (seed per call, or run ``--workers 1``, for bit-identical reruns).
"""

from __future__ import annotations

import json
import threading
import time
import traceback
from typing import Any, Callable, Mapping

import numpy as np
import zmq

PROTOCOL_VERSION = 1
#: Floats per grasp row (graspnetAPI's GraspGroup layout).
ROW_SIZE = 17
#: Array dtype kinds allowed on the wire: bool, signed and unsigned integers, floats.
WIRE_KINDS = "biuf"
#: How often the serving loop checks for :meth:`PolicyServer.stop` [ms].
POLL_MS = 100


class ProtocolError(ValueError):
    """A message does not follow the protocol (bad header, array description or frame)."""


# ---------------------------------------------------------------------------------------- wire format
def flatten_arrays(arrays: Mapping[str, Any], prefix: str = "") -> dict[str, np.ndarray]:
    """``{"rgb": a, "views": {"side": {"rgb": b}}}`` → ``{"rgb": a, "views/side/rgb": b}`` (C-contiguous)."""
    out: dict[str, np.ndarray] = {}
    for key, value in arrays.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_arrays(value, name + "/"))
        else:
            out[name] = np.ascontiguousarray(value)
    return out


def unflatten_arrays(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The inverse of :func:`flatten_arrays`."""
    out: dict[str, Any] = {}
    for name, value in arrays.items():
        *parents, leaf = name.split("/")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def encode(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray] | None = None) -> list[Any]:
    """Frames of one message: the JSON header (with ``arrays`` described) and the raw array buffers."""
    flat = flatten_arrays(arrays or {})
    for name, a in flat.items():
        if a.dtype.kind not in WIRE_KINDS:
            raise ProtocolError(f"array {name!r} has dtype {a.dtype}; allowed kinds: bool, int, uint, float")
    head = dict(header, arrays=[{"name": n, "dtype": a.dtype.str, "shape": list(a.shape)} for n, a in flat.items()])
    return [json.dumps(head).encode(), *flat.values()]


def decode(frames: list[Any]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(header, name → read-only array) of a received message (frames as bytes or ``zmq.Frame``)."""
    if not frames:
        raise ProtocolError("empty message")
    try:
        header = json.loads(bytes(_buffer(frames[0])).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ProtocolError(f"header frame is not UTF-8 JSON: {e}") from None
    if not isinstance(header, dict):
        raise ProtocolError(f"header must be a JSON object, got {type(header).__name__}")
    specs = header.get("arrays", [])
    if not isinstance(specs, list) or len(specs) != len(frames) - 1:
        raise ProtocolError(f"header describes {len(specs) if isinstance(specs, list) else specs!r} arrays "
                            f"but the message has {len(frames) - 1} array frames")
    arrays = {}
    for spec, frame in zip(specs, frames[1:]):
        try:
            name, dtype, shape = str(spec["name"]), np.dtype(spec["dtype"]), tuple(int(s) for s in spec["shape"])
        except (KeyError, TypeError, ValueError) as e:
            raise ProtocolError(f"bad array description {spec!r}: {e}") from None
        if dtype.kind not in WIRE_KINDS or any(s < 0 for s in shape):
            raise ProtocolError(f"array {name!r}: dtype {dtype} / shape {shape} not allowed "
                                "(kinds bool, int, uint, float; non-negative dims)")
        buf = _buffer(frame)
        if len(buf) != int(np.prod(shape)) * dtype.itemsize:
            raise ProtocolError(f"array {name!r}: frame has {len(buf)} bytes, {shape} {dtype} needs "
                                f"{int(np.prod(shape)) * dtype.itemsize}")
        arrays[name] = np.frombuffer(buf, dtype=dtype).reshape(shape)
    return header, arrays


def _buffer(frame: Any) -> memoryview:
    return frame.buffer if isinstance(frame, zmq.Frame) else memoryview(frame)


def error_reply(exc: BaseException) -> list[Any]:
    """The error message for an exception raised while answering (carries its traceback)."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return encode({"op": "error", "error": f"{type(exc).__name__}: {exc}", "traceback": text})


# ---------------------------------------------------------------------------------------- the model side
def _rows_and_meshes(result: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The policy's return value as (rows, mesh arrays); see the module docstring for the forms accepted."""
    meshes: Any = {}
    keepout: Any = {}
    if isinstance(result, Mapping):
        result, meshes, keepout = result.get("rows"), result.get("meshes") or {}, result.get("collision_meshes") or {}
    elif isinstance(result, tuple) and len(result) == 2:
        result, meshes = result
    for attr in ("grasp_group_array", "array"):  # graspnetAPI / graspfom GraspGroup
        if not isinstance(result, np.ndarray) and hasattr(result, attr):
            result = getattr(result, attr)
    rows = np.asarray(result)
    if rows.dtype.kind not in WIRE_KINDS:
        raise TypeError(f"policy returned rows of dtype {rows.dtype}; expected an (N, {ROW_SIZE}) float array")
    if rows.size == 0:  # [] or an empty GraspGroup: no grasp
        rows = rows.reshape(0, ROW_SIZE)
    mesh_arrays = {}
    for prefix, group in (("mesh", meshes), ("collision_mesh", keepout)):
        for label, mesh in dict(group).items():
            vertices, faces = (mesh.vertices, mesh.faces) if hasattr(mesh, "vertices") else mesh
            mesh_arrays[f"{prefix}/{int(label)}/vertices"] = np.asarray(vertices)
            mesh_arrays[f"{prefix}/{int(label)}/faces"] = np.asarray(faces)
    return rows, mesh_arrays


class PolicyServer:
    """A REP socket bound to ``tcp://host:port`` answering the protocol for ``policy``.

    Args:
        policy: ``policy(obs) -> rows`` (see the module docstring), optionally with ``reset(seed)``.
        host: interface to bind ("127.0.0.1": this machine only; "0.0.0.0": every interface).
        port: TCP port; 0 picks a free one (read :attr:`port`).
        name: reported to the benchmark in the handshake (default: the policy's ``name`` or type).
    """

    def __init__(self, policy: Callable[[dict[str, Any]], Any], host: str = "127.0.0.1", port: int = 5555,
                 name: str | None = None) -> None:
        if not callable(policy):
            raise TypeError(f"policy must be callable (obs -> (N, 17) rows), got {type(policy).__name__}")
        self.policy = policy
        self.name = name or str(getattr(policy, "name", None) or getattr(policy, "__name__", type(policy).__name__))
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.REP)
        self._socket.setsockopt(zmq.LINGER, 0)
        if int(port) == 0:
            self.port = self._socket.bind_to_random_port(f"tcp://{host}")
        else:
            self._socket.bind(f"tcp://{host}:{int(port)}")
            self.port = int(port)
        self.host = host
        self._stop = threading.Event()
        self._sessions: dict[str, int] = {}  # client token → episode of its last reset

    @property
    def address(self) -> str:
        """``HOST:PORT`` as the benchmark's ``--policy remote:HOST:PORT`` spells it."""
        return f"{self.host}:{self.port}"

    def stop(self) -> None:
        """Makes :meth:`serve_forever` return within :data:`POLL_MS` (safe from any thread or a signal handler)."""
        self._stop.set()

    def serve_forever(self) -> None:
        """Answers requests until :meth:`stop` (or Ctrl-C); closes the socket on the way out."""
        try:
            while not self._stop.is_set():
                if not self._socket.poll(POLL_MS):
                    continue
                frames = self._socket.recv_multipart(copy=False)
                try:
                    reply = self._answer(*decode(frames))
                except Exception as e:  # every request gets a reply, or REP would wedge
                    reply = error_reply(e)
                self._socket.send_multipart(reply, copy=False)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def close(self) -> None:
        self._socket.close(linger=0)
        self._context.term()

    def _answer(self, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> list[Any]:
        op, client = header.get("op"), str(header.get("client", ""))
        if op == "hello":
            if header.get("protocol") != PROTOCOL_VERSION:
                raise ProtocolError(f"protocol version mismatch: this server speaks {PROTOCOL_VERSION}, "
                                    f"the client {header.get('protocol')!r}; update one of them")
            self._sessions.pop(client, None)
            return encode({"op": "hello", "protocol": PROTOCOL_VERSION, "name": self.name})
        if op == "reset":
            episode, seed = int(header["episode"]), int(header["seed"])
            reset = getattr(self.policy, "reset", None)
            if callable(reset):
                reset(seed)
            self._sessions[client] = episode
            return encode({"op": "ok"})
        if op == "act":
            episode, attempt = int(header["episode"]), int(header["attempt"])
            if self._sessions.get(client) != episode:
                raise ProtocolError(f"act for episode {episode} but this server has no reset of it from this "
                                    "client (was the server restarted mid-episode?)")
            t0 = time.perf_counter()
            rows, meshes = _rows_and_meshes(self.policy(unflatten_arrays(arrays)))
            seconds = time.perf_counter() - t0
            return encode({"op": "rows", "episode": episode, "attempt": attempt, "seconds": seconds},
                          {"rows": rows, **meshes})
        raise ProtocolError(f"unknown op {op!r}; expected hello, reset or act")


def serve(policy: Callable[[dict[str, Any]], Any], host: str = "127.0.0.1", port: int = 5555,
          name: str | None = None) -> None:
    """Serves ``policy`` on ``tcp://host:port`` until Ctrl-C (blocking). See :class:`PolicyServer`."""
    server = PolicyServer(policy, host, port, name)
    print(f"graspfom.serve: {server.name} on tcp://{server.address} (protocol {PROTOCOL_VERSION}); "
          f"benchmark with --policy remote:{server.address}", flush=True)
    server.serve_forever()
