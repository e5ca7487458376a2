"""Policy registry: name → factory taking ``key=value`` overrides and the env the policy will act in.

    make_policy("topdown", {"width_margin": "0.03"})
    make_policy("graspfom", {"N_ref": "2", "approach_filter.max_tilt_deg": "40"}, env=env)

Every policy follows :class:`graspfom.policy.Policy`. ``graspfom`` and ``antipodal`` pass their ranked
list through the approach filter (:mod:`benchmarks.policies.approach_filter`; ``approach_filter=off`` and
``approach_filter.<field>=...`` overrides), built with the env's ``SimConfig``. A name
``"package.module:function"`` plugs in a user's policy without registering it:
``function(overrides: dict, env=env) -> Policy`` (sweep workers import it, so the module must be
importable there). ``"remote:HOST:PORT"`` is a model served by :mod:`graspfom.serve` in its own process
or environment (:mod:`benchmarks.policies.remote`; overrides such as ``timeout_s=20``).
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable, Mapping

import gymnasium as gym

from graspfom.overrides import apply_overrides
from graspfom.policy import Policy
from sim import SimConfig

#: A policy factory: (overrides, env or None) → policy.
PolicyFactory = Callable[[Mapping[str, Any], gym.Env | None], Policy]


def env_sim_config(env: gym.Env | None) -> SimConfig:
    """The ``SimConfig`` the attempts of ``env`` use (``SimConfig()`` defaults without an env)."""
    return SimConfig() if env is None else env.unwrapped.sim_config


def _topdown(overrides: Mapping[str, Any], env: gym.Env | None) -> Policy:
    from benchmarks.policies.topdown import TopDownConfig, TopDownPolicy

    return TopDownPolicy(apply_overrides(TopDownConfig(), overrides))


def _random(overrides: Mapping[str, Any], env: gym.Env | None) -> Policy:
    from benchmarks.policies.random_policy import RandomConfig, RandomPolicy

    return RandomPolicy(apply_overrides(RandomConfig(), overrides))


def _approach_filtered(build: Callable[[dict[str, Any], bool], Policy], overrides: Mapping[str, Any],
                       env: gym.Env | None) -> Policy:
    """``build(own overrides, filtered)`` wrapped in the approach filter unless ``approach_filter=off``."""
    from benchmarks.policies.approach_filter import ApproachFilter, split_filter_overrides

    own, filter_config = split_filter_overrides(overrides)
    policy = build(own, filter_config is not None)
    return policy if filter_config is None else ApproachFilter(policy, filter_config, env_sim_config(env))


def _antipodal(overrides: Mapping[str, Any], env: gym.Env | None) -> Policy:
    """AntipodalConfig fields and the approach filter's overrides."""
    from benchmarks.policies.antipodal import AntipodalConfig, AntipodalPolicy

    return _approach_filtered(lambda own, _: AntipodalPolicy(apply_overrides(AntipodalConfig(), own)), overrides, env)


def _graspfom_policy(overrides: Mapping[str, Any], sim_config: SimConfig | None = None,
                     filtered: bool = False) -> Policy:
    """Policy fields (``checkpoint``, ``meshes``, ...) and model fields (``N_ref=2``, ``updater=off``, ...).

    ``sim_config``: the attempts' hand margins become the model's physical collision hand (unless overridden);
    ``filtered``: an approach filter cuts the list, so the policy returns all of it (unless ``max_grasps`` is
    given).
    """
    from graspfom.model import MODEL_ALIASES, ModelConfig
    from graspfom.policy import GraspFoMPolicy, GraspFoMPolicyConfig

    policy_fields = {f.name for f in dataclasses.fields(GraspFoMPolicyConfig)} - {"model"}
    own = {k: v for k, v in overrides.items() if k in policy_fields}
    config = apply_overrides(GraspFoMPolicyConfig(), own)
    if filtered and "max_grasps" not in own:
        config = dataclasses.replace(config, max_grasps=None)
    model_overrides = {k: v for k, v in overrides.items() if k not in policy_fields}
    typed = apply_overrides(ModelConfig(), model_overrides, aliases=MODEL_ALIASES)
    names = [MODEL_ALIASES.get(k, k) for k in model_overrides]
    model = {n: getattr(typed, n) for n in names}
    if sim_config is not None:
        model.setdefault("hand_open_margin", sim_config.width_margin)
        model.setdefault("hand_pregrasp", sim_config.pregrasp_distance)
    return GraspFoMPolicy(dataclasses.replace(config, model=model)) if model else GraspFoMPolicy(config)


def _graspfom(overrides: Mapping[str, Any], env: gym.Env | None) -> Policy:
    """The GraspFoM model's overrides and the approach filter's."""
    return _approach_filtered(lambda own, filtered: _graspfom_policy(own, env_sim_config(env), filtered),
                              overrides, env)


def _oracle(overrides: Mapping[str, Any], env: gym.Env | None) -> Policy:
    from benchmarks.policies.oracle import OracleConfig, OraclePolicy

    return OraclePolicy(env, apply_overrides(OracleConfig(), overrides))


POLICIES: dict[str, PolicyFactory] = {
    "topdown": _topdown,
    "random": _random,
    "antipodal": _antipodal,
    "graspfom": _graspfom,
    "oracle": _oracle,
}


def make_policy(name: str, overrides: Mapping[str, Any] | None = None, env: gym.Env | None = None) -> Policy:
    """Builds the policy ``name``; an unknown name raises ``ValueError`` listing the registered ones.

    ``env`` (wrapped or not) is the env the policy will act in: the oracle reads its ground truth, the
    approach filter its ``SimConfig``; without it the filter assumes ``SimConfig()`` defaults.
    """
    if name.startswith("remote:"):  # a model served by graspfom.serve, "remote:HOST:PORT"
        from benchmarks.policies.remote import make_remote_policy

        return make_remote_policy(name, dict(overrides or {}))
    if ":" in name:  # a user's own factory, "package.module:function"
        module, _, attr = name.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"policy factory {name!r} cannot be imported: {e}") from e
        return factory(dict(overrides or {}), env=env)
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; available: {sorted(POLICIES)}, 'module:factory' or "
                         "'remote:HOST:PORT'")
    return POLICIES[name](dict(overrides or {}), env)
