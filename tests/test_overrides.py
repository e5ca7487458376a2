"""key=value overrides onto frozen dataclass configs."""

from dataclasses import dataclass

import pytest

from graspfom.overrides import apply_overrides, parse_overrides


@dataclass(frozen=True)
class _Cfg:
    K: int = 8
    use_updater: bool = True
    lam: float = 0.5
    name: str = "a"
    steps: tuple[int, ...] = (1, 2)
    limit: int | None = None


def test_parse_and_apply_with_types_and_aliases():
    cfg = apply_overrides(_Cfg(), parse_overrides(["K=4", "updater=off", "lam=0.25", "steps=3,4", "limit=none"]),
                          aliases={"updater": "use_updater"})
    assert cfg == _Cfg(K=4, use_updater=False, lam=0.25, steps=(3, 4), limit=None)
    assert apply_overrides(_Cfg(), {"limit": "7"}).limit == 7


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["K4"])
    with pytest.raises(ValueError, match=r"unknown override 'Q'.*valid: \['K'"):
        apply_overrides(_Cfg(), {"Q": "1"})
    with pytest.raises(ValueError, match="expected int"):
        apply_overrides(_Cfg(), {"K": "four"})
    with pytest.raises(ValueError, match="expected one of"):
        apply_overrides(_Cfg(), {"use_updater": "maybe"})


def test_ablation_variant_folders_are_named_by_their_overrides():
    from benchmarks.cli import variant_name

    assert variant_name({"N_ref": "2", "updater": "off"}) == "N_ref=2_updater=off"
    assert variant_name({"checkpoint": "runs/K4/model.pt", "N_ref": "2"}) == "checkpoint=K4_N_ref=2"
    assert variant_name({"checkpoint": "model.pt"}) == "checkpoint=model.pt"
    assert variant_name({}) == "base"
