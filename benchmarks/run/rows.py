"""The two row types of a run folder (design.md "Results"), written by the sweep and read by every reader.

One :class:`AttemptRow` per grasp attempt (``attempts.jsonl``), one :class:`EpisodeRow` per finished
episode (``episodes.jsonl``). On disk a row is a flat JSON object: the fields below, each attempt's
stage timings as ``t_<stage>`` [s] and its offline metrics (:data:`METRIC_KEYS`) at the top level, so
the tables load in pandas as they are. :meth:`AttemptRow.to_json` / :meth:`AttemptRow.from_json` (and the
same on :class:`EpisodeRow`) convert; a row read from disk lacking a required key raises ``ValueError``
naming it, optional keys (absent in older runs) take their defaults.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, Iterable, Mapping

#: Offline metrics of an attempt's observation: GraspNet AP, AP_0.8, AP_0.4 (fractions); Chamfer-L1 [mm],
#: F1@10 mm and normal consistency (×100) where the policy predicted meshes.
METRIC_KEYS = ("ap", "ap08", "ap04", "cd_mm", "f1", "nc")
#: Prefix of the timing keys on disk: ``t_policy``, ``t_sim_ik``, ... [s].
TIMING_PREFIX = "t_"


@dataclass(frozen=True)
class EpisodeKey:
    """What identifies an episode's rows: env config, policy config, seed, index."""

    env_id: str
    policy: str
    config_hash: str
    seed: int
    episode: int

    def as_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, row: Mapping[str, Any]) -> "EpisodeKey":
        return cls(str(row["env_id"]), str(row["policy"]), str(row["config_hash"]), int(row["seed"]),
                   int(row["episode"]))


KEY_FIELDS = tuple(f.name for f in dataclasses.fields(EpisodeKey))


def _require(kind: str, row: Mapping[str, Any], keys: tuple[str, ...]) -> None:
    missing = [k for k in keys if k not in row]
    if missing:
        raise ValueError(f"{kind} row lacks {missing}; it has {sorted(row)}")


def _optional_int(value: Any) -> int | None:
    return None if value is None else int(value)


@dataclass(frozen=True)
class AttemptRow:
    """One grasp attempt.

    Attributes:
        key: the episode it belongs to. attempt: its index in the episode (0-based).
        outcome, reason: the env's strict outcome and why (``sim.Outcome`` values).
        reward: the env's reward (1.0 for success).
        grasp: the 17 floats executed (graspnetAPI row, camera frame of the observation).
        graspnet_id: GraspNet id of the lifted object, None when none was lifted (or it has no id).
        lifted_slot: scene slot of the lifted object, or None.
        aimed_name: the object the grasp aimed at (the env's ``aimed_name``: nearest the grasp centre before the
            hand moved), whatever the outcome; "" when unknown (unusable rows, runs written before it was recorded).
        num_grasps: length of the policy's ranked list.
        timings: stage → wall-clock seconds (``policy``, ``policy_<stage>``, ``sim_<stage>``, ``step``, ...).
        metrics: offline metrics of the observation (:data:`METRIC_KEYS` that were computed, or the names a
            custom metrics function gives; None where a value was not finite).
    """

    key: EpisodeKey
    attempt: int
    outcome: str
    reason: str
    reward: float
    grasp: tuple[float, ...]
    graspnet_id: int | None
    lifted_slot: int | None = None
    aimed_name: str = ""
    num_grasps: int = 0
    timings: Mapping[str, float] = field(default_factory=dict)
    metrics: Mapping[str, float | None] = field(default_factory=dict)

    REQUIRED: ClassVar[tuple[str, ...]] = KEY_FIELDS + ("attempt", "outcome", "reason", "reward", "grasp",
                                                        "graspnet_id")
    #: Keys of the fields other than timings and metrics.
    FIELD_KEYS: ClassVar[tuple[str, ...]] = REQUIRED + ("lifted_slot", "aimed_name", "num_grasps")

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def to_json(self) -> dict[str, Any]:
        """The flat JSON object written to ``attempts.jsonl``."""
        row = self.key.as_json()
        row.update(attempt=self.attempt, outcome=self.outcome, reason=self.reason, reward=self.reward,
                   grasp=list(self.grasp), graspnet_id=self.graspnet_id, lifted_slot=self.lifted_slot,
                   aimed_name=self.aimed_name, num_grasps=self.num_grasps)
        row.update({TIMING_PREFIX + k: v for k, v in self.timings.items()})
        row.update(self.metrics)
        return row

    @classmethod
    def from_json(cls, row: Mapping[str, Any]) -> "AttemptRow":
        _require("attempt", row, cls.REQUIRED)
        return cls(
            key=EpisodeKey.from_json(row), attempt=int(row["attempt"]), outcome=str(row["outcome"]),
            reason=str(row["reason"]), reward=float(row["reward"]), grasp=tuple(float(v) for v in row["grasp"]),
            graspnet_id=_optional_int(row["graspnet_id"]), lifted_slot=_optional_int(row.get("lifted_slot")),
            aimed_name=str(row.get("aimed_name") or ""), num_grasps=int(row.get("num_grasps", 0)),
            timings={k[len(TIMING_PREFIX):]: float(v) for k, v in row.items()
                     if k.startswith(TIMING_PREFIX) and v is not None},
            metrics={k: v for k, v in row.items() if k not in cls.FIELD_KEYS and not k.startswith(TIMING_PREFIX)},
        )


#: Episode fields that are measurements of the machine, written only where measured.
MACHINE_FACTS = ("t_episode", "t_reset", "host_pid", "host_rss_mb")


@dataclass(frozen=True)
class EpisodeRow:
    """One finished (or failed) episode; its counts come from the env's ``info["episode"]``.

    Attributes:
        key: the episode. attempts, successes: attempt counts.
        objects: objects in play after pruning (the declutter rate's denominator). cleared: removed by a
            success. lost: left the table or the workspace during the episode. pruned: already outside the
            workspace when the scene settled (not counted in ``objects``).
        terminated, truncated: how the env ended it. end_reason: why (``table cleared``, ``policy proposed
            no grasp``, ``policy failed: ...``). error: why a worker failed to run it, or why its policy
            failed mid-episode (a remote server's message and traceback); "" when it ran through.
        t_episode: wall-clock seconds; t_reset: of them, the env's reset (scene built, dropped and settled or
            restored from the settled-scene cache, first observation rendered); host_pid, host_rss_mb: the
            process that ran it and its resident memory [MiB] at the end. Machine facts like the timings: they
            differ between runs of one episode.
    """

    key: EpisodeKey
    attempts: int
    successes: int
    objects: int
    cleared: int
    lost: int = 0
    pruned: int = 0
    terminated: bool = False
    truncated: bool = False
    end_reason: str = ""
    error: str = ""
    t_episode: float | None = None
    t_reset: float | None = None
    host_pid: int | None = None
    host_rss_mb: float | None = None

    REQUIRED: ClassVar[tuple[str, ...]] = KEY_FIELDS + ("attempts", "successes", "objects", "cleared")

    @property
    def cleared_fraction(self) -> float:
        """cleared / objects (0 for an episode without objects)."""
        return self.cleared / max(self.objects, 1)

    def to_json(self) -> dict[str, Any]:
        """The flat JSON object written to ``episodes.jsonl`` (machine facts only where measured)."""
        row = self.key.as_json()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name != "key" and not (f.name in MACHINE_FACTS and value is None):
                row[f.name] = value
        return row

    @classmethod
    def from_json(cls, row: Mapping[str, Any]) -> "EpisodeRow":
        _require("episode", row, cls.REQUIRED)
        return cls(
            key=EpisodeKey.from_json(row), attempts=int(row["attempts"]), successes=int(row["successes"]),
            objects=int(row["objects"]), cleared=int(row["cleared"]), lost=int(row.get("lost", 0)),
            pruned=int(row.get("pruned", 0)), terminated=bool(row.get("terminated", False)),
            truncated=bool(row.get("truncated", False)), end_reason=str(row.get("end_reason", "")),
            error=str(row.get("error", "")),
            t_episode=None if row.get("t_episode") is None else float(row["t_episode"]),
            t_reset=None if row.get("t_reset") is None else float(row["t_reset"]),
            host_pid=_optional_int(row.get("host_pid")),
            host_rss_mb=None if row.get("host_rss_mb") is None else float(row["host_rss_mb"]),
        )


def attempt_rows(rows: Iterable[AttemptRow | Mapping[str, Any]]) -> list[AttemptRow]:
    """``rows`` (AttemptRows or JSON objects) as :class:`AttemptRow` s."""
    return [r if isinstance(r, AttemptRow) else AttemptRow.from_json(r) for r in rows]


def episode_rows(rows: Iterable[EpisodeRow | Mapping[str, Any]]) -> list[EpisodeRow]:
    """``rows`` (EpisodeRows or JSON objects) as :class:`EpisodeRow` s."""
    return [r if isinstance(r, EpisodeRow) else EpisodeRow.from_json(r) for r in rows]
