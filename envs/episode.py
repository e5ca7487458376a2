"""Bookkeeping of one declutter episode: slot status, counters, the VGN termination rules.

A slot is ``"on_table"`` (in the scene), ``"cleared"`` (lifted by a successful attempt and removed),
``"lost"`` (left the table or the workspace during the episode: knocked off, pushed out, or left in
the hand by a failed attempt; removed and counted) or ``"pruned"`` (already out of the workspace when
the freshly laid-out scene settled; not part of the episode's object count).

Declutter rate = cleared / objects, where objects = slots not pruned (VGN/GIGA pool these sums over
episodes; ``info["episode"]`` gives the per-episode numbers to sum).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from sim import ObjectState, Simulator

#: How far beyond the workspace square an object centre may go before it counts as lost [m].
WORKSPACE_MARGIN = 0.05
#: An object whose lowest point is this far below the table top has fallen off the table [m].
BELOW_TABLE = -0.02


class EpisodeTracker:
    """Counts attempts, successes, cleared and lost objects of one episode.

    Args:
        objects: (name, graspnet_id, com) per slot; ``com`` (3,) is the centre of mass in the file frame.
        workspace_size: side of the square workspace centred on the origin [m].
        max_consecutive_failures: failures in a row that truncate the episode.
        max_attempts: attempts that truncate it (None: no cap).
    """

    def __init__(self, objects: Sequence[tuple[str, int | None, npt.ArrayLike]], workspace_size: float,
                 max_consecutive_failures: int, max_attempts: int | None) -> None:
        self._objects = [(name, gid) for name, gid, _ in objects]
        self._com = [np.asarray(com, dtype=np.float64) for _, _, com in objects]
        self._status = ["on_table"] * len(self._objects)
        self._half = 0.5 * workspace_size + WORKSPACE_MARGIN
        # Higher than anything resting in the workspace: an object up there is held, not on the table.
        self._ceiling = workspace_size
        self._max_failures = max_consecutive_failures
        self._max_attempts = max_attempts
        self.attempts = 0
        self.successes = 0
        self.consecutive_failures = 0
        self.outcomes: list[bool] = []

    # ------------------------------------------------------------------ state changes
    def _is_out(self, state: ObjectState) -> bool:
        """Centre of mass outside the workspace (+ margin), below the table top, or up in the air."""
        T = np.asarray(state.T_world_obj)
        c = T[:3, :3] @ self._com[state.slot] + T[:3, 3]
        return bool(
            abs(c[0]) > self._half or abs(c[1]) > self._half or state.height_above_table < BELOW_TABLE
            or state.height_above_table > self._ceiling
        )

    def _remove_out_of_bounds(self, sim: Simulator, new_status: str) -> list[int]:
        gone = []
        for state in sim.object_states():
            if self._status[state.slot] == "on_table" and not state.removed and self._is_out(state):
                sim.remove_object(state.slot)
                self._status[state.slot] = new_status
                gone.append(int(state.slot))
        return gone

    def prune(self, sim: Simulator) -> list[int]:
        """Removes objects that settled outside the workspace at reset; returns their slots."""
        return self._remove_out_of_bounds(sim, "pruned")

    def record(self, sim: Simulator, success: bool, lifted_slot: int | None) -> list[int]:
        """Books one attempt (after the lifted object was removed and the scene settled).

        Returns the slots lost during this attempt.
        """
        self.attempts += 1
        self.outcomes.append(bool(success))
        if success:
            self.successes += 1
            self.consecutive_failures = 0
            if lifted_slot is not None:
                self._status[lifted_slot] = "cleared"
        else:
            self.consecutive_failures += 1
        return self._remove_out_of_bounds(sim, "lost")

    # ------------------------------------------------------------------ rules
    @property
    def remaining(self) -> int:
        return self._status.count("on_table")

    @property
    def terminated(self) -> bool:
        """The table is clear."""
        return self.remaining == 0

    @property
    def truncated(self) -> bool:
        """Too many failures in a row, or the attempt cap reached, with objects left."""
        if self.terminated:
            return False
        capped = self._max_attempts is not None and self.attempts >= self._max_attempts
        return self.consecutive_failures >= self._max_failures or capped

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    @property
    def end_reason(self) -> str:
        """Why the episode ended (``"table cleared"``, ``"2 consecutive failures"``, ``"5 attempts"``), or ""."""
        if self.terminated:
            return "table cleared"
        if not self.truncated:
            return ""
        if self.consecutive_failures >= self._max_failures:
            return f"{self.consecutive_failures} consecutive failures"
        return f"{self.attempts} attempts"

    # ------------------------------------------------------------------ reporting
    def episode_stats(self) -> dict[str, float | int | str]:
        objects = len(self._status) - self._status.count("pruned")
        cleared = self._status.count("cleared")
        return {
            "attempts": self.attempts,
            "successes": self.successes,
            "failures": self.attempts - self.successes,
            "consecutive_failures": self.consecutive_failures,
            "objects": objects,
            "cleared": cleared,
            "lost": self._status.count("lost"),
            "pruned": self._status.count("pruned"),
            "remaining": self.remaining,
            "declutter_rate": cleared / objects if objects else 0.0,
            "success_rate": self.successes / self.attempts if self.attempts else 0.0,
            "end_reason": self.end_reason,
        }

    def info(self, sim: Simulator) -> dict[str, Any]:
        """``objects`` (slot → ground truth) and ``episode`` (the counters), as fresh objects."""
        objects = {}
        for state in sim.object_states():
            name, graspnet_id = self._objects[state.slot]
            objects[int(state.slot)] = {
                "name": name,
                "graspnet_id": -1 if graspnet_id is None else int(graspnet_id),
                "T_world_obj": np.array(state.T_world_obj, dtype=np.float64, copy=True),
                "on_table": self._status[state.slot] == "on_table",
                "removed": bool(state.removed),
                "status": self._status[state.slot],
                "height_above_table": float(state.height_above_table),
            }
        return {"objects": objects, "episode": self.episode_stats()}


class Timings(Mapping):
    """Read-only stage → wall-clock seconds of one reset or step (``info["timings"]``).

    Wall-clock time is a measurement, not part of the env's deterministic output, so two Timings
    compare equal when they time the same stages, whatever the values. Gymnasium's determinism check
    (same seed + action → equal info) then holds; read values with ``t["execute"]`` or ``dict(t)``.
    """

    __slots__ = ("_seconds",)

    def __init__(self, seconds: Mapping[str, float]) -> None:
        self._seconds = {str(k): float(v) for k, v in seconds.items()}

    def __getitem__(self, key: str) -> float:
        return self._seconds[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._seconds)

    def __len__(self) -> int:
        return len(self._seconds)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Timings) and self._seconds.keys() == other._seconds.keys()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return "Timings(" + ", ".join(f"{k}={v:.4f}s" for k, v in self._seconds.items()) + ")"
