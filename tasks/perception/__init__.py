"""Head-camera perception: the orange ball, both goals' posts and the field lines, from rendered or real frames.

- `camera`: intrinsics, extrinsics (camera pose in the trunk frame), projection onto the ground plane;
- `detect`: colour segmentation and blob analysis (OpenCV);
- `ego`: detections to egocentric ball and post positions, post labels, confidences;
- `posts`: a goal's two posts on the map, and the robot pose a sighting of both fixes;
- `world_model`: the belief over the robot's pose and the ball, fused from measurements and odometry;
- `sim`: `CameraPerception(physics)`, the simulated head camera as the tasks' measurement source;
- `real`: `CameraSource`, a `cv2.VideoCapture` camera as the robot environment's `PerceptionSource`, and the
  checkerboard calibration command (`python -m tasks.perception.real calibrate ...`).

The function `detect.detect` is not re-exported: the name is the module's. Importing this package is light: the
names below load their module (OpenCV's among them) on first use, so the robot environment and the world model, which
need only `posts`, do not load OpenCV; `sim` (mujoco rendering) and `real` (cameras) load on first use.
See tasks/perception/README.md.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "camera": ("CameraConfigError", "CameraModel", "Extrinsics", "Intrinsics", "from_mujoco"),
    "detect": ("ColorRange", "Detections", "DetectorConfig", "FrameError"),
    "ego": ("EgoMeasurement", "EgoPoint", "Limits", "ego_measurement"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'tasks.perception' has no attribute {name!r}")
    return getattr(importlib.import_module(f"tasks.perception.{module}"), name)
