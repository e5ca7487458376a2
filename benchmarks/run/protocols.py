"""Named, versioned protocols: the benchmark's published settings, fixed in one place.

    graspfom-bench protocol list
    graspfom-bench protocol run pile-seen-v2 --policy graspfom --out runs/pile-seen/graspfom

A protocol fixes the env, its object split and number of objects, the episodes and seed, the robot and
the success test (the env's strict default; the tug test is off), and records two fingerprints taken when
it was defined: the grasp physics (:func:`sim.fingerprint.physics_fingerprint` of the env's scene config)
and the objects as physics sees them (:func:`object_fingerprint`). Running a protocol whose fingerprints
no longer match the code is refused: changing a protocol — its settings, the physics or the objects —
means defining a new version, never editing an old one (``tests/test_protocols.py`` checks the table).

``--episodes N`` shortens a run (any N; it can grow later): its ``protocol.json`` then says it is not the
official protocol, and the leaderboard marks it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from graspfom.errors import ConfigError


@dataclass(frozen=True)
class Protocol:
    """One versioned protocol (module docstring).

    Attributes:
        name: ``<scene>-<split>-v<version>``.
        env_id: the registered env. env_kwargs: its fixed keyword arguments.
        episodes: episodes of the official protocol (indices 0..episodes−1). seed: the sweep seed.
        description: one line for ``protocol list``.
        physics: the scene's physics fingerprint when the protocol was defined.
        objects: the object set's fingerprint when the protocol was defined.
    """

    name: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    episodes: int
    seed: int
    description: str
    physics: str
    objects: str
    metrics: bool = field(default=True)


#: Fingerprints of the v1 protocols at definition (wave 2: the Panda hand's 70 N grip, refined hulls,
#: sleep-free settling). Kept so a v1 run folder can be told what it was run with.
PHYSICS_PANDA_1 = "54357e59d4c62ed7eb4fe7472a237b4c734fc5ea69009e650a3f9a3122b4f3b5"
YCB_SEEN_1 = "24fddc31ee132705a798087eb75d836d7e9a18a466c435758892e2687e58197e"
YCB_NOVEL_1 = "e1f5db33228d66f9e20a7735ce70347224451625430c06ccef09b8bdd8ed6f64"
YCB_ALL_1 = "b84b5e9dbbc5064cd480bfd7cf1d73c142ebe13e85d7b3045884574712b50504"
#: v2 (wave 2, session 4): the hand waits at the grasp pose until it has arrived before closing
#: (``SimConfig.arrive_timeout``), and object fingerprints round floats to ~9 digits so that they are the
#: same on every machine (v1's bit-exact mass properties differed between numpy builds).
PHYSICS_PANDA_2 = "f5b3ca23beb49caf4be374b2aed4033433ba456b154a3e9f425ffd4bb242b60b"
YCB_SEEN_2 = "315feb44ef4a040bb9f95b88390c02ecff9a3c9ed387928338a1ef3ef782fa07"
YCB_NOVEL_2 = "54cc7c1e96f2d0fdb2bd5e719fb888087e49975864782f7cfbfea0d7553265b0"
YCB_ALL_2 = "56e88e7fa281c5f6e49c5eb75d6c523d13a7af41da41a221ecac6e8d53267131"


def _kwargs(object_set: str, **extra: Any) -> dict[str, Any]:
    return {"object_set": object_set, "num_objects": 5, "robot": "panda", "max_consecutive_failures": 2, **extra}


def _family(version: int, physics: str, seen: str, novel: str, every: str) -> tuple[Protocol, ...]:
    v = f"v{version}"
    return (
        Protocol(f"pile-seen-{v}", "GraspFoM-Clutter-v0", _kwargs("ycb:seen"), 200, 0,
                 "pile of 5 of the 17 training (seen) YCB objects, Panda arm, strict success, VGN declutter rules",
                 physics=physics, objects=seen),
        Protocol(f"pile-novel-{v}", "GraspFoM-Clutter-v0", _kwargs("ycb:novel"), 200, 0,
                 "pile of 5 of the 6 held-out (novel) YCB objects, Panda arm, strict success, VGN declutter rules",
                 physics=physics, objects=novel),
        Protocol(f"packed-seen-{v}", "GraspFoM-Packed-v0", _kwargs("ycb:seen"), 200, 0,
                 "5 seen YCB objects packed upright without overlap, Panda arm, strict success",
                 physics=physics, objects=seen),
        Protocol(f"packed-novel-{v}", "GraspFoM-Packed-v0", _kwargs("ycb:novel"), 200, 0,
                 "5 novel YCB objects packed upright without overlap, Panda arm, strict success",
                 physics=physics, objects=novel),
        Protocol(f"single-{v}", "GraspFoM-Single-v0",
                 {"object_set": "ycb", "robot": "panda", "max_consecutive_failures": 2}, 230, 0,
                 "one of the 23 YCB objects in a random stable pose, Panda arm, strict success (2 tries)",
                 physics=physics, objects=every),
    )


#: The published protocols. Never edit an entry: add the next version and retire the old one.
PROTOCOLS: dict[str, Protocol] = {p.name: p for p in _family(2, PHYSICS_PANDA_2, YCB_SEEN_2, YCB_NOVEL_2, YCB_ALL_2)}
#: Protocols that no longer describe the code: name → why, and what replaced it.
RETIRED: dict[str, str] = {
    p.name: (f"retired in wave 2 (the hand now waits to arrive before closing, and the object fingerprints "
             f"changed); use {p.name[:-3]}-v2")
    for p in _family(1, PHYSICS_PANDA_1, YCB_SEEN_1, YCB_NOVEL_1, YCB_ALL_1)
}


def protocol(name: str) -> Protocol:
    """The protocol ``name``; a retired one says what replaced it, an unknown name lists the defined ones."""
    if name in RETIRED:
        raise ConfigError(f"protocol {name!r} was {RETIRED[name]}")
    if name not in PROTOCOLS:
        raise ConfigError(f"unknown protocol {name!r}; defined: {sorted(PROTOCOLS)}")
    return PROTOCOLS[name]


def object_fingerprint(object_set: str) -> str:
    """sha256 (hex) of an object set as physics sees it: each object's name, collision hulls, mass, centre of
    mass, inertia and friction, in name order, floats to ~9 digits (:func:`assets.cache.quantized`: the mass
    properties computed from a mesh differ in their last bits between numpy builds)."""
    from assets.cache import quantized
    from envs.objects import resolve_object_set

    pool = resolve_object_set(object_set)
    h = hashlib.sha256()
    for name in sorted(pool.names):
        a = pool.get(name)
        h.update(name.encode())
        for part in a.collision:
            h.update(quantized(part.vertices).tobytes())
            h.update(part.faces.tobytes())
        for arr in (a.com, a.inertia, [a.mass, a.friction]):
            h.update(quantized(arr).tobytes())
    return h.hexdigest()


def current_fingerprints(p: Protocol) -> tuple[str, str]:
    """(physics, objects) fingerprints of ``p``'s settings under the code as it is now."""
    from envs.config import EnvConfig
    from sim.fingerprint import physics_fingerprint

    kwargs = {k: v for k, v in p.env_kwargs.items() if k in {f for f in EnvConfig.__dataclass_fields__}}
    return physics_fingerprint(EnvConfig(**kwargs).sim_config()), object_fingerprint(p.env_kwargs["object_set"])


def check_protocol(p: Protocol) -> None:
    """Raises ``ConfigError`` when the code no longer reproduces ``p``'s physics or objects."""
    physics, objects = current_fingerprints(p)
    changed = [what for what, now, then in (("physics", physics, p.physics), ("objects", objects, p.objects))
               if now != then]
    if changed:
        from sim.fingerprint import version_hint

        hint = version_hint()
        raise ConfigError(f"protocol {p.name}: the {' and the '.join(changed)} changed since it was defined, so "
                          f"its results would not be comparable; "
                          + (hint or "define a new version of it (benchmarks/run/protocols.py) instead of running "
                             "this one"))


def describe(p: Protocol) -> str:
    """A few lines defining ``p``."""
    return (f"{p.name}: {p.description}\n  env {p.env_id} {json.dumps(dict(p.env_kwargs), sort_keys=True)}\n"
            f"  episodes 0..{p.episodes - 1}, seed {p.seed}; physics {p.physics[:12]}…, objects {p.objects[:12]}…")


def run_protocol(name: str, policy: str, out: str | Path, overrides: Mapping[str, str] | None = None,
                 episodes: int | None = None, workers: int = 2, **sweep_kw: Any) -> dict[str, Any]:
    """Runs (or resumes, or grows) protocol ``name`` for ``policy`` into ``out``; returns the sweep summary.

    ``episodes`` (default: the protocol's) other than the protocol's count marks the run unofficial in
    ``out/protocol.json``.
    """
    from benchmarks.run.sweep import SweepConfig, run_sweep

    p = protocol(name)
    check_protocol(p)
    n = p.episodes if episodes is None else int(episodes)
    cfg = SweepConfig(env_id=p.env_id, env_kwargs=dict(p.env_kwargs), policy=policy,
                      policy_overrides=dict(overrides or {}), episodes=n, seed=p.seed, metrics=p.metrics)
    summary = run_sweep(cfg, out, workers=workers, **sweep_kw)
    stamp = {"protocol": p.name, "official": n == p.episodes and summary["episodes"] == p.episodes,
             "episodes": summary["episodes"], "protocol_episodes": p.episodes, "physics": p.physics,
             "objects": p.objects}
    (Path(out) / "protocol.json").write_text(json.dumps(stamp, indent=1, sort_keys=True) + "\n")
    return summary
