"""The real robot as a `dm_env.Environment` with the simulated tasks' specs, rewards and outcomes.

One step = one macro action through the `ActionExecutor` (command 3.2 s, STOP, 0.4 s pause), then one measurement from
the perception source, turned into the 27 state variables by `tasks.state.compute_state`, the same function the
simulation uses. Rewards and outcomes follow tasks/soccer.py: -1 per action; a goal ("success") adds +1000, the ball out
("failure") or a fall adds -400, both LAST with discount 0; at 300 s of robot time (84 actions of 3.6 s) the episode
ends as "timeout", LAST with discount 1. An emergency stop (or a watchdog STOP) ends it as "aborted", LAST with
discount 1.

Missing perception: a piece not measured this step (ball not seen, pose not fixed) keeps its last estimate, and its
age (robot seconds) is in `env.estimate_age_s`. Older than `max_age_s` (default 3 actions), or never seen in this
episode, it is asked of the `fallback` source (the operator console on a real robot) or else raises PerceptionError:
the robot is already stopped, since every action ends with STOP before anything is measured.

With a `world_model` (`tasks.perception.world_model.WorldModel`; `make_robot_env` gives one to a head camera), every
measurement and the executed action's odometry go through it instead: the pose is predicted from the primitive and
corrected by the posts, the field lines and the centre circle, the ball is predicted (pushed when walked into) and
corrected when seen, and the state is computed from the belief. The scoring test's start pose is known (the operator or
the emulator puts the robot there, as a referee would), a training situation's is not: a ready phase turns the robot
in place until the belief is localised and has seen the ball (`_get_ready`; not part of the episode). A lost target is
then predicted, not stale: only a pose or a ball never measured goes to the `fallback`.

Outcomes: a source that can tell (the emulator, the operator) reports them; otherwise they are detected from the ball
estimate with the simulation's rules (with a world model, only where they hold for the ball within two standard
deviations of the belief), and confirmed by the `confirm_outcome` of the source or of the fallback where
they have one (the operator console).
"""

from __future__ import annotations

import math
from typing import Any

import dm_env
import numpy as np
from dm_env import specs

from tasks import TASK_NAMES
from tasks.field import FieldParams
from tasks.hardware.errors import EmergencyStop, PerceptionError
from tasks.hardware.executor import ACTIONS, MACRO_ACTION_S, ActionExecutor, action_name
from tasks.hardware.perception import Measurement, PerceptionSource
from tasks.perception import world_model as world_model_lib
from tasks.perception.posts import pose_from_posts, post_positions
from tasks.rules import EVENT_REWARD, STEP_REWARD, TIME_LIMIT, ball_event
from tasks.state import STATE_DIM, compute_state


class RobotEnv(dm_env.Environment):
    """The RoboSapien on a real (or emulated) field; see the module docstring for the rules."""

    def __init__(self, executor: ActionExecutor, perception: PerceptionSource, *, task: str = "scoring_test",
                 field: FieldParams | None = None, time_limit_s: float = TIME_LIMIT,
                 max_age_s: float = 3 * MACRO_ACTION_S, fallback: PerceptionSource | None = None,
                 owns_transmitter: bool = True, world_model: Any = None) -> None:
        if task not in TASK_NAMES:
            raise ValueError(f"task: expected one of {list(TASK_NAMES)}, got {task!r}")
        if not time_limit_s > 0:
            raise ValueError(f"time_limit_s: expected a positive number, got {time_limit_s!r}")
        if not max_age_s >= 0:
            raise ValueError(f"max_age_s: expected a number >= 0, got {max_age_s!r}")
        for name in ("reset", "measure"):
            if not callable(getattr(perception, name, None)):
                raise TypeError(f"perception: {type(perception).__name__} has no {name}(); see PerceptionSource")
        self.executor, self.perception, self.fallback = executor, perception, fallback
        self.task, self.field = task, field or FieldParams()
        self.time_limit_s, self.max_age_s = float(time_limit_s), float(max_age_s)
        self._owns_transmitter = owns_transmitter
        self.world_model = world_model  # tasks.perception.world_model.WorldModel, or None: hold the last measurement
        self._odometry: int | None = None  # the action executed since the last measurement, for the world model
        self._posts = post_positions(self.field)
        self.episode = -1
        self.situation = -1
        self._next_situation = 0
        self.steps = 0
        self.ready_turns = 0  # the turns of this episode's ready phase (`_get_ready`)
        self.outcome: str | None = None
        self.last_measurement: Measurement | None = None
        self._est: dict[str, tuple[Any, float]] = {}
        self._state = np.zeros(STATE_DIM)
        self._needs_reset = True
        self._closed = False

    # -- specs ------------------------------------------------------------------------------------------------------
    def observation_spec(self) -> dict[str, specs.Array]:
        return {"state": specs.Array((STATE_DIM,), np.float64, name="state")}

    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(len(ACTIONS), dtype=np.int64, name="action")

    @property
    def elapsed_s(self) -> float:
        """Robot time of the episode so far: 3.6 s per action, as the simulation counts it."""
        return self.steps * MACRO_ACTION_S

    @property
    def sim_time(self) -> float:
        """The episode's duration so far, named as the simulation's (the learner reports durations from it)."""
        return self.elapsed_s

    @property
    def estimate_age_s(self) -> dict[str, float]:
        """How old (robot seconds) the pose and ball estimates in the last observation are."""
        return {key: self.elapsed_s - t for key, (_, t) in self._est.items()}

    # -- perception fusion ------------------------------------------------------------------------------------------
    def _take(self, m: Measurement) -> None:
        now = self.elapsed_s
        if self.world_model is not None:
            wm = self.world_model
            wm.update_from(m, odometry=self._odometry)
            self._odometry = None  # each executed action enters the odometry once
            for key, value, age in (("robot", wm.pose, wm.pose_age), ("ball", wm.ball, wm.ball_age)):
                if math.isfinite(age):  # measured in this episode (or known at its start): predicted from then on
                    self._est[key] = (value.copy(), now - age * MACRO_ACTION_S)
            return
        pose = m.robot_pose
        if pose is None and m.left_post_ego is not None and m.right_post_ego is not None:
            pose = pose_from_posts(np.array(m.left_post_ego), np.array(m.right_post_ego), self.field)
        elif pose is None and m.own_left_post_ego is not None and m.own_right_post_ego is not None:
            pose = pose_from_posts(np.array(m.own_left_post_ego), np.array(m.own_right_post_ego), self.field, "own_goal")
        if pose is not None:
            self._est["robot"] = (np.array(pose, dtype=np.float64), now)
        ball = m.ball_xy
        if ball is None and m.ball_ego is not None and "robot" in self._est:
            x, y, h = self._est["robot"][0]
            c, s = math.cos(h), math.sin(h)
            bx, by = m.ball_ego
            ball = (x + c * bx - s * by, y + s * bx + c * by)
        if ball is not None:
            self._est["ball"] = (np.array(ball, dtype=np.float64), now)

    def _stale(self) -> list[str]:
        now = self.elapsed_s
        if self.world_model is not None:  # a belief is predicted, never stale; it needs a first measurement
            return [k for k in ("robot", "ball") if k not in self._est]
        return [k for k in ("robot", "ball") if k not in self._est or now - self._est[k][1] > self.max_age_s]

    def _measure(self) -> Measurement:
        wm = self.world_model
        if wm is not None:
            # Predict first: the executed action's odometry gives the pose the camera labels its posts with.
            if self._odometry is not None:
                wm.predict(self._odometry)
                self._odometry = None
            set_prior = getattr(self.perception, "set_prior", None)
            if set_prior is not None:
                set_prior(wm.prior_pose())
        m = self.perception.measure()
        self._take(m)
        return m

    def _get_ready(self) -> Measurement:
        """The first measurement of an episode, after a ready phase where the belief needs one.

        A world model that starts without a pose (a training situation: the robot is put down anywhere) or without the
        ball has nothing to act on until a goal's two posts and the ball are in view. The robot turns in place, one
        `READY_TURN` at a time (tasks/perception/world_model.py) and at most a full circle of its turn
        (`WorldModel.ready_turns_max`, from the world model's odometry: the robot's calibration, if given it),
        until the belief is `ready`: `localised` (a far goal seen obliquely places the robot within decimetres only; a
        nearer view fixes it) and the ball measured, as a RoboCup robot looks around before kick-off. The turns are not
        part of the episode: no steps, no reward, no robot time; the odometry of each enters the belief. An emergency
        stop during them propagates (the episode has not begun). The simulation's `start_pose="unknown"` runs the
        same phase (tasks/soccer.py)."""
        m = self._measure()
        self.ready_turns = 0
        if self.world_model is None:
            return m
        turn = world_model_lib.READY_TURN
        while not self.world_model.ready and self.ready_turns < self.world_model.ready_turns_max:
            self.executor.tick()
            self.executor.execute(turn)
            self._odometry = turn
            self.ready_turns += 1
            m = self._measure()
        return m

    def _observe(self, m: Measurement | None = None) -> Measurement:
        if m is None:
            m = self._measure()
        stale = self._stale()
        if stale and self.fallback is not None:
            say = getattr(self.fallback, "say", None)
            if say is not None:
                say(f"perception lost: {', '.join(stale)} not measured for over {self.max_age_s:.1f} s; enter them")
            extra = self.fallback.measure()
            self._take(extra)
            if m.outcome in (None, "none") and extra.outcome not in (None, "none"):
                m = extra
            stale = self._stale()
        if stale:
            raise PerceptionError(
                f"perception lost: no {' and no '.join(stale)} estimate within {self.max_age_s:.1f} s of robot time "
                "(the robot is stopped; give the environment a fallback source, e.g. OperatorConsole)")
        self.last_measurement = m
        if self.world_model is not None:
            self._state = self.world_model.state()
        else:
            pose, ball = self._est["robot"][0], self._est["ball"][0]
            self._state = compute_state(pose[:2], pose[2], ball, self._posts[0], self._posts[1])
        return m

    def _event(self, m: Measurement) -> str | None:
        if m.fallen:
            return "fall"
        if m.outcome is not None:  # the source can tell
            return None if m.outcome == "none" else m.outcome
        # A belief calls an event only where it holds for the ball within two standard deviations: a ball believed just
        # over the line is often still short of it.
        margin = 2.0 * self.world_model.ball_sd if self.world_model is not None else 0.0
        event = ball_event(self._est["ball"][0], self.field, margin)
        # A camera cannot be sure of a goal: the operator (the source itself, or the fallback console) confirms.
        confirm = getattr(self.perception, "confirm_outcome", None) or getattr(self.fallback, "confirm_outcome", None)
        if event is not None and confirm is not None:
            confirmed = confirm(event)
            return None if confirmed == "none" else confirmed
        return event

    # -- dm_env -----------------------------------------------------------------------------------------------------
    def _obs(self) -> dict[str, np.ndarray]:
        return {"state": self._state.copy()}

    def select_position(self, k: int) -> None:
        """The scoring-test position (0..9) of the next episode; later ones continue from it, as in simulation."""
        if self.task != "scoring_test":
            raise ValueError(f"select_position: positions belong to the scoring test, not to {self.task!r}")
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k < 10:
            raise ValueError(f"position: expected an int in [0, 10), got {k!r}")
        self._next_situation = int(k)

    def reset(self, *, position: int | None = None) -> dm_env.TimeStep:
        """Start an episode: STOP, then the source sets up situation k (the scoring test's position k mod 10).

        Situations run 0, 1, 2, ... per environment; `position` (scoring test) jumps to one, like the simulation's
        `select_position`."""
        if self._closed:
            raise RuntimeError("the robot environment is closed")
        if position is not None:
            self.select_position(position)
        self.executor.stop()
        self.executor.clear_emergency()
        self.episode += 1
        self.situation, self._next_situation = self._next_situation, self._next_situation + 1
        self.steps, self.outcome, self._est = 0, None, {}
        self.perception.reset(self.task, self.situation)
        if self.world_model is not None:
            start = None
            if self.task == "scoring_test":
                from tasks.soccer import SCORING_BALL_ANGLES_DEG, scoring_situation  # the simulation's: one declaration

                start = scoring_situation(self.field, self.situation % len(SCORING_BALL_ANGLES_DEG))[0]
            self.world_model.reset(robot_pose=start)
            self._odometry = None
        self._observe(self._get_ready())
        self._needs_reset = False
        return dm_env.restart(self._obs())

    def step(self, action: Any) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        self.executor.tick()
        self._odometry = ACTIONS.index(action_name(action))
        try:
            self.executor.execute(action)
        except EmergencyStop:
            self.steps += 1
            self.outcome, self._needs_reset = "aborted", True
            return dm_env.truncation(STEP_REWARD, self._obs())
        self.steps += 1
        event = self._event(self._observe())
        if event is not None:
            self.outcome, self._needs_reset = event, True
            return dm_env.termination(STEP_REWARD + EVENT_REWARD[event], self._obs())
        if self.elapsed_s >= self.time_limit_s - 1e-6:
            self.outcome, self._needs_reset = "timeout", True
            return dm_env.truncation(STEP_REWARD, self._obs())
        return dm_env.transition(STEP_REWARD, self._obs())

    def close(self) -> None:
        """STOP, then release the executor, the perception source and (if owned) the transmitter."""
        if self._closed:
            return
        self._closed = True
        try:
            self.executor.close()
        finally:
            try:
                self.perception.close()
            finally:
                if self._owns_transmitter:
                    self.executor.transmitter.close()
