"""Remote policies: a grasp model served by :mod:`graspfom.serve` in its own process, env or machine.

    make_policy("remote:127.0.0.1:5555")                       # --policy remote:127.0.0.1:5555
    make_policy("remote:gpu-box:5555", {"timeout_s": "20"})    # ... remote:gpu-box:5555 timeout_s=20

Each sweep worker holds one connection (a ZeroMQ REQ socket; protocol in :mod:`graspfom.serve`). The
handshake runs when the policy is built, so a server that is not there stops the sweep before any
episode. After that, every failure — no reply within ``timeout_s``, the server closing the connection
(it died), an error raised by the model (its traceback travels back), or a malformed reply — raises
:class:`graspfom.errors.PolicyError`: the episode ends with that reason (``benchmarks.run.episode``)
and the connection is dropped; the next episode's ``reset`` opens a fresh one (the lazy-pirate pattern)
and the sweep goes on. Keep ``timeout_s`` below ``--attempt-timeout`` so that a silent server is named
as such rather than the worker being killed.

Every reply is validated before the env sees it: rows (N, 17), numeric and finite, width, height and
depth in the action space's ranges, translations within it, rotations within
:data:`SANE_ROTATION_TOL` of SO(3) (rows between the env's 1e-3 and that are executed, as ``invalid``);
meshes (and collision meshes) as (V, 3) finite vertices and (F, 3) in-range faces. The first offence is named:
``remote policy reply: rows[2] has a NaN in width``.
"""

from __future__ import annotations

import functools
import time
import uuid
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import zmq
from zmq.utils.monitor import recv_monitor_message

from graspfom.errors import PolicyError
from graspfom.grasp import COLUMNS, ROW_SIZE, GraspGroup, orthonormality_error
from graspfom.meshes import PredictedMesh
from graspfom.policy import PolicyOutput
from graspfom.seeding import stream_origin
from graspfom.serve import PROTOCOL_VERSION, ProtocolError, decode, encode
from graspfom.validation import check_int, check_number

#: The policy-name prefix of a remote policy: ``remote:HOST:PORT``.
PREFIX = "remote:"
#: Largest distance from SO(3) (``graspfom.grasp.orthonormality_error``) a returned rotation may have.
SANE_ROTATION_TOL = 0.05
#: Socket events that mean the server is gone (or is not a ZeroMQ peer).
_LOST_EVENTS = {zmq.EVENT_DISCONNECTED: "the server closed the connection (did it exit?)",
                zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL: "the peer does not speak ZeroMQ's protocol",
                zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL: "the ZeroMQ handshake with the server failed"}


@dataclass(frozen=True)
class RemoteConfig:
    """Attributes:
    host, port: where :func:`graspfom.serve.serve` listens.
    timeout_s: longest wait for any one reply [s] (handshake included); keep it below ``--attempt-timeout``.
    heartbeat_s: ZeroMQ heartbeat interval [s]; a peer silent for 3 intervals counts as gone (a dead host).
    """

    host: str = "127.0.0.1"
    port: int = 5555
    timeout_s: float = 60.0
    heartbeat_s: float = 2.0

    def __post_init__(self) -> None:
        if not self.host:
            raise ValueError("RemoteConfig.host must be a host name or address, got ''")
        check_int("RemoteConfig", "port", self.port, minimum=1, maximum=65535)
        check_number("RemoteConfig", "timeout_s", self.timeout_s, low=0.0)
        check_number("RemoteConfig", "heartbeat_s", self.heartbeat_s, low=0.0)

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"


def parse_address(name: str) -> tuple[str, int]:
    """``"remote:HOST:PORT"`` → (HOST, PORT); raises ``ValueError`` naming the malformed name."""
    host, sep, port = name[len(PREFIX):].rpartition(":") if name.startswith(PREFIX) else ("", "", "")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"remote policy name must look like remote:HOST:PORT (e.g. remote:127.0.0.1:5555), got {name!r}")
    return host, int(port)


# ---------------------------------------------------------------------------------------- reply validation
def _field_of(column: int) -> str:
    return next(name for name, s in COLUMNS.items() if s.start <= column < s.stop)


@functools.lru_cache(maxsize=1)
def _action_bounds() -> tuple[np.ndarray, np.ndarray]:
    from envs.spaces import action_space

    space = action_space()
    return space.low, space.high


def check_rows(rows: np.ndarray) -> np.ndarray:
    """A reply's rows as a float64 (N, 17) array; ``ValueError`` naming the first malformed field."""
    rows = np.asarray(rows)
    if rows.ndim != 2 or rows.shape[1] != ROW_SIZE:
        raise ValueError(f"remote policy reply: rows must have shape (N, {ROW_SIZE}), got {rows.shape}")
    if rows.dtype.kind not in "iuf":
        raise ValueError(f"remote policy reply: rows must be a float array, got dtype {rows.dtype}")
    rows = rows.astype(np.float64)
    bad = np.argwhere(~np.isfinite(rows))
    if len(bad):
        i, c = bad[0]
        what = "a NaN" if np.isnan(rows[i, c]) else "an infinite value"
        raise ValueError(f"remote policy reply: rows[{i}] has {what} in {_field_of(c)}")
    low, high = _action_bounds()
    for name in ("width", "height", "depth", "translation"):
        cols = COLUMNS[name]
        out = np.argwhere((rows[:, cols] < low[cols]) | (rows[:, cols] > high[cols]))
        if len(out):
            i, c = out[0]
            j = cols.start + c
            raise ValueError(f"remote policy reply: rows[{i}] has {name} {float(rows[i, j])!r} m; "
                             f"allowed [{float(low[j])}, {float(high[j])}] m")
    err = orthonormality_error(rows[:, COLUMNS["rotation"]].reshape(-1, 3, 3)) if len(rows) else np.zeros(0)
    if (err > SANE_ROTATION_TOL).any():
        i = int(np.argmax(err > SANE_ROTATION_TOL))
        raise ValueError(f"remote policy reply: rows[{i}] has a rotation {err[i]:.3g} from SO(3) "
                         f"(max|RᵀR − I|, |det R − 1|); allowed <= {SANE_ROTATION_TOL}")
    return rows


def check_meshes(arrays: Mapping[str, np.ndarray], prefix: str = "mesh") -> dict[int, PredictedMesh]:
    """``<prefix>/<label>/vertices`` + ``<prefix>/<label>/faces`` arrays → label → :class:`PredictedMesh`
    (``prefix``: ``mesh``, or ``collision_mesh`` for the surfaces the hand must keep clear of)."""
    labels = sorted({name.split("/")[1] for name in arrays if name.startswith(prefix + "/")})
    meshes = {}
    for text in labels:
        where = f"remote policy reply: {prefix.replace('_', ' ')} {text}"
        if not text.isdigit() or int(text) < 1:
            raise ValueError(f"{where}: labels must be mask labels >= 1")
        v, f = arrays.get(f"{prefix}/{text}/vertices"), arrays.get(f"{prefix}/{text}/faces")
        if v is None or f is None:
            raise ValueError(f"{where}: needs both vertices and faces")
        if v.ndim != 2 or v.shape[1] != 3 or v.dtype.kind != "f" or not np.isfinite(v).all():
            raise ValueError(f"{where}: vertices must be a finite (V, 3) float array, got {v.shape} {v.dtype}")
        if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu" or (f.size and not 0 <= f.min() <= f.max() < len(v)):
            raise ValueError(f"{where}: faces must be (F, 3) integer indices into the {len(v)} vertices, "
                             f"got {f.shape} {f.dtype}")
        meshes[int(text)] = PredictedMesh(v.astype(np.float64), f.astype(np.int64))
    return meshes


# ---------------------------------------------------------------------------------------- the connection
class _Failure(Exception):
    """A request failed at the transport level (timeout, lost peer, malformed frames)."""


class _Connection:
    """One REQ socket to the server plus a monitor of its connection events; dropped after any failure."""

    def __init__(self, config: RemoteConfig) -> None:
        context = zmq.Context.instance()
        self.token = uuid.uuid4().hex
        self.socket = context.socket(zmq.REQ)
        self.socket.setsockopt(zmq.LINGER, 0)
        beat = max(1, int(1000 * config.heartbeat_s))
        self.socket.setsockopt(zmq.HEARTBEAT_IVL, beat)
        self.socket.setsockopt(zmq.HEARTBEAT_TIMEOUT, 3 * beat)
        self.monitor = self.socket.get_monitor_socket(sum(_LOST_EVENTS))
        self.socket.connect(f"tcp://{config.host}:{config.port}")

    def lost(self) -> str:
        """Why the peer is gone, from the events seen so far ("" while it is not)."""
        while self.monitor.poll(0):
            event = recv_monitor_message(self.monitor)["event"]
            if event in _LOST_EVENTS:
                return _LOST_EVENTS[event]
        return ""

    def request(self, frames: list[Any], timeout_s: float) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        why = self.lost()
        if why:
            raise _Failure(why)
        self.socket.send_multipart(frames, copy=False)
        poller = zmq.Poller()
        poller.register(self.socket, zmq.POLLIN)
        poller.register(self.monitor, zmq.POLLIN)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            ready = dict(poller.poll(max(1, int(1000 * left))))
            if self.socket in ready:
                try:
                    return decode(self.socket.recv_multipart(copy=False))
                except ProtocolError as e:
                    raise _Failure(f"remote policy reply is malformed: {e}") from None
            if self.monitor in ready and (why := self.lost()):
                raise _Failure(why)
        raise _Failure(f"no reply within {timeout_s:g} s (timeout_s)")

    def close(self) -> None:
        self.socket.disable_monitor()
        self.monitor.close(linger=0)
        self.socket.close(linger=0)


# ---------------------------------------------------------------------------------------- the policy
class RemotePolicy:
    """:class:`graspfom.policy.Policy` whose answers come from a :mod:`graspfom.serve` server.

    Raises :class:`graspfom.errors.PolicyError` when built if the handshake fails, and from ``reset`` /
    ``__call__`` for any failure later (see the module docstring).
    """

    def __init__(self, config: RemoteConfig) -> None:
        self.config = config
        self.name = PREFIX + config.address
        self.server_name = ""
        self._conn: _Connection | None = None
        self._episode, self._attempt, self._resets = -1, 0, 0
        self._connect("handshake")

    def _fail(self, message: str, what: str) -> PolicyError:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        return PolicyError(f"{message} [remote policy {self.config.address}, {what}]")

    def _request(self, header: dict[str, Any], arrays: Mapping[str, Any] | None, what: str
                 ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        if self._conn is None:
            raise self._fail("not connected since an earlier failure; the next episode reconnects", what)
        try:
            reply, out = self._conn.request(encode(dict(header, client=self._conn.token), arrays), self.config.timeout_s)
        except _Failure as e:
            raise self._fail(str(e), what) from None
        if reply.get("op") == "error":
            raise PolicyError(f"remote policy raised {reply.get('error', '?')} [remote policy {self.config.address}, "
                              f"{what}]\n--- remote traceback ---\n{reply.get('traceback', '')}")
        return reply, out

    def _connect(self, what: str) -> None:
        if self._conn is not None:
            self._conn.close()
        self._conn = _Connection(self.config)
        reply, _ = self._request({"op": "hello", "protocol": PROTOCOL_VERSION}, None, what)
        if reply.get("op") != "hello" or reply.get("protocol") != PROTOCOL_VERSION:
            raise self._fail(f"handshake answered {reply!r}; expected protocol {PROTOCOL_VERSION}", what)
        self.server_name = str(reply.get("name", ""))

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode on the server (reconnecting first when the last connection failed).

        The seed sent is ``EpisodeStreams.int_seed("policy")`` of the episode ``rng`` belongs to, and the
        episode id its index; for a Generator of another origin, one draw of it and a count of resets.
        """
        origin = stream_origin(rng)
        if origin is not None:
            self._episode, seed = origin[0].episode, origin[0].int_seed(origin[1])
        else:
            self._episode, seed = self._resets, int(rng.integers(0, 2**31 - 1))
        self._resets += 1
        self._attempt = 0
        what = f"reset of episode {self._episode}"
        if self._conn is None or self._conn.lost():
            self._connect(what)
        self._request({"op": "reset", "episode": self._episode, "seed": seed}, None, what)

    def __call__(self, obs: Mapping[str, Any]) -> PolicyOutput:
        what = f"episode {self._episode}, attempt {self._attempt}"
        t0 = time.perf_counter()
        reply, arrays = self._request({"op": "act", "episode": self._episode, "attempt": self._attempt}, obs, what)
        rtt = time.perf_counter() - t0
        try:
            if reply.get("op") != "rows" or "rows" not in arrays:
                raise ValueError(f"remote policy reply: expected op 'rows' with a rows array, got {reply.get('op')!r}")
            if (reply.get("episode"), reply.get("attempt")) != (self._episode, self._attempt):
                raise ValueError(f"remote policy reply: answers episode {reply.get('episode')} attempt "
                                 f"{reply.get('attempt')}")
            rows, meshes = check_rows(arrays["rows"]), check_meshes(arrays)
            keepout = check_meshes(arrays, "collision_mesh")
        except ValueError as e:
            raise self._fail(str(e), what) from None
        self._attempt += 1
        model_s = float(reply.get("seconds", 0.0))
        return PolicyOutput(GraspGroup(rows), meshes=meshes, collision_meshes=keepout,
                            timings={"remote_model": model_s, "remote_overhead": max(rtt - model_s, 0.0)})

    def close(self) -> None:
        """Closes the connection (a later ``reset`` opens a new one)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None


def make_remote_policy(name: str, overrides: Mapping[str, Any]) -> RemotePolicy:
    """``remote:HOST:PORT`` plus :class:`RemoteConfig` overrides (``timeout_s=20``) → a connected policy."""
    from graspfom.overrides import apply_overrides

    host, port = parse_address(name)
    return RemotePolicy(apply_overrides(RemoteConfig(host=host, port=port), overrides))
