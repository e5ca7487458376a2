"""Crash-safe, resumable result tables of a sweep.

A run folder holds::

    config.json      the sweep's semantic config and its ``config_hash`` (refuses a different config)
    attempts.jsonl   one JSON object per grasp attempt (:class:`benchmarks.run.rows.AttemptRow`)
    episodes.jsonl   one JSON object per finished episode (:class:`benchmarks.run.rows.EpisodeRow`)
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
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from assets.cache import atomic_write_bytes
from benchmarks.run.rows import AttemptRow, EpisodeRow, attempt_rows, episode_rows


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays/scalars as lists/numbers, str enums as their value and non-finite floats
    as None (what ``json.dumps`` writes as ``null``)."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "value") and isinstance(getattr(value, "value"), str):  # str Enums
        return value.value
    return value


def config_hash(config: Mapping[str, Any]) -> str:
    """16-hex-digit sha256 of the canonical JSON of ``config``."""
    text = json.dumps(jsonable(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The JSON objects of a ``.jsonl`` file, up to a torn last line ([] when the file does not exist)."""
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
    atomic_write_bytes(path, "".join(json.dumps(jsonable(r)) + "\n" for r in rows).encode())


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
        self.config = jsonable(dict(config))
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
        done = {(int(e["seed"]), int(e["episode"])) for e in episodes}
        attempts = read_jsonl(self.attempts_path)
        kept = [a for a in attempts if (int(a["seed"]), int(a["episode"])) in done]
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

    def commit_episode(self, attempts: Sequence[AttemptRow | Mapping[str, Any]],
                       episode: EpisodeRow | Mapping[str, Any]) -> None:
        """Appends one finished episode durably (attempts first, the episode row last).

        Rows given as JSON objects are checked against the schema first (``ValueError`` naming a missing key).
        """
        typed_attempts = attempt_rows(attempts)
        (typed_episode,) = episode_rows([episode])
        for path, rows in ((self.attempts_path, typed_attempts), (self.episodes_path, [typed_episode])):
            with open(path, "a") as f:
                for row in rows:
                    f.write(json.dumps(jsonable(row.to_json())) + "\n")
                f.flush()
                os.fsync(f.fileno())
        self._done.add((typed_episode.key.seed, typed_episode.key.episode))

    def attempts(self) -> list[AttemptRow]:
        return attempt_rows(read_jsonl(self.attempts_path))

    def episodes(self) -> list[EpisodeRow]:
        return episode_rows(read_jsonl(self.episodes_path))

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        atomic_write_bytes(self.out / "summary.json", json.dumps(jsonable(summary), indent=2).encode())
