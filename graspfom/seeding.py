"""Episode randomness: one ``SeedSequence`` per episode, spawned into named streams.

The single source of truth for how a sweep seed becomes the generators every layer uses. No code in
this project touches the global ``np.random`` / ``random`` / unseeded torch state.

    streams = EpisodeStreams.from_seed(seed, episode=3)
    layout_rng = streams.layout      # numpy Generator, scene layout only
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Order matters: a stream's index in this tuple is its spawn key. Append new streams at the end only,
#: so existing streams keep their values.
STREAM_NAMES: tuple[str, ...] = ("layout", "sensor", "physics", "policy", "occupancy")


def _check_seed(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 0:
        raise ValueError(f"`{name}` must be a non-negative integer, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class EpisodeStreams:
    """Independent generators for one episode.

    Attributes:
        seed: the sweep (or ``reset``) seed.
        episode: episode index within the sweep; (seed, episode) identifies the scene.
    """

    seed: int
    episode: int = 0

    def __post_init__(self) -> None:
        _check_seed("seed", self.seed)
        _check_seed("episode", self.episode)

    @classmethod
    def from_seed(cls, seed: int, episode: int = 0) -> "EpisodeStreams":
        return cls(seed=int(seed), episode=int(episode))

    def sequence(self, name: str) -> np.random.SeedSequence:
        """The ``SeedSequence`` of stream ``name`` (one of :data:`STREAM_NAMES`)."""
        if name not in STREAM_NAMES:
            raise ValueError(f"unknown random stream {name!r}; valid streams: {list(STREAM_NAMES)}")
        root = np.random.SeedSequence(entropy=self.seed, spawn_key=(self.episode,))
        return np.random.SeedSequence(entropy=root.entropy, spawn_key=(self.episode, STREAM_NAMES.index(name)))

    def generator(self, name: str) -> np.random.Generator:
        """A fresh ``numpy.random.Generator`` for stream ``name``; same inputs → same draws."""
        return np.random.default_rng(self.sequence(name))

    def sub_generator(self, name: str, *key: int) -> np.random.Generator:
        """A generator of stream ``name`` keyed further by non-negative ints (e.g. an object id): independent of
        :meth:`generator` ``(name)`` and of every other key; same inputs → same draws."""
        seq = self.sequence(name)
        key = tuple(_check_seed("key", k) for k in key)
        return np.random.default_rng(np.random.SeedSequence(entropy=seq.entropy, spawn_key=tuple(seq.spawn_key) + key))

    def int_seed(self, name: str) -> int:
        """A 31-bit integer seed for libraries that take ints (CoACD, torch.Generator)."""
        return int(self.sequence(name).generate_state(1, dtype=np.uint32)[0] >> 1)

    @property
    def layout(self) -> np.random.Generator:
        return self.generator("layout")

    @property
    def sensor(self) -> np.random.Generator:
        return self.generator("sensor")

    @property
    def physics(self) -> np.random.Generator:
        return self.generator("physics")

    @property
    def policy(self) -> np.random.Generator:
        return self.generator("policy")


def stream_origin(rng: np.random.Generator) -> tuple[EpisodeStreams, str] | None:
    """The ``(EpisodeStreams, stream name)`` that made ``rng``, or None when another source seeded it.

    For code that receives an episode's Generator (``policy.reset(streams.policy)``) and must tell its
    episode to someone else, e.g. a remote policy server (``origin[0].int_seed(origin[1])``).
    """
    seq = getattr(rng.bit_generator, "seed_seq", None)
    if not isinstance(seq, np.random.SeedSequence) or not isinstance(seq.entropy, int):
        return None
    key = tuple(seq.spawn_key)
    if len(key) != 2 or not 0 <= key[1] < len(STREAM_NAMES) or seq.entropy < 0:
        return None
    streams, name = EpisodeStreams(seq.entropy, key[0]), STREAM_NAMES[key[1]]
    return (streams, name) if tuple(streams.sequence(name).spawn_key) == key else None
