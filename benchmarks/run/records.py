"""Crash-safe, resumable result tables of a sweep.

A run folder holds::

    config.json      the sweep's semantic config and its ``config_hash`` (refuses a different config)
    attempts.jsonl   one JSON object per grasp attempt (schema: ../shared/design.md "Results")
    episodes.jsonl   one JSON object per finished episode
    summary.json     written at the end of a sweep

An episode is committed by appending its attempt rows, then its episode row, each flushed and fsynced.
The episode row is the commit mark: on open, attempt rows of episodes without one (a sweep killed
mid-episode) and a torn last line are discarded, so a resumed sweep re-runs exactly those episodes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from assets.cache import atomic_write_bytes

ATTEMPT_KEYS = ("env_id", "policy", "config_hash", "seed", "episode", "attempt", "outcome", "reason", "reward",
                "grasp", "graspnet_id")
EPISODE_KEYS = ("env_id", "policy", "config_hash", "seed", "episode", "attempts", "successes", "objects", "cleared")


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "value") and isinstance(getattr(value, "value"), str):  # str Enums
        return value.value
    return value


def config_hash(config: Mapping[str, Any]) -> str:
    """16-hex-digit sha256 of the canonical JSON of ``config``."""
    text = json.dumps(_jsonable(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def read_jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a torn last line from a killed writer; nothing after it is trusted
    return rows


def _write_jsonl(path: Path, rows: Iterable[Mapping]) -> None:
    atomic_write_bytes(path, "".join(json.dumps(_jsonable(r)) + "\n" for r in rows).encode())


class RunStore:
    """Appends attempt/episode rows to a run folder and knows which episodes are done.

    Args:
        out: the run folder (created if missing).
        config: the sweep's semantic config (everything that changes results; not worker counts).

    Raises:
        ValueError: ``out`` already holds a run with another config.
    """

    def __init__(self, out: str | os.PathLike, config: Mapping[str, Any]) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.config = _jsonable(dict(config))
        self.config_hash = config_hash(self.config)
        cfg_path = self.out / "config.json"
        if cfg_path.exists():
            stored = json.loads(cfg_path.read_text())
            if stored.get("config_hash") != self.config_hash:
                changed = sorted(k for k in set(stored.get("config", {})) | set(self.config)
                                 if stored.get("config", {}).get(k) != self.config.get(k))
                raise ValueError(
                    f"{self.out} holds a run with another config (hash {stored.get('config_hash')}, now "
                    f"{self.config_hash}; differing keys: {changed}). Use a new --out folder or the same config."
                )
        else:
            atomic_write_bytes(cfg_path, json.dumps(
                {"config_hash": self.config_hash, "config": self.config}, indent=2, sort_keys=True).encode())
        self._repair()

    @property
    def attempts_path(self) -> Path:
        return self.out / "attempts.jsonl"

    @property
    def episodes_path(self) -> Path:
        return self.out / "episodes.jsonl"

    def _repair(self) -> None:
        episodes = read_jsonl(self.episodes_path)
        done = {(e["seed"], e["episode"]) for e in episodes}
        attempts = read_jsonl(self.attempts_path)
        kept = [a for a in attempts if (a["seed"], a["episode"]) in done]
        if self.episodes_path.exists() and len(episodes) != len(self.episodes_path.read_text().splitlines()):
            _write_jsonl(self.episodes_path, episodes)
        if self.attempts_path.exists() and (len(kept) != len(attempts)
                                            or len(attempts) != len(self.attempts_path.read_text().splitlines())):
            _write_jsonl(self.attempts_path, kept)
        self._done = done

    def is_done(self, seed: int, episode: int) -> bool:
        return (int(seed), int(episode)) in self._done

    @property
    def done(self) -> frozenset[tuple[int, int]]:
        return frozenset(self._done)

    def commit_episode(self, attempt_rows: list[Mapping], episode_row: Mapping) -> None:
        """Appends one finished episode durably (attempts first, the episode row last)."""
        for row in attempt_rows:
            missing = [k for k in ATTEMPT_KEYS if k not in row]
            if missing:
                raise ValueError(f"attempt row lacks {missing}")
        missing = [k for k in EPISODE_KEYS if k not in episode_row]
        if missing:
            raise ValueError(f"episode row lacks {missing}")
        for path, rows in ((self.attempts_path, attempt_rows), (self.episodes_path, [episode_row])):
            with open(path, "a") as f:
                for row in rows:
                    f.write(json.dumps(_jsonable(row)) + "\n")
                f.flush()
                os.fsync(f.fileno())
        self._done.add((int(episode_row["seed"]), int(episode_row["episode"])))

    def attempts(self) -> list[dict]:
        return read_jsonl(self.attempts_path)

    def episodes(self) -> list[dict]:
        return read_jsonl(self.episodes_path)

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        atomic_write_bytes(self.out / "summary.json", json.dumps(_jsonable(summary), indent=2).encode())
