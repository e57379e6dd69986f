"""The soccer `Physics`: named accessors for the robot, ball and goals, and the native macro-action runner."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator

import mujoco
import mujoco.rollout
import numpy as np
from dm_control.mujoco import engine
from dm_control.rl import control

from tasks import state as state_lib

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
# The warnings MuJoCo counts when it resets a diverged simulation; named in the error message.
_DIVERGED = {int(mujoco.mjtWarning.mjWARN_BADQPOS): "QPOS", int(mujoco.mjtWarning.mjWARN_BADQVEL): "QVEL",
             int(mujoco.mjtWarning.mjWARN_BADQACC): "QACC"}
TRAJECTORY_RATE_HZ = 50.0  # sampling rate of `last_trajectory`, in simulated time


@contextlib.contextmanager
def sensors_skipped(models: Iterable[mujoco.MjModel]) -> Iterator[None]:
    """Skip the sensor stage on `models` for the duration of a macro action's rollout.

    Nothing reads a rollout's per-step sensor values: the live data's `mj_forward` after each macro action computes
    the sensors the caller sees. The stage (its accelerometer needs `mj_rnePostConstraint`) is about 6 % of a physics
    step, and skipping it leaves the trajectory bit-identical, because sensors feed nothing back into the dynamics.
    """
    saved = [(m, m.opt.disableflags) for m in models]
    for m, _ in saved:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    try:
        yield
    finally:
        for m, flags in reversed(saved):  # in reverse, so a model listed twice ends with its first, original flags
            m.opt.disableflags = flags


class SoccerPhysics(engine.Physics):
    """dm_control Physics with the accessors that task code, loggers and the hardware emulator use.

    Everything is looked up by name in the MJCF: bodies `trunk` and `ball`, joints `root` and `ball_root`, and the sites
    `opponent_goal_left_post` / `opponent_goal_right_post` on the goal line.
    """

    # -- world measurements -------------------------------------------------------------------------------------------
    def robot_pose(self) -> np.ndarray:
        """(x, y, heading) of the trunk in the field frame; heading is the yaw of the trunk's forward (+x) axis."""
        xpos = self.named.data.xpos["trunk"]
        xmat = self.named.data.xmat["trunk"].reshape(3, 3)
        return np.array([xpos[0], xpos[1], np.arctan2(xmat[1, 0], xmat[0, 0])])

    def ball_position(self) -> np.ndarray:
        """(x, y, z) of the ball's centre."""
        return self.named.data.xpos["ball"].copy()

    def post_positions(self, goal: str = "opponent_goal") -> tuple[np.ndarray, np.ndarray]:
        """Ground positions (x, y) of the left and right posts, as an attacker facing `goal` sees them."""
        left = self.named.data.site_xpos[f"{goal}_left_post"][:2].copy()
        right = self.named.data.site_xpos[f"{goal}_right_post"][:2].copy()
        return left, right

    def measurements(self) -> dict[str, np.ndarray]:
        """The world measurements the state is computed from (ground truth)."""
        pose = self.robot_pose()
        left, right = self.post_positions()
        return {"robot_xy": pose[:2], "robot_heading": pose[2], "ball_xy": self.ball_position()[:2],
                "left_post_xy": left, "right_post_xy": right}

    def state_vector(self) -> np.ndarray:
        """The 27 state variables from ground-truth measurements."""
        return state_lib.compute_state(**self.measurements())

    # -- placing things at reset (never during an action) ---------------------------------------------------------------
    def place_robot(self, x: float, y: float, heading: float) -> None:
        """Put the robot, in its `home` keyframe stance, at (x, y) facing `heading`."""
        key = self.model.key("home").id
        adr = self.model.jnt_qposadr[self.model.joint("root").id]
        nq_robot = self._robot_nq()
        self.data.qpos[adr : adr + nq_robot] = self.model.key_qpos[key, adr : adr + nq_robot]
        self.data.qpos[adr : adr + 2] = (x, y)
        self.data.qpos[adr + 3 : adr + 7] = (np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2))
        self.data.ctrl[:] = self.model.key_ctrl[key]

    def place_ball(self, x: float, y: float) -> None:
        radius = self.named.model.geom_size["ball"][0]
        self.named.data.qpos["ball_root"] = (x, y, radius, 1.0, 0.0, 0.0, 0.0)

    def _robot_nq(self) -> int:
        # The robot's joints are the ones before the ball's free joint (the scene includes the robot first).
        return int(self.model.jnt_qposadr[self.model.joint("ball_root").id])

    # -- trajectories ----------------------------------------------------------------------------------------------------
    def qpos_index(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[self.model.joint(joint).id])


class MacroRunner:
    """Runs one macro action's open-loop control sequence natively with `mujoco.rollout`.

    The rollout starts from the physics' current full state, and the physics is left in the state after the last control
    row, so the dm_control `Environment` only adds bookkeeping. A scratch `MjData` keeps the live one untouched on error.
    `begin` and `finish` are the two halves of `run`, for batches of worlds rolled out together (`tasks.batch`).
    """

    def __init__(self, physics: SoccerPhysics) -> None:
        self._model = physics.model.ptr
        self._scratch = mujoco.MjData(self._model)
        self._nstate = mujoco.mj_stateSize(self._model, _FULL)
        self._state0 = np.empty(self._nstate)
        self._qpos0 = 1  # time comes first in mjSTATE_FULLPHYSICS, then qpos
        self._stride = max(1, round(1.0 / (TRAJECTORY_RATE_HZ * self._model.opt.timestep)))
        self._out: np.ndarray | None = None

    def begin(self, physics: SoccerPhysics) -> np.ndarray:
        """The full state a macro action starts from (a view, valid until the next `begin`)."""
        mujoco.mj_getState(self._model, physics.data.ptr, self._state0, _FULL)
        if not np.all(np.isfinite(self._state0)):
            raise control.PhysicsError("the physics state is not finite (NaN or Inf) before a macro action")
        return self._state0

    def run(self, physics: SoccerPhysics, ctrl: np.ndarray) -> dict[str, np.ndarray]:
        """Apply `ctrl` (n_steps, nu), one row per physics step. Returns the trajectory sampled at 50 Hz.

        The trajectory holds `time` (T,) and `qpos` (T, nq), starting with the state before the first step.
        Raises `control.PhysicsError` if the simulation diverges.
        """
        state0 = self.begin(physics)
        n = ctrl.shape[0]
        if self._out is None or self._out.shape[1] != n:
            self._out = np.empty((1, n, self._nstate))
        with sensors_skipped([self._model]):
            mujoco.rollout.rollout(self._model, self._scratch, state0, ctrl[None], state=self._out,
                                   initial_warmstart=physics.data.qacc_warmstart[None])
        # The warm start keeps the next solve identical to a stepped loop.
        return self.finish(physics, self._out[0], ctrl, warmstart=self._scratch.qacc_warmstart)

    def check(self, states: np.ndarray) -> None:
        """PhysicsError unless the rollout `states` from `begin`'s state ran its whole macro action (what went bad is
        named from this runner's own data, which ran it unless a batch did: `tasks.batch`)."""
        t0, final = self._state0[0], states[-1]
        # MuJoCo answers a non-finite or huge state by resetting the data (time back to 0) and carrying on: inside a
        # rollout that would silently teleport the world, so the clock must have advanced by exactly n steps.
        expected = t0 + len(states) * self._model.opt.timestep
        if not np.all(np.isfinite(final)) or abs(final[0] - expected) > 0.5 * self._model.opt.timestep:
            bad = [name for w, name in _DIVERGED.items() if self._scratch.warning[w].number > 0]
            where = f" (bad {'/'.join(bad)})" if bad else ""
            raise control.PhysicsError(
                f"simulation diverged during a macro action at t={t0:.2f} s{where}; "
                "the episode cannot continue: reset the environment")

    def finish(self, physics: SoccerPhysics, states: np.ndarray, ctrl: np.ndarray,
               warmstart: np.ndarray | None = None, *, checked: bool = False) -> dict[str, np.ndarray]:
        """Check the rollout `states` (n_steps, nstate) that started from `begin`'s state (unless the caller has:
        `checked`, a batch that checks every world before any adopts), and adopt the last one."""
        model, data = self._model, physics.data.ptr
        if not checked:
            self.check(states)
        final = states[-1]
        # Restoring the rollout's final state.
        mujoco.mj_setState(model, data, final, _FULL)
        if warmstart is not None:
            data.qacc_warmstart[:] = warmstart
        data.ctrl[:] = ctrl[-1]
        mujoco.mj_forward(model, data)
        sampled = np.concatenate([self._state0[None], states[self._stride - 1 :: self._stride]])
        return {"time": sampled[:, 0].copy(), "qpos": sampled[:, self._qpos0 : self._qpos0 + model.nq].copy()}
