"""Policy registry: name → factory taking ``key=value`` overrides.

    make_policy("topdown", {"width_margin": "0.03"})

Every policy follows :class:`graspfom.policy.Policy`. A name ``"package.module:function"`` plugs in a
user's policy without registering it: ``function(overrides: dict, env=env) -> Policy`` (sweep workers
import it, so the module must be importable there).
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

from benchmarks.overrides import apply_overrides


def _topdown(overrides: Mapping[str, Any]):
    from benchmarks.policies.topdown import TopDownConfig, TopDownPolicy

    return TopDownPolicy(apply_overrides(TopDownConfig(), overrides))


def _random(overrides: Mapping[str, Any]):
    from benchmarks.policies.random_policy import RandomConfig, RandomPolicy

    return RandomPolicy(apply_overrides(RandomConfig(), overrides))


def _with_approach_filter(policy, enabled: bool):
    from benchmarks.policies.approach import ApproachFiltered

    return ApproachFiltered(policy) if enabled else policy


def _antipodal(overrides: Mapping[str, Any]):
    """AntipodalConfig fields, and ``sweep_filter=on|off`` (benchmarks.policies.approach; on by default)."""
    from benchmarks.policies.antipodal import AntipodalConfig, AntipodalPolicy
    from benchmarks.policies.approach import split_filter_override

    overrides, sweep = split_filter_override(overrides)
    return _with_approach_filter(AntipodalPolicy(apply_overrides(AntipodalConfig(), overrides)), sweep)


def _graspfom(overrides: Mapping[str, Any]):
    """Policy fields (``checkpoint``, ``meshes``, ...), model fields (``N_ref=2``, ``updater=off``, ...) and
    ``sweep_filter=on|off`` (benchmarks.policies.approach; on by default)."""
    import dataclasses

    from benchmarks.policies.approach import split_filter_override
    from graspfom.model import ModelConfig
    from graspfom.policy import MODEL_ALIASES, GraspFoMPolicy, GraspFoMPolicyConfig

    overrides, sweep = split_filter_override(overrides)
    policy_fields = {f.name for f in dataclasses.fields(GraspFoMPolicyConfig)} - {"model"}
    config = apply_overrides(GraspFoMPolicyConfig(), {k: v for k, v in overrides.items() if k in policy_fields})
    model_overrides = {k: v for k, v in overrides.items() if k not in policy_fields}
    if model_overrides:
        typed = apply_overrides(ModelConfig(), model_overrides, aliases=MODEL_ALIASES)
        names = [MODEL_ALIASES.get(k, k) for k in model_overrides]
        config = dataclasses.replace(config, model={n: getattr(typed, n) for n in names})
    return _with_approach_filter(GraspFoMPolicy(config), sweep)


def _oracle(overrides: Mapping[str, Any], env: Any = None):
    from benchmarks.policies.oracle import OracleConfig, OraclePolicy

    return OraclePolicy(env, apply_overrides(OracleConfig(), overrides))


POLICIES: dict[str, Callable[[Mapping[str, Any]], Any]] = {
    "topdown": _topdown,
    "random": _random,
    "antipodal": _antipodal,
    "graspfom": _graspfom,
    "oracle": _oracle,
}
#: Policies that read ground truth from the env (they get ``env=``).
NEEDS_ENV = frozenset({"oracle"})


def make_policy(name: str, overrides: Mapping[str, Any] | None = None, env: Any = None):
    """Builds the policy ``name``; an unknown name raises ``ValueError`` listing the registered ones.

    ``env`` is passed to ground-truth policies (:data:`NEEDS_ENV`) and ignored by the others.
    """
    if ":" in name:  # a user's own factory, "package.module:function"
        import importlib

        module, _, attr = name.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"policy factory {name!r} cannot be imported: {e}") from e
        return factory(dict(overrides or {}), env=env)
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; available: {sorted(POLICIES)} or 'module:factory'")
    if name in NEEDS_ENV:
        return POLICIES[name](dict(overrides or {}), env=env)
    return POLICIES[name](dict(overrides or {}))
