"""Video of whole grasp attempts, written with OpenCV.

Gymnasium's ``RecordVideo`` keeps only the *last* frame of a list that ``render()`` returns (and
needs moviepy), so an ``rgb_array_list`` env would record one still per attempt. This wrapper keeps
every frame: the view after reset, each attempt's motion, the view after it.

    env = RecordAttemptVideo(gymnasium.make("GraspFoM-Clutter-v0", render_mode="rgb_array_list"), "videos/")
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np


class RecordAttemptVideo(gym.Wrapper):
    """Writes one ``.mp4`` per recorded episode with every rendered frame (mp4v codec).

    Args:
        env: an env made with ``render_mode="rgb_array_list"`` (or ``"rgb_array"``: one frame per call).
        video_folder: output folder (created).
        episode_trigger: episode index → record it? Default: every episode.
        name_prefix: file names are ``{name_prefix}-episode-{k}.mp4``.
        fps: frame rate; default the env's ``metadata["render_fps"]``.
    """

    def __init__(self, env: gym.Env, video_folder: str | Path, episode_trigger: Callable[[int], bool] | None = None,
                 name_prefix: str = "graspfom", fps: int | None = None) -> None:
        super().__init__(env)
        if env.render_mode not in ("rgb_array", "rgb_array_list"):
            raise ValueError(
                f"RecordAttemptVideo needs render_mode 'rgb_array_list' or 'rgb_array', got {env.render_mode!r}"
            )
        self.video_folder = Path(video_folder)
        self.video_folder.mkdir(parents=True, exist_ok=True)
        self.episode_trigger = episode_trigger or (lambda episode: True)
        self.name_prefix = name_prefix
        self.fps = int(fps or env.metadata.get("render_fps", 25))
        self.episode_id = -1
        self.frames: list[np.ndarray] = []
        self.recording = False
        self.written: list[Path] = []

    def _capture(self) -> None:
        out = self.env.render()
        self.frames.extend(out if isinstance(out, list) else [out])

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        self._flush()
        obs, info = self.env.reset(**kwargs)
        self.episode_id += 1
        self.recording = bool(self.episode_trigger(self.episode_id))
        if self.recording:
            self._capture()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.recording:
            self._capture()
            if terminated or truncated:
                self._flush()
        return obs, reward, terminated, truncated, info

    def _flush(self) -> None:
        if self.recording and self.frames:
            path = self.video_folder / f"{self.name_prefix}-episode-{self.episode_id}.mp4"
            write_video(path, self.frames, self.fps)
            self.written.append(path)
        self.frames = []
        self.recording = False

    def close(self) -> None:
        self._flush()
        super().close()


def write_video(path: str | Path, frames: list[np.ndarray], fps: int) -> Path:
    """Writes (H, W, 3) uint8 RGB frames to ``path`` (mp4v); all frames must share one size."""
    if not frames:
        raise ValueError(f"write_video({str(path)!r}): no frames to write")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise OSError(f"OpenCV could not open a video writer for {path}")
    try:
        for i, frame in enumerate(frames):
            if frame.shape[:2] != (h, w):
                raise ValueError(f"frame {i} has shape {frame.shape}, expected ({h}, {w}, 3)")
            writer.write(cv2.cvtColor(np.ascontiguousarray(frame, dtype=np.uint8), cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return Path(path)
