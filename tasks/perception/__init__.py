"""Head-camera perception: the orange ball, both goals' posts and the field lines, from rendered or real frames.

- `camera`: intrinsics, extrinsics (camera pose in the trunk frame), projection onto the ground plane;
- `detect`: colour segmentation and blob analysis (OpenCV);
- `ego`: detections to egocentric ball and post positions, post labels, confidences;
- `posts`: a goal's two posts on the map, and the robot pose a sighting of both fixes;
- `world_model`: the belief over the robot's pose and the ball, fused from measurements and odometry;
- `sim`: `CameraPerception(physics)`, the simulated head camera as the tasks' measurement source;
- `real`: `CameraSource`, a `cv2.VideoCapture` camera as the robot environment's `PerceptionSource`, and the
  checkerboard calibration command (`python -m tasks.perception.real calibrate ...`).

The function `detect.detect` is not re-exported: the name is the module's. Importing this package is light:
`sim` (mujoco rendering) and `real` (cameras) load on first use.
See tasks/perception/README.md.
"""

from tasks.perception.camera import CameraConfigError, CameraModel, Extrinsics, Intrinsics, from_mujoco
from tasks.perception.detect import ColorRange, Detections, DetectorConfig, FrameError
from tasks.perception.ego import EgoMeasurement, EgoPoint, Limits, ego_measurement

__all__ = ["CameraConfigError", "CameraModel", "ColorRange", "DetectorConfig", "Detections", "EgoMeasurement",
           "EgoPoint", "Extrinsics", "FrameError", "Intrinsics", "Limits", "ego_measurement", "from_mujoco"]
