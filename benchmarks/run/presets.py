"""Named protocol presets for ``graspfom-bench --preset``.

``vgn-pile`` / ``vgn-packed`` follow VGN/GIGA's clutter-removal protocol (5 objects, pile or packed,
a floating hand, a round ends after 2 consecutive failures; GSR and DR as they define them), so our
numbers line up with their tables. The success test stays ours: strict (exactly one object lifted and
held), where VGN counts any closed hand that still touches something.
"""

from __future__ import annotations

from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    "vgn-pile": {"env_id": "GraspFoM-Clutter-v0",
                 "env_kwargs": {"num_objects": 5, "robot": "floating", "max_consecutive_failures": 2}},
    "vgn-packed": {"env_id": "GraspFoM-Packed-v0",
                   "env_kwargs": {"num_objects": 5, "robot": "floating", "max_consecutive_failures": 2}},
}


def preset(name: str) -> dict[str, Any]:
    """A copy of preset ``name``; an unknown name lists the available ones."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; available: {sorted(PRESETS)}")
    p = PRESETS[name]
    return {"env_id": p["env_id"], "env_kwargs": dict(p["env_kwargs"])}
