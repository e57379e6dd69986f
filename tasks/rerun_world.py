"""Logging the simulated world to rerun: the field and robot geometry once, then body poses over simulated time.

Entity layout (noun paths, as in rerun's examples):

| path                          | what                                                   | when            |
|-------------------------------|--------------------------------------------------------|-----------------|
| `world`                       | view coordinates (right-handed, z up)                  | static          |
| `world/field/<geom>`          | carpet, lines, centre circle (world-body geoms)        | static          |
| `world/field/<body>/<geom>`   | goals: posts, crossbar, nets (static bodies)           | static          |
| `world/robot/<body>/<geom>`   | the robot's visual geoms, in their body's frame        | static          |
| `world/robot/<body>`          | the body's pose in the world (Transform3D)             | per sample      |
| `world/ball/<geom>`, `world/ball` | the ball's geometry, then its pose                 | static / sample |
| `world/robot/<head>/head_cam` | pinhole + the robot's view (lens warped; `camera=True`) | per frame       |
| `action`                      | the macro action being executed (TextLog)              | per action      |
| `world/robot/trunk/action_label` | the same, as a label floating above the robot       | per action      |
| `reward`, `return`            | reward of each action and the running episode return   | per action      |
| `state/<name>`                | the 27 state variables (`tasks.state.STATE_NAMES`)     | per action      |
| `outcome`                     | how the episode ended (TextLog)                        | per episode     |

Timelines: `sim_time` (duration: simulated seconds; each logged episode starts where the previous one logged here
ended, so one recording plays like a film of the recorded episodes), `action` (sequence: macro actions logged so far),
`episode` (sequence: the caller's episode index). Body poses are sampled from the task's `last_trajectory` (qpos at
50 Hz of simulated time) by `mj_kinematics` on a scratch `MjData`, never from the live simulation state, so logging does
not perturb the physics. Series are buffered per episode and written column-wise with `send_columns`. The geoms'
archetypes and the bodies' entity paths come from `tasks.rerun_geometry`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from robosapien_io import atomic
from robosapien_io.args import ENV_SEED, Parser, int_at_least, run_script
from robosapien_io.rrd import check_name, file_recording_id, new_recording
from tasks import gl
from tasks.actions import ACTION_NAMES
from tasks.rerun_geometry import Layout, entity_name, geom_archetype, layout, part, visual_geoms, xyzw

_LABEL_HEIGHT = 0.3  # m above the robot's root body: where the action label floats


def _sim_time(seconds: Any) -> rr.TimeColumn:
    """The `sim_time` index of a column: seconds, rounded to the nanosecond (rerun's own conversion of float seconds
    truncates, so 3.6 s became 3.599999999 s and an action's last pose fell just before its outcome)."""
    ns = np.rint(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn("sim_time", duration=ns.astype("timedelta64[ns]"))


# --------------------------------------------------------------------------------------------------------------------
# Finding MuJoCo inside whatever environment we were given


def unwrap_env(env: Any) -> Any:
    """The dm_control-style environment (with `.physics`) behind `env`: itself, or one found inside a gymnasium wrapper."""
    seen: set[int] = set()
    todo = [env]
    while todo:
        obj = todo.pop(0)
        if obj is None or id(obj) in seen:
            continue
        seen.add(id(obj))
        if hasattr(obj, "physics") and hasattr(obj.physics, "model"):
            return obj
        for attr in ("unwrapped", "_env", "env", "dm_env", "_dm_env", "base_env"):
            try:
                todo.append(getattr(obj, attr, None))
            except Exception:  # noqa: BLE001 - wrappers may raise on odd attributes; keep looking elsewhere
                continue
    raise TypeError(
        f"cannot find a MuJoCo physics in {type(env).__name__}: expected a dm_control Environment (with .physics) "
        "or a gymnasium env wrapping one (env.unwrapped._env / .env / .physics)"
    )


def _raw_model(physics: Any) -> mujoco.MjModel:
    model = physics.model
    return getattr(model, "ptr", model)


def _raw_data(physics: Any) -> mujoco.MjData:
    data = physics.data
    return getattr(data, "ptr", data)


def _physics_time(physics: Any) -> float:
    return float(physics.time()) if callable(getattr(physics, "time", None)) else float(_raw_data(physics).time)


# --------------------------------------------------------------------------------------------------------------------
# The world logger


@dataclass
class _Buffer:
    """What one episode logged since the last flush: per-sample poses and per-action series, written column-wise."""

    pose_time: list[np.ndarray] = field(default_factory=list)
    pose_action: list[np.ndarray] = field(default_factory=list)
    pose_xpos: list[np.ndarray] = field(default_factory=list)  # (T, bodies, 3) per chunk
    pose_xquat: list[np.ndarray] = field(default_factory=list)  # (T, bodies, 4), rerun order (x, y, z, w)
    time: list[float] = field(default_factory=list)
    action_index: list[int] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    ret: list[float] = field(default_factory=list)
    state: list[np.ndarray] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    label_time: list[float] = field(default_factory=list)
    label_action: list[int] = field(default_factory=list)


class WorldLogger:
    """Logs a MuJoCo soccer world to a rerun recording: static geometry once, then per-episode poses and series.

    `recording` is the rerun stream to write to (None: rerun's current global recording; `attach` sets it later).
    `rate_hz` is the pose sampling rate (at most the trajectory's 50 Hz; 25 Hz halves the file size, about 45 bytes per
    body and sample). Data is buffered and written column-wise every `flush_every` actions and when an episode ends.
    `camera=True` also renders the head camera at `camera_hz` into `.../head_cam` (MUJOCO_GL=egl without a display;
    costly: off by default).
    """

    def __init__(self, recording: rr.RecordingStream | None = None, *, rate_hz: float = 25.0, flush_every: int = 20,
                 camera: bool = False, camera_name: str = "head_cam", camera_hz: float = 5.0,
                 camera_size: tuple[int, int] = (320, 240), robot_root: str = "trunk", ball: str = "ball") -> None:
        if not (isinstance(rate_hz, int | float) and rate_hz > 0):
            raise ValueError(f"WorldLogger rate_hz must be a number > 0, got {rate_hz!r}")
        if isinstance(flush_every, bool) or not isinstance(flush_every, int) or flush_every < 1:
            raise ValueError(f"WorldLogger flush_every must be an integer >= 1, got {flush_every!r}")
        if camera and not (isinstance(camera_hz, int | float) and camera_hz > 0):
            raise ValueError(f"WorldLogger camera_hz must be a number > 0, got {camera_hz!r}")
        self.recording = recording
        self.rate_hz = float(rate_hz)
        self.flush_every = flush_every
        self.camera = bool(camera)
        self.camera_name = camera_name
        self.camera_hz = float(camera_hz)
        self.camera_size = camera_size
        self.robot_root = robot_root
        self.ball = ball
        self._static_keys: set[tuple] = set()
        self._model: mujoco.MjModel | None = None
        self._scratch: mujoco.MjData | None = None
        self._layout: Layout | None = None
        self._head: Any = None  # tasks.perception.sim.CameraPerception: the robot's own view, lens and all
        self._physics: Any = None  # the bound model's physics, which the head camera is built from
        self._cam_entity: str | None = None
        self._label_entity: str | None = None
        self._buf = _Buffer()
        self._episode = 0
        self._offset = 0.0  # sim_time of this episode's t = 0
        self._clock = -np.inf  # sim_time of the last logged sample
        self._local_last = -np.inf  # episode time of the last logged sample
        self._next_frame = 0.0
        self._n_actions = 0  # across the recording: the `action` timeline
        self._return = 0.0
        self._in_episode = False

    # -- plumbing ------------------------------------------------------------------------------------------------

    def attach(self, recording: rr.RecordingStream | None) -> None:
        """Write to `recording` from now on (the experiment recorder calls this)."""
        self.recording = recording

    def continue_after(self, sim_time: float, n_actions: int) -> None:
        """Start this recording's timelines after `sim_time` and action `n_actions`: the part of a resumed run, which
        shares the earlier part's recording id, then plays after it instead of over it."""
        self._clock = max(self._clock, float(sim_time))
        self._n_actions = max(self._n_actions, int(n_actions))

    def blueprint(self) -> rrb.ContainerLike:
        """The episode layout: the 3D world (and the head camera) beside reward, state and action views."""
        world: Any = rrb.Spatial3DView(name="world", origin="world")
        if self.camera:
            cam = self._cam_entity or f"world/robot/head/{part(self.camera_name)}"
            world = rrb.Vertical(world, rrb.Spatial2DView(name="head camera", origin=cam), row_shares=[2, 1])
        return rrb.Horizontal(
            world,
            rrb.Vertical(
                rrb.TimeSeriesView(name="reward", origin="/", contents=["reward", "return"]),
                rrb.TimeSeriesView(name="state", origin="state"),
                rrb.TextLogView(name="actions", origin="/", contents=["action", "outcome"]),
                row_shares=[1, 2, 1],
            ),
            column_shares=[3, 2],
            name="episode",
        )

    def _log(self, path: str, *args: Any, **kwargs: Any) -> None:
        rr.log(path, *args, recording=self.recording, **kwargs)

    def _send(self, path: str, indexes: Iterable[Any], columns: Iterable[Any]) -> None:
        rr.send_columns(path, indexes=indexes, columns=columns, recording=self.recording)

    def _bind_model(self, model: mujoco.MjModel) -> None:
        if model is self._model:
            return
        self.flush()  # buffered poses belong to the previous model's bodies
        self._model = model
        self._scratch = mujoco.MjData(model)
        self._layout = layout(model, self.robot_root, self.ball)
        if self._head is not None:
            self._head.close()
            self._head = None

    # -- static --------------------------------------------------------------------------------------------------

    def log_static(self, env: Any) -> None:
        """Log the world's geometry (field, goals, robot, ball) as static data; a second call for the same model is a no-op."""
        physics = unwrap_env(env).physics
        model = _raw_model(physics)
        self._bind_model(model)
        self._physics = physics
        key = (model.nbody, model.ngeom, model.geom_size.tobytes(), model.geom_pos.tobytes(), model.geom_type.tobytes())
        if key in self._static_keys:
            return
        self._static_keys.add(key)
        lay, d = self._layout, self._scratch
        assert lay is not None and d is not None
        self._log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        d.qpos[:] = model.qpos0
        mujoco.mj_kinematics(model, d)
        for b, path in zip(lay.static + lay.dynamic, lay.static_paths + lay.dynamic_paths, strict=True):
            if b in lay.static and b > 0:
                self._log(path, rr.Transform3D(translation=d.xpos[b], quaternion=xyzw(d.xquat[b])), static=True)
            for g in visual_geoms(model, b):
                arch = geom_archetype(model, g)
                if arch is not None:
                    self._log(f"{path}/{entity_name(model, mujoco.mjtObj.mjOBJ_GEOM, g, 'geom')}", arch, static=True)
        if self.camera:
            self._log_camera_static(model)
        if lay.robot_bodies:
            self._label_entity = f"{lay.dynamic_paths[lay.dynamic.index(lay.robot_bodies[0])]}/action_label"
            # Where the label floats is fixed in the trunk's frame: logged once, and each action sends its label alone.
            self._log(self._label_entity, rr.Points3D.from_fields(positions=[[0.0, 0.0, _LABEL_HEIGHT]], radii=0.004,
                                                                  colors=[255, 255, 255], show_labels=True), static=True)
        for name in _state_names():
            self._log(f"state/{name}", rr.SeriesLines(names=name), static=True)
        self._log("reward", rr.SeriesPoints(names="reward", markers="circle"), static=True)
        self._log("return", rr.SeriesLines(names="return"), static=True)

    def head_camera(self) -> Any:
        """The robot's head camera as its perception renders it (`tasks.perception.sim.CameraPerception` at
        `camera_size`, the lens's distortion included): the logged frames are its frames."""
        if self._head is None:
            if self._physics is None:
                raise RuntimeError("WorldLogger: log_static or log_reset first")
            from tasks.perception.sim import CameraPerception  # OpenCV: only with camera=True

            w, h = self.camera_size
            self._head = CameraPerception(self._physics, camera=self.camera_name, width=w, height=h)
        return self._head

    def _log_camera_static(self, model: mujoco.MjModel) -> None:
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera_name)
        if cam < 0:
            raise ValueError(f"camera=True, but the model has no camera named {self.camera_name!r}")
        lay = self._layout
        assert lay is not None
        paths = dict(zip(lay.dynamic + lay.static, lay.dynamic_paths + lay.static_paths, strict=True))
        self._cam_entity = f"{paths[int(model.cam_bodyid[cam])]}/{part(self.camera_name)}"
        intr = self.head_camera().camera.intrinsics
        self._log(self._cam_entity, rr.Transform3D(translation=model.cam_pos[cam], quaternion=xyzw(model.cam_quat[cam])),
                  static=True)
        # The logged images are the robot's view: the wide-angle lens's distorted image (tasks/perception/lens.py).
        # rerun's Pinhole has no distortion model, so it carries the lens's camera matrix (its centre focal length and
        # principal point, the `Intrinsics` detection undistorts with): rays and 3D points line up with the image near
        # its centre and drift outwards towards its edges (barrel distortion: the image shows less there than a pinhole
        # of that focal length would; about 122 degrees across against the pinhole's 110 at 320x240). The principal point
        # moves by half a pixel: rerun's pixel (0, 0) is the top-left pixel's corner, the project's its centre.
        # MuJoCo cameras look along -z with y up: rerun's RUB.
        self._log(self._cam_entity, rr.Pinhole(focal_length=[intr.fx, intr.fy], principal_point=[intr.cx + 0.5, intr.cy + 0.5],
                                               width=intr.width, height=intr.height, camera_xyz=rr.ViewCoordinates.RUB,
                                               image_plane_distance=0.3), static=True)

    # -- per episode ---------------------------------------------------------------------------------------------

    def log_reset(self, env: Any, episode_index: int) -> None:
        """Start logging episode `episode_index` of `env`; call it just before or just after `env.reset()`.

        No pose is logged yet: the experiment hook calls this before the reset, when the env still shows the end of its
        previous episode. The reset state is the first row of the first action's trajectory, so it is logged with that
        action (an env that keeps no trajectory shows its robot from the end of the first action on).
        """
        if self._in_episode:
            self.end_episode(None)
        base = unwrap_env(env)
        self._bind_model(_raw_model(base.physics))
        self._physics = base.physics
        self._episode = int(episode_index)
        self._offset = 0.0 if not np.isfinite(self._clock) else self._clock + 1.0 / self.rate_hz
        self._local_last = -np.inf
        self._next_frame = 0.0
        self._return = 0.0
        self._in_episode = True

    def log_step(self, env: Any, action: Any, reward: float, state: np.ndarray | None = None,
                 info: dict | None = None) -> None:
        """Log one macro action: the poses sampled during it, its label, reward and the state after it.

        `state` defaults to `info["state"]`, then to the physics' ground-truth state (no observation noise).
        """
        base = unwrap_env(env)
        self._bind_model(_raw_model(base.physics))
        if not self._in_episode:
            raise RuntimeError("WorldLogger.log_step called before log_reset")
        # Checked before anything is buffered, so that a refused step leaves the episode's log as it was.
        if reward is None:
            raise ValueError("reward is None: a dm_env FIRST time step, not a macro action (call env.reset() before "
                             "the first env.step())")
        if state is None:
            state = (info or {}).get("state")
        if state is None:
            state = state_of(base)
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        if state.size != len(_state_names()):
            raise ValueError(f"state has {state.size} variables, expected {len(_state_names())} (tasks.state.STATE_NAMES)")
        times, qpos = self._trajectory(base)
        start = self._offset + max(self._local_last, 0.0)
        self._n_actions += 1
        k = self._n_actions
        self._sample_poses(times, qpos, k)
        self._return += float(reward)
        b = self._buf
        b.labels.append(self._label(action))
        b.label_time.append(start)
        b.label_action.append(k)
        b.time.append(self._clock if np.isfinite(self._clock) else start)
        b.action_index.append(k)
        b.reward.append(float(reward))
        b.ret.append(self._return)
        b.state.append(state)
        if len(b.time) >= self.flush_every:
            self.flush()

    def end_episode(self, outcome: str | None = None) -> None:
        """Write the episode's buffered data, and its outcome if given."""
        self.flush()
        if outcome is not None and np.isfinite(self._clock):
            idx = [_sim_time([self._clock]), rr.TimeColumn("action", sequence=[self._n_actions]),
                   rr.TimeColumn("episode", sequence=[self._episode])]
            self._send("outcome", idx, rr.TextLog.columns(text=[f"episode {self._episode}: {outcome}"]))
        self._in_episode = False

    def flush(self) -> None:
        """Write what is buffered (column-wise, one call per entity)."""
        b, self._buf = self._buf, _Buffer()
        lay = self._layout
        ep = self._episode
        if b.pose_time and lay is not None:
            t = np.concatenate(b.pose_time)
            idx = [_sim_time(t), rr.TimeColumn("action", sequence=np.concatenate(b.pose_action)),
                   rr.TimeColumn("episode", sequence=np.full(t.size, ep))]
            xpos, xquat = np.concatenate(b.pose_xpos), np.concatenate(b.pose_xquat)
            for j, path in enumerate(lay.dynamic_paths):
                self._send(path, idx, rr.Transform3D.columns(translation=xpos[:, j], quaternion=xquat[:, j]))
        if b.labels:
            idx = [_sim_time(b.label_time),
                   rr.TimeColumn("action", sequence=np.asarray(b.label_action)),
                   rr.TimeColumn("episode", sequence=np.full(len(b.labels), ep))]
            self._send("action", idx, rr.TextLog.columns(text=b.labels))
            if self._label_entity is not None:
                # The same label floats above the robot in the 3D view (at the static point logged with the geometry).
                self._send(self._label_entity, idx, rr.Points3D.columns(labels=b.labels))
        if b.time:
            idx = [_sim_time(b.time),
                   rr.TimeColumn("action", sequence=np.asarray(b.action_index)),
                   rr.TimeColumn("episode", sequence=np.full(len(b.time), ep))]
            self._send("reward", idx, rr.Scalars.columns(scalars=np.asarray(b.reward)))
            self._send("return", idx, rr.Scalars.columns(scalars=np.asarray(b.ret)))
            states = np.vstack(b.state)
            for i, name in enumerate(_state_names()):
                self._send(f"state/{name}", idx, rr.Scalars.columns(scalars=states[:, i]))

    def close(self) -> None:
        """Flush what is buffered and release the renderer."""
        if self._in_episode:
            self.end_episode(None)
        self.flush()
        if self._head is not None:
            self._head.close()
            self._head = None

    def _label(self, action: Any) -> str:
        try:
            a = int(np.asarray(action).reshape(-1)[0])
        except (TypeError, ValueError, IndexError):
            return str(action)
        return ACTION_NAMES[a] if 0 <= a < len(ACTION_NAMES) else f"action {a}"

    # -- sampling ------------------------------------------------------------------------------------------------

    def _trajectory(self, base: Any) -> tuple[np.ndarray, np.ndarray]:
        """Episode times and qpos rows not logged yet; the current state when the task keeps no trajectory."""
        physics = base.physics
        model = _raw_model(physics)
        now = _physics_time(physics)
        traj = getattr(getattr(base, "task", None), "last_trajectory", None)
        if not traj:
            t, q = np.array([now]), _raw_data(physics).qpos.copy()[None]
        else:
            try:
                t = np.asarray(traj["time"], dtype=np.float64).reshape(-1)
                q = np.asarray(traj["qpos"], dtype=np.float64)
            except (KeyError, TypeError) as exc:
                raise ValueError(f"task.last_trajectory must be a dict with 'time' (T,) and 'qpos' (T, nq): {exc!r}") from exc
            if q.ndim != 2 or q.shape != (t.size, model.nq):
                raise ValueError(f"task.last_trajectory['qpos'] has shape {q.shape}, expected ({t.size}, {model.nq})")
            if t.size and abs(t[-1] - now) > 1e-6:
                # Times relative to the macro action: the trajectory always ends in the current state.
                t = t + (now - t[-1])
        keep = t > self._local_last + 1e-9
        # Repeated times (a reset state listed twice) hold one state: keep the last row of each.
        keep[:-1] &= np.diff(t) > 1e-9
        t, q = t[keep], q[keep]
        if t.size > 1 and np.min(np.diff(t)) < 1.0 / self.rate_hz - 1e-9:
            t, q = _decimate(t, q, 1.0 / self.rate_hz, self._local_last)
        return t, q

    def _sample_poses(self, times: np.ndarray, qpos: np.ndarray, action_index: int) -> None:
        if times.size == 0:
            return
        model, d, lay = self._model, self._scratch, self._layout
        assert model is not None and d is not None and lay is not None
        bodies = np.asarray(lay.dynamic, dtype=np.int64)
        xpos = np.empty((times.size, bodies.size, 3))
        xquat = np.empty((times.size, bodies.size, 4))
        for i, row in enumerate(qpos):
            d.qpos[:] = row
            mujoco.mj_kinematics(model, d)
            xpos[i] = d.xpos[bodies]
            xquat[i] = d.xquat[bodies]
            if self.camera and times[i] >= self._next_frame - 1e-9:
                self._log_frame(self._offset + times[i])
                self._next_frame = times[i] + 1.0 / self.camera_hz
        b = self._buf
        b.pose_time.append(self._offset + times)
        b.pose_action.append(np.full(times.size, action_index))
        b.pose_xpos.append(xpos)
        b.pose_xquat.append(xyzw(xquat))
        self._local_last = float(times[-1])
        self._clock = self._offset + self._local_last

    def _log_frame(self, t: float) -> None:
        assert self._model is not None and self._scratch is not None
        if self._cam_entity is None:
            self._log_camera_static(self._model)
        mujoco.mj_camlight(self._model, self._scratch)
        blob = _jpeg(self.head_camera().render_data(self._scratch))
        self._send(self._cam_entity, [_sim_time([t]),
                                      rr.TimeColumn("action", sequence=[self._n_actions]),
                                      rr.TimeColumn("episode", sequence=[self._episode])],
                   rr.EncodedImage.columns(blob=[blob], media_type=["image/jpeg"]))


def _state_names() -> tuple[str, ...]:
    from tasks.state import STATE_NAMES

    return STATE_NAMES


def _decimate(t: np.ndarray, q: np.ndarray, period: float, last: float) -> tuple[np.ndarray, np.ndarray]:
    """Keep samples at least `period` apart (counting from the last logged one), always keeping the final state."""
    keep = np.zeros(t.size, dtype=bool)
    nxt = last + period if np.isfinite(last) else -np.inf
    for i, ti in enumerate(t):
        if ti >= nxt - 1e-9:
            keep[i] = True
            nxt = ti + period
    keep[-1] = True
    return t[keep], q[keep]


def _jpeg(img: np.ndarray) -> bytes:
    return rr.Image(img).compress(jpeg_quality=80).blob.as_arrow_array().to_pylist()[0]


def state_of(base: Any) -> np.ndarray:
    """The 27 state variables of a tasks environment, from its physics' named accessors (ground truth)."""
    physics = base.physics
    if callable(getattr(physics, "state_vector", None)):
        return np.asarray(physics.state_vector(), dtype=np.float64)
    from tasks.state import compute_state

    try:
        pose = np.asarray(physics.robot_pose(), dtype=np.float64).reshape(-1)
        ball = np.asarray(physics.ball_position(), dtype=np.float64).reshape(-1)
        posts = np.asarray(physics.post_positions(), dtype=np.float64)
    except AttributeError as exc:
        raise ValueError(
            "log_step needs the state: pass it, put it in info['state'], or use a physics with robot_pose(), "
            f"ball_position() and post_positions() ({exc})"
        ) from exc
    return compute_state(pose[:2], pose[-1], ball[:2], posts[0][:2], posts[1][:2])


# --------------------------------------------------------------------------------------------------------------------
# One recorded episode, for users of `tasks` alone


def _observation_state(obs: Any) -> np.ndarray:
    if isinstance(obs, dict):
        if "state" in obs:
            return np.asarray(obs["state"], dtype=np.float64)
        return np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1) for v in obs.values()])
    return np.asarray(obs, dtype=np.float64)


def _policy_fn(policy: Any) -> Callable[[np.ndarray], Any]:
    if hasattr(policy, "act") and callable(policy.act):
        return policy.act
    if callable(policy):
        return policy
    raise TypeError(f"policy must be callable(state) -> action or have .act(state), got {type(policy).__name__}")


def _rrd_path(path: str | Path) -> Path:
    p = check_name(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the folder for recording {str(p)!r}: {exc}") from exc
    return p


def record_episode(env: Any, policy: Any, path: str | Path, *, seed: int | None = None, camera: bool = False,
                   max_actions: int | None = None, app_id: str = "robosapien", png: str | Path | None = None) -> Path:
    """Run one episode of a tasks environment with `policy` and save it as a rerun recording at `path` (.rrd).

    `env` is a dm_control Environment (e.g. `tasks.load("scoring_test", seed=0)`), a gymnasium env wrapping one, or a
    task name for `tasks.load`. `policy(state) -> action` (or an object with `.act`; `.reset()` is called if present).
    `seed` seeds the reset (gymnasium `reset(seed=...)`; for dm_control the task's random state is reseeded). Returns
    the path. The episode ends when the env says so, or after `max_actions` actions. `png`: also render four stills of
    the same episode with MuJoCo's renderer (camera `overview`) into that PNG file (a stand-in for a viewer screenshot).
    """
    return _record(env, policy, path, seed=seed, camera=camera, max_actions=max_actions, app_id=app_id, png=png).path


@dataclass(frozen=True)
class _Recorded:
    path: Path
    outcome: str | None  # tasks.soccer.OUTCOMES, or None for an episode that max_actions cut short
    actions: int
    sim_time_s: float  # from the reset to the episode's end


def _record(env: Any, policy: Any, path: str | Path, *, seed: int | None, camera: bool, max_actions: int | None,
            app_id: str, png: str | Path | None) -> _Recorded:
    """`record_episode`, and how the episode went (for the command line's outcome line)."""
    p = _rrd_path(path)
    if isinstance(env, str):
        import tasks

        env = tasks.load(env, seed=seed)
    act = _policy_fn(policy)
    if callable(getattr(policy, "reset", None)):
        policy.reset()
    rec = rr.RecordingStream(app_id, recording_id=file_recording_id(p, "robosapien"))  # as imitq's one-off recordings
    rec.set_log_time_enabled(False)
    logger = WorldLogger(rec, camera=camera)
    # Written beside `path` and renamed over it once complete: an error or Ctrl-C leaves an earlier file as it was.
    with atomic.replacing(p) as tmp:
        rec.save(tmp, default_blueprint=rrb.Blueprint(logger.blueprint(), collapse_panels=True))
        try:
            base, stills, outcome, n, sim_time_s = _play(env, act, logger, seed, max_actions, png is not None)
        finally:
            logger.close()
            rec.flush()
            rec.disconnect()  # the footer: the file is complete (and closed) before it is renamed
    if png is not None:
        render_stills(_raw_model(base.physics), stills, Path(png), title=f"{p.name}: {outcome or 'cut'} after {n} actions")
    return _Recorded(p, None if outcome is None else str(outcome), n, sim_time_s)


def _play(env: Any, act: Callable[[Any], Any], logger: WorldLogger, seed: int | None, max_actions: int | None,
          stills_wanted: bool) -> tuple[Any, list[tuple[float, np.ndarray, str]], Any, int, float]:
    """`record_episode`'s episode: reset, then act until the env ends it or `max_actions`; logs every action. Returns
    the unwrapped env, the stills, the outcome, the actions taken and the simulated seconds they took."""
    gym = hasattr(env, "observation_space") and hasattr(env, "action_space")
    if gym:
        obs, info = env.reset(seed=seed)
    else:
        base = unwrap_env(env)
        task = getattr(base, "task", None)
        if seed is not None and task is not None:
            task.reseed(seed)  # what a seeded gymnasium reset does: the scoring cycle restarts at its first position
        ts = env.reset()
        obs, info = ts.observation, {}
    logger.log_static(env)
    logger.log_reset(env, 0)
    base = unwrap_env(env)
    start = _physics_time(base.physics)
    stills: list[tuple[float, np.ndarray, str]] = []
    if stills_wanted:
        stills.append((_physics_time(base.physics), _raw_data(base.physics).qpos.copy(), "start"))
    outcome = None
    n = 0
    while max_actions is None or n < max_actions:
        state = _observation_state(obs)
        action = act(state)
        if gym:
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        else:
            ts = env.step(action)
            obs, reward, info, done = ts.observation, ts.reward or 0.0, {}, ts.last()
        n += 1
        logger.log_step(env, action, float(reward), _observation_state(obs), info)
        if stills_wanted:
            traj = getattr(base.task, "last_trajectory", None) or {}
            label = logger._label(action)
            for t, q in zip(traj.get("time", ()), traj.get("qpos", ()), strict=False):
                stills.append((float(t), np.array(q), label))
        outcome = info.get("outcome") if isinstance(info, dict) else None
        if outcome is None:
            outcome = getattr(getattr(unwrap_env(env), "task", None), "outcome", None)
        if done:
            break
    logger.end_episode(str(outcome) if outcome is not None else ("truncated" if n == max_actions else None))
    return base, stills, outcome, n, _physics_time(base.physics) - start


def render_stills(model: mujoco.MjModel, samples: list[tuple[float, np.ndarray, str]], path: Path, *,
                  n: int = 4, camera: str | None = None, size: tuple[int, int] = (480, 360), title: str = "",
                  distance: float = 1.6) -> Path:
    """Render `n` evenly spaced (time, qpos, label) samples with MuJoCo's renderer and tile them into one PNG.

    `camera` names a model camera; by default a free camera follows the midpoint of the robot and the ball.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not samples:
        raise ValueError("render_stills needs at least one sample")
    picks = [samples[int(round(i))] for i in np.linspace(0, len(samples) - 1, min(n, len(samples)))]
    data = mujoco.MjData(model)
    w, h = size
    if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise ValueError(f"render_stills: the model has no camera named {camera!r}")
    lay = layout(model)
    follow = [b for b in (lay.robot_bodies[:1] + [lay.ball_body]) if b >= 0]
    free = mujoco.MjvCamera()
    free.type = mujoco.mjtCamera.mjCAMERA_FREE
    free.distance, free.azimuth, free.elevation = distance, 25.0, -25.0  # behind the robot, towards the goal
    frames = []
    with gl.renderer(model, height=h, width=w) as renderer:
        for _, qpos, _ in picks:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            if camera is None:
                free.lookat[:] = np.mean(data.xpos[follow], axis=0) if follow else 0.0
            renderer.update_scene(data, camera=camera if camera is not None else free)
            frames.append(renderer.render().copy())
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 2.7), squeeze=False)
    for ax, img, (t, _, label) in zip(axes[0], frames, picks, strict=True):
        ax.imshow(img)
        ax.set_title(f"t = {t:.1f} s  ({label})", fontsize=9)
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic.replacing(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """`python -m tasks.rerun_world`: record one episode of a task to an .rrd file (and optionally a PNG of stills)."""

    import tasks

    parser = Parser(prog="python -m tasks.rerun_world", description=main.__doc__)
    parser.add_argument("--task", default="scoring_test", choices=tasks.TASK_NAMES)
    parser.add_argument("--policy", default="handcoded", help="'handcoded', 'random', or an action index 0-3")
    parser.add_argument("--seed", type=ENV_SEED, default=0)
    parser.add_argument("--position", type=int, default=None, help="scoring-test ball position 0-9")
    parser.add_argument("--max-actions", type=int_at_least(1), default=None,
                        help="stop after this many macro actions (default: when the episode ends)")
    parser.add_argument("--camera", action="store_true", help="also log head-camera images (slow)")
    parser.add_argument("--png", default=None, help="also render four stills of the episode into this .png file")
    parser.add_argument("--out", default="logs/episode.rrd",
                        help="the .rrd file to write (default %(default)s); an existing file is refused, not replaced")
    args = parser.parse_args(argv)
    args.out = str(Path(args.out).expanduser())

    if args.position is not None and args.task != "scoring_test":  # the training task draws its own situations
        parser.error(f"--position applies to --task scoring_test only, not {args.task}")

    def refuse(message: str) -> NoReturn:  # a file's problem, not the command line's: one line, no usage block
        parser.exit(2, f"{parser.prog}: error: {message}\n")

    try:  # before the episode is set up: a recording is never overwritten (imitq's recorder keeps earlier files too)
        new_recording(args.out)
    except (FileExistsError, ValueError) as exc:
        refuse(f"--out {exc}")
    if args.png is not None:
        args.png = str(Path(args.png).expanduser())
        try:  # the stills are rendered after the .rrd is written: a --png that cannot be would leave that alone
            atomic.check_writable_file(args.png)
        except atomic.OutputPathError as exc:
            refuse(f"--png {exc}")
        if Path(args.png).suffix.lower() != ".png":  # the stills are PNG bytes; an .rrd name would replace a recording
            parser.error(f"--png names the stills' PNG file, which must end in .png, got {args.png!r}")

    kwargs = {"position": args.position} if args.position is not None else {}
    try:
        env = tasks.load(args.task, seed=args.seed, **kwargs)
    except ValueError as exc:  # a --position outside the ten slots
        parser.error(str(exc))
    if args.policy == "handcoded":
        from tasks.behaviors import HandCodedPolicy

        policy: Any = HandCodedPolicy()
    elif args.policy == "random":
        rng = np.random.default_rng(args.seed)
        policy = lambda state: int(rng.integers(4))  # noqa: E731
    elif args.policy in {"0", "1", "2", "3"}:
        policy = lambda state, a=int(args.policy): a  # noqa: E731
    else:
        parser.error(f"--policy must be handcoded, random or 0-3, got {args.policy!r}")
    try:
        done = _record(env, policy, args.out, seed=args.seed, camera=args.camera, max_actions=args.max_actions,
                       app_id="robosapien", png=args.png)
    except ValueError as exc:
        refuse(str(exc))
    position = getattr(env.task, "position", None)  # the scoring test's ball slot (its first, 0, unless given)
    how = done.outcome if done.outcome is not None else "cut short by --max-actions"
    print(f"{args.task}{'' if position is None else f', ball position {position}'}, policy {args.policy}, seed {args.seed}: "
          f"{how} after {done.actions} action{'' if done.actions == 1 else 's'} ({done.sim_time_s:.1f} s simulated)")
    print(f"wrote {done.path}" + (f" and {args.png}" if args.png else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(run_script(main))
