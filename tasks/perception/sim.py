"""The simulated head camera as the perception source of the soccer tasks.

    perception = CameraPerception(env.physics)           # after tasks.load(...)
    meas = perception.measurements(env.physics)          # the keys of SoccerPhysics.measurements()
    state = tasks.state.compute_state(**meas)
    perception.status                                    # visible flags, confidence, ages

What comes from the camera and what from ground truth, in `measurements()` (the camera on its own, as the perception
benchmark scores it; the tasks' camera mode instead calls `ego_measurements(physics, prior_pose=belief)` and fuses
the detections in the world model, tasks/perception/world_model.py, without the simulator's pose):
- the ball and the two posts are measured egocentrically (x ahead, y left of the trunk) from the rendered frame;
- the robot's pose (x, y, heading) is the ground truth, and it turns the egocentric measurements into the field-frame
  `ball_xy`, `left_post_xy`, `right_post_xy` that `compute_state` takes.
The pose (or `prior_pose`) is also the prior that tells the left post from the right one, and the goal's orientation
(for placing the post on the goal line).

Lost targets: a target not seen in this frame keeps its last estimate, held in the field frame (so it stays put in the
world as the robot moves), with `age_s` (simulated seconds) and `age_frames` since it was last seen. Before the first
sighting of an episode the ball is assumed at `ball_prior_xy` (the centre spot) and the posts at their map positions
(the field is known), with age inf and confidence 0. A new episode (simulated time going back) or `reset()` clears it.

Rendering: `mujoco.Renderer` offscreen at 320 x 240 by default, shadows off (about 3x faster on the CPU renderer with this
camera, see the README) and multisampling off (about 2x), with the robot's own visual geoms drawn, so its arms and body occlude
what is behind them. The camera is the model's `head_cam`; `fovy_deg` renders it with another vertical field of view
without touching the model. A lens with distortion (the model's `head_cam_dist`) is rendered as a wider pinhole view
at `render_size` and warped into the distorted image (lens.py); `update_scene` + `warp` do the same for another
renderer (the benchmark's segmentation).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from tasks import gl  # noqa: E402
from tasks.field import FieldParams  # noqa: E402
from tasks.perception.camera import CameraConfigError, CameraModel, Upright, from_mujoco  # noqa: E402
from tasks.perception.detect import Detections, DetectorConfig, detect  # noqa: E402
from tasks.perception.ego import EgoMeasurement, EgoPoint, Limits, ego_measurement, post_priors  # noqa: E402
from tasks.perception.lens import LensWarp, set_fovy  # noqa: E402
from tasks.perception.lines import LineConfig, line_points  # noqa: E402

TARGETS = ("ball", "left_post", "right_post")
ATTITUDES = ("nominal", "imu", "true")
_LINES = LineConfig()


@dataclass
class TargetStatus:
    """What is known of one target now."""

    visible: bool = False  # seen in the latest frame
    confidence: float = 0.0  # of the latest sighting; 0 before the first one
    age_s: float = math.inf  # simulated seconds since last seen (0 when visible)
    age_frames: float = math.inf  # frames since last seen
    ever_seen: bool = False
    world_xy: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))  # the estimate in use (held if not seen)
    ego_xy: np.ndarray | None = None  # this frame's egocentric measurement, when visible
    pixel: tuple[float, float] | None = None


@dataclass
class PerceptionStatus:
    ball: TargetStatus
    left_post: TargetStatus
    right_post: TargetStatus
    frames: int = 0
    time: float = 0.0
    unlabelled_posts: int = 0


def _rot2(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def trunk_attitude(physics: Any) -> tuple[float, float, float]:
    """(roll, pitch, height) of the trunk relative to its heading-aligned ground frame."""
    r = physics.named.data.xmat["trunk"].reshape(3, 3)
    pitch = math.asin(max(-1.0, min(1.0, -float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    return roll, pitch, float(physics.named.data.xpos["trunk"][2])


class CameraPerception:
    """Measurements from the rendered head camera (see the module docstring)."""

    def __init__(self, physics: Any, *, camera: str = "head_cam", width: int = 320, height: int = 240,
                 fovy_deg: float | None = None, shadows: bool = False, attitude: str = "nominal",
                 detector: DetectorConfig | None = None, limits: Limits | None = None, field: FieldParams | None = None,
                 ball_prior_xy: tuple[float, float] = (0.0, 0.0), lines: LineConfig | None = _LINES,
                 multisample: bool = False) -> None:
        if attitude not in ATTITUDES:
            raise ValueError(f"CameraPerception attitude: expected one of {list(ATTITUDES)}, got {attitude!r}")
        model = physics.model.ptr
        self.camera_name = camera
        self.camera: CameraModel = from_mujoco(model, camera, width=width, height=height, fovy_deg=fovy_deg)
        # A distorted lens is rendered as a wider pinhole view and warped (lens.py); a pinhole one directly.
        self.lens = LensWarp(self.camera.intrinsics) if any(self.camera.intrinsics.dist) else None
        self._fovy_override = self.lens.render_fovy_deg if self.lens is not None else fovy_deg
        self.render_size = self.lens.render_size if self.lens is not None else (width, height)
        self.attitude = attitude
        self.detector = detector or DetectorConfig()
        self.limits = limits or Limits()
        self.lines = lines  # None: the field markings are not detected
        self.field = field or FieldParams()
        self.ball_radius = float(physics.named.model.geom_size["ball"][0])
        self.ball_prior_xy = np.asarray(ball_prior_xy, dtype=np.float64)
        if self.ball_prior_xy.shape != (2,) or not np.all(np.isfinite(self.ball_prior_xy)):
            raise ValueError(f"CameraPerception ball_prior_xy: expected 2 finite numbers, got {ball_prior_xy!r}")
        rw, rh = self.render_size
        if rw > model.vis.global_.offwidth or rh > model.vis.global_.offheight:
            raise CameraConfigError(
                f"CameraPerception: a {rw}x{rh} render exceeds the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight} (<visual><global offwidth/offheight>)")
        # Multisampling is the model's <visual><quality offsamples> (4 by default), read when the GL context is made:
        # on the CPU renderer it doubles the render's cost (25.6 against 12.1 ms measured here, 2026-12-16) and
        # detection does not need anti-aliased edges, so this camera's context is made without it (the model's
        # setting is restored at once: other renderers, a video's, keep it).
        samples = model.vis.quality.offsamples
        model.vis.quality.offsamples = samples if multisample else 0
        try:
            self._renderer = gl.renderer(model, height=rh, width=rw)
        except Exception as e:  # no GL backend: name the usual fix
            raise RuntimeError(f"CameraPerception: cannot create an offscreen renderer ({e}); set MUJOCO_GL=egl (or "
                               "osmesa) before importing mujoco") from e
        finally:
            model.vis.quality.offsamples = samples
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0  # sites are markers, not things a camera sees
        self._model = model
        self._upright = Upright(self.camera)  # the standing robot's level view; rebuilt per frame for other attitudes
        self.last_frame: np.ndarray | None = None
        self.last_detections: Detections | None = None
        self.last_ego: EgoMeasurement | None = None
        self._last_time = -math.inf
        self.reset()

    # -- lifecycle ---------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything seen (a new episode)."""
        self.status = PerceptionStatus(TargetStatus(), TargetStatus(), TargetStatus())
        self._last_seen_time = dict.fromkeys(TARGETS, -math.inf)
        self._last_seen_frame = dict.fromkeys(TARGETS, -math.inf)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> CameraPerception:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- the pieces ----------------------------------------------------------------------------------------------------
    def render(self, physics: Any) -> np.ndarray:
        """The head camera's RGB frame (H x W x 3 uint8) of the physics' current state."""
        if self._renderer is None:
            raise RuntimeError("CameraPerception: closed")
        if physics.model.ptr is not self._model:
            raise ValueError("CameraPerception: this physics has another model than the one it was built for")
        return self.render_data(physics.data.ptr)

    def render_data(self, data: mujoco.MjData) -> np.ndarray:
        """The frame of any `MjData` of this camera's model (kinematics and `mj_camlight` done): what the robot sees
        in that state (a recording's scratch state, say)."""
        if self._renderer is None:
            raise RuntimeError("CameraPerception: closed")
        r = self._renderer
        self._update_scene(r, data)
        return self.warp(r.render())

    def warp(self, render: np.ndarray, nearest: bool = False) -> np.ndarray:
        """This camera's image of a render made with `update_scene` (the lens's distortion; unchanged if pinhole)."""
        return render if self.lens is None else self.lens.warp(render, nearest)

    def update_scene(self, renderer: mujoco.Renderer, physics: Any) -> None:
        """Set up `renderer` (this one, or another such as a segmentation renderer) with this camera's view."""
        self._update_scene(renderer, physics.data.ptr)

    def _update_scene(self, renderer: mujoco.Renderer, data: mujoco.MjData) -> None:
        renderer.update_scene(data, camera=self.camera_name, scene_option=self._option)
        if self._fovy_override is not None:
            set_fovy(renderer.scene, self._fovy_override)

    def attitude_of(self, physics: Any) -> dict[str, float]:
        """The trunk attitude the projection assumes: nominal (standing), IMU (roll and pitch) or true (and height)."""
        if self.attitude == "nominal":
            return {}
        roll, pitch, height = trunk_attitude(physics)
        out = {"trunk_roll": roll, "trunk_pitch": pitch}
        if self.attitude == "true":
            out["trunk_height"] = height
        return out

    def ego_measurements(self, physics: Any, image: np.ndarray | None = None,
                         prior_pose: np.ndarray | None = None) -> EgoMeasurement:
        """This frame's egocentric measurements (rendered now unless `image` is given).

        `prior_pose` (x, y, heading) labels the posts and orients the goal line: a world model's belief. Without it
        the ground-truth pose does; with a NaN heading (the pose is not known) the posts are labelled without a prior.
        """
        img = self.render(physics) if image is None else image
        pose = physics.robot_pose() if prior_pose is None else np.asarray(prior_pose, dtype=np.float64)
        priors = post_priors(pose, self.field)
        attitude = self.attitude_of(physics)
        upright = Upright(self.camera, **attitude) if attitude else self._upright
        det = detect(img, self.detector, upright)
        ego = ego_measurement(det, self.camera, ball_radius=self.ball_radius, post_radius=self.field.post_radius,
                              goal_width=self.field.goal_width, post_height=self.field.goal_height, limits=self.limits,
                              **priors, **attitude)
        if self.lines is not None:
            ego = dataclasses.replace(ego, line_points=line_points(img, self.camera, self.lines, **attitude))
        self.last_frame, self.last_detections, self.last_ego = img, det, ego
        return ego

    # -- the task's interface ----------------------------------------------------------------------------------------
    def measurements(self, physics: Any) -> dict[str, np.ndarray]:
        """World measurements with the keys of `SoccerPhysics.measurements()`, from the camera (see the docstring)."""
        now = float(physics.data.time)
        # A new episode: time went back, or stands at 0 (consecutive resets; a repeated call at 0 sees the same frame).
        if now < self._last_time or now <= 0.0:
            self.reset()
        self._last_time = now
        ego = self.ego_measurements(physics)
        pose = physics.robot_pose()
        robot_xy, heading = pose[:2].copy(), float(pose[2])
        to_world = _rot2(heading)
        st = self.status
        st.frames += 1
        st.time = now
        st.unlabelled_posts = ego.unlabelled_posts
        map_left, map_right = physics.post_positions()
        priors = {"ball": self.ball_prior_xy, "left_post": map_left, "right_post": map_right}
        for name in TARGETS:
            seen: EgoPoint | None = getattr(ego, name)
            t: TargetStatus = getattr(st, name)
            if seen is not None:
                t.visible, t.ever_seen, t.confidence = True, True, seen.confidence
                t.ego_xy = np.array(seen.xy)
                t.pixel = seen.pixel
                t.world_xy = robot_xy + to_world @ t.ego_xy
                self._last_seen_time[name], self._last_seen_frame[name] = now, st.frames
            else:
                t.visible, t.ego_xy, t.pixel = False, None, None
                if not t.ever_seen:
                    t.world_xy = np.asarray(priors[name], dtype=np.float64).copy()
            t.age_s = now - self._last_seen_time[name]
            t.age_frames = float(st.frames - self._last_seen_frame[name])
        return {"robot_xy": robot_xy, "robot_heading": np.float64(heading), "ball_xy": st.ball.world_xy.copy(),
                "left_post_xy": st.left_post.world_xy.copy(), "right_post_xy": st.right_post.world_xy.copy()}
