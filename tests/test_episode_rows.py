"""Episode rows count what the env counted: a real episode with a pruned object, a lost one and a cleared one."""

import numpy as np
import trimesh

from benchmarks.run.episode import run_episode
from benchmarks.run.rows import AttemptRow, EpisodeKey, EpisodeRow
from envs.base import GraspEnv
from envs.objects import convex_asset
from envs.topdown_baseline import top_down_grasp
from graspfom.grasp import GraspGroup, make_transform
from graspfom.policy import PolicyOutput

BOXES = [convex_asset(trimesh.creation.box((0.04, 0.06, 0.05)), name) for name in ("box_a", "box_b", "box_c")]
#: Slot 0 and 1 rest in the workspace (±0.15 m); slot 2 rests on the table outside it and is pruned at reset.
LAYOUT = [(0.0, 0.0), (0.08, 0.0), (0.5, 0.3)]
#: Where the policy pushes slot 1 before the first attempt: on the table, outside the workspace (lost).
PUSHED_TO = (0.45, -0.3)


class FixedLayoutEnv(GraspEnv):
    """The declutter env with the boxes of :data:`BOXES` at :data:`LAYOUT`, resting upright."""

    def _layout(self, rng):
        poses = [make_transform(np.eye(3), [x, y, 0.026]) for x, y in LAYOUT]
        return self._episode_objects(rng), poses, {"placed": len(poses)}


class PushThenGrasp:
    """Pushes slot 1 out of the workspace, then grasps slot 0 top-down (ground truth) every time."""

    name = "push-then-grasp"

    def __init__(self, env: GraspEnv) -> None:
        self.env, self.calls = env, 0

    def reset(self, rng: np.random.Generator) -> None:
        self.calls = 0

    def __call__(self, obs) -> PolicyOutput:
        sim = self.env.sim
        if self.calls == 0:
            sim.set_object_pose(1, make_transform(np.eye(3), [*PUSHED_TO, 0.026]))
        self.calls += 1
        row = top_down_grasp(self.env.scene_assets[0], sim.object_pose(0), self.env.T_world_cam)
        return PolicyOutput(GraspGroup(row[None]))


def test_episode_row_counts_pruned_lost_and_cleared_objects():
    env = FixedLayoutEnv(object_set=BOXES, objects=[b.name for b in BOXES], robot="floating", width=160, height=90,
                         render_width=96, render_height=72)
    try:
        rows = run_episode(env, PushThenGrasp(env), EpisodeKey("fixed-layout", "push-then-grasp", "h", 0, 0))
    finally:
        env.close()
    row = rows.episode
    assert [a.outcome for a in rows.attempts] == ["success"], [a.reason for a in rows.attempts]
    assert (row.objects, row.pruned, row.lost, row.cleared, row.successes) == (2, 1, 1, 1, 1)
    assert row.terminated and not row.truncated and row.end_reason == "table cleared"
    on_disk = row.to_json()
    assert (on_disk["objects"], on_disk["pruned"], on_disk["lost"], on_disk["cleared"]) == (2, 1, 1, 1)
    assert EpisodeRow.from_json(on_disk) == row
    assert AttemptRow.from_json(rows.attempts[0].to_json()) == rows.attempts[0]
    assert rows.attempts[0].lifted_slot == 0 and rows.attempts[0].graspnet_id is None
    # where the episode's time went: the reset apart, each attempt's stages (no metrics function: no t_metrics)
    assert 0 < on_disk["t_reset"] < on_disk["t_episode"]
    assert "metrics" not in rows.attempts[0].timings and rows.attempts[0].timings["step"] > 0
