"""Recording: every frame of each attempt's motion reaches the video file."""

import cv2
import gymnasium
import numpy as np
import trimesh

from envs.objects import convex_asset
from envs.topdown_baseline import highest_object_grasp
from envs.wrappers import RecordAttemptVideo
from graspfom.registration import register_envs


def test_record_attempt_video(tmp_path):
    register_envs()
    obj = convex_asset(trimesh.creation.box((0.04, 0.06, 0.05)), "box")
    env = gymnasium.make("GraspFoM-Single-v0", object_set=[obj], robot="floating", width=64, height=36,
                         render_width=96, render_height=72, render_mode="rgb_array_list")
    env = RecordAttemptVideo(env, tmp_path, name_prefix="t")
    _, info = env.reset(seed=0)
    attempts, done = 0, False
    while not done and attempts < 2:
        _, _, terminated, truncated, info = env.step(highest_object_grasp(env, info))
        attempts += 1
        done = terminated or truncated
    env.close()
    assert len(env.written) == 1
    cap = cv2.VideoCapture(str(env.written[0]))
    frames = []
    ok, frame = cap.read()
    while ok:
        frames.append(frame)
        ok, frame = cap.read()
    cap.release()
    assert frames[0].shape == (72, 96, 3)
    assert len(frames) > 1 + 5 * attempts  # the reset view plus many frames per attempt
    assert np.abs(frames[1].astype(int) - frames[len(frames) // 2].astype(int)).mean() > 0  # it moves
