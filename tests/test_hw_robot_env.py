"""The robot environment: specs as in simulation, state via tasks.state, rewards/outcomes, lost perception."""

from __future__ import annotations

import inspect
import io
import math

import dm_env
import numpy as np
import pytest

from tasks.field import FieldParams
from tasks.hardware import make_robot_env
from tasks.hardware.errors import OperatorQuit, PerceptionError
from tasks.hardware.executor import ActionExecutor, emergency_stop_all
from tasks.hardware.perception import Measurement, OperatorConsole
from tasks.hardware.robot_env import RobotEnv
from tasks.hardware.transmitters import DryTransmitter
from tasks.perception.posts import pose_from_posts, post_positions
from tasks.state import INDEX, compute_state


class Scripted:
    """A perception source that replays measurements."""

    def __init__(self, *measurements: Measurement) -> None:
        self.queue = list(measurements)
        self.resets: list[tuple[str, int]] = []
        self.closed = False

    def reset(self, task: str, episode: int) -> None:
        self.resets.append((task, episode))

    def measure(self) -> Measurement:
        return self.queue.pop(0)

    def close(self) -> None:
        self.closed = True


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += dt


def _env(source, **kw) -> tuple[RobotEnv, DryTransmitter]:
    clock = Clock()
    tx = DryTransmitter(clock=clock)
    ex = ActionExecutor(tx, clock=clock, sleep=clock.sleep, watchdog_s=None, handle_signals=False)
    return RobotEnv(ex, source, **kw), tx


def M(pose=(-0.6, 0.0, 0.0), ball=(0.3, 0.2), **kw) -> Measurement:
    return Measurement(robot_pose=pose, ball_xy=ball, **kw)


def test_specs_match_the_simulated_task():
    import tasks

    sim = tasks.load("scoring_test", seed=0)
    env, _ = _env(Scripted())
    for mine, theirs in ((env.observation_spec()["state"], sim.observation_spec()["state"]),
                         (env.action_spec(), sim.action_spec())):
        assert (mine.shape, mine.dtype, mine.name) == (theirs.shape, theirs.dtype, theirs.name)
    assert env.action_spec().num_values == sim.action_spec().num_values == 4
    assert set(env.observation_spec()) == set(sim.observation_spec()) == {"state"}


def test_state_is_the_shared_state_of_the_measured_world():
    env, tx = _env(Scripted(M(pose=(-0.6, 0.1, 0.3), ball=(0.4, -0.2))))
    ts = env.reset()
    assert ts.first() and ts.observation["state"].shape == (27,) and ts.observation["state"].dtype == np.float64
    s = ts.observation["state"]
    assert s[INDEX["robot_x"]] == -0.6 and s[INDEX["robot_heading"]] == pytest.approx(0.3)
    assert s[INDEX["ball_dist"]] == pytest.approx(math.hypot(1.0, -0.3))
    assert s[INDEX["left_post_angle"]] > s[INDEX["right_post_angle"]]
    assert s[INDEX["goal_dist"]] == pytest.approx(math.hypot(2.85, -0.1))
    assert tx.sent == ["stop"]  # reset makes sure the robot stands still


def test_field_geometry_defaults():
    left, right = post_positions(FieldParams())
    assert left.tolist() == [2.25, 0.75] and right.tolist() == [2.25, -0.75]
    assert FieldParams().ball_radius == 0.0325 and (FieldParams().length, FieldParams().width) == (4.5, 3.0)


def test_pose_from_posts_inverts_the_egocentric_posts():
    rng = np.random.default_rng(1)
    field = FieldParams()
    left, right = post_positions(field)
    for _ in range(200):
        pose = (rng.uniform(-2, 2), rng.uniform(-1.4, 1.4), rng.uniform(-math.pi, math.pi))
        s = compute_state(np.array(pose[:2]), pose[2], np.zeros(2), left, right)
        le = (s[INDEX["left_post_x_ego"]], s[INDEX["left_post_y_ego"]])
        re = (s[INDEX["right_post_x_ego"]], s[INDEX["right_post_y_ego"]])
        x, y, h = pose_from_posts(np.array(le), np.array(re), field)
        assert (x, y) == pytest.approx(pose[:2], abs=1e-9)
        assert math.remainder(h - pose[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_pose_from_posts_refuses_two_posts_seen_at_one_place():
    with pytest.raises(PerceptionError, match="same place"):
        pose_from_posts(np.array([1.0, 0.2]), np.array([1.0, 0.2]), FieldParams())


def test_the_world_model_loads_without_the_hardware_adapter():
    # The simulation's camera mode builds a world model; it must not drag the IR adapter (threads, links) along.
    import subprocess
    import sys

    code = ("import sys; from tasks.perception.world_model import WorldModel; WorldModel(); "
            "print(sorted(m for m in sys.modules if m.startswith('tasks.hardware')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_camera_style_measurements_give_the_same_state():
    field = FieldParams()
    left, right = post_positions(field)
    pose, ball = (0.2, -0.5, 2.0), (1.0, 0.4)
    s = compute_state(np.array(pose[:2]), pose[2], np.array(ball), left, right)
    ego = Measurement(ball_ego=(s[INDEX["ball_x_ego"]], s[INDEX["ball_y_ego"]]),
                      left_post_ego=(s[INDEX["left_post_x_ego"]], s[INDEX["left_post_y_ego"]]),
                      right_post_ego=(s[INDEX["right_post_x_ego"]], s[INDEX["right_post_y_ego"]]))
    env, _ = _env(Scripted(ego))
    assert np.allclose(env.reset().observation["state"], s, atol=1e-9)
    # The own (blue) goal's posts place the robot the same way (its map posts: tasks/field.py's own goal).
    own_left, own_right = post_positions(field, "own_goal")
    np.testing.assert_allclose([own_left, own_right], [[-2.25, -0.75], [-2.25, 0.75]])
    c, si = math.cos(pose[2]), math.sin(pose[2])

    def ego_of(p):
        d = np.asarray(p) - np.array(pose[:2])
        return (c * d[0] + si * d[1], -si * d[0] + c * d[1])

    blue = Measurement(ball_ego=ego.ball_ego, own_left_post_ego=ego_of(own_left), own_right_post_ego=ego_of(own_right))
    env, _ = _env(Scripted(blue))
    assert np.allclose(env.reset().observation["state"], s, atol=1e-9)
    with pytest.raises(ValueError, match="goal: expected one of"):
        post_positions(field, "blue")


@pytest.mark.parametrize("event, reward", [("success", 999.0), ("failure", -401.0), ("fall", -401.0)])
def test_rewards_and_terminal_outcomes(event, reward):
    env, tx = _env(Scripted(M(), M(outcome="none"), M(outcome="none"), M(outcome=event, fallen=event == "fall")))
    env.reset()
    ts = env.step(0)
    assert ts.mid() and ts.reward == -1.0 and ts.discount == 1.0 and env.outcome is None
    ts = env.step(2)
    ts3 = env.step(3)
    assert ts3.last() and ts3.reward == reward and ts3.discount == 0.0 and env.outcome == event
    assert tx.sent == ["stop", "walk_forward", "stop", "turn_right", "stop", "turn_left", "stop"]


def test_time_out_is_last_with_discount_one():
    env, _ = _env(Scripted(*[M(outcome="none")] * 4), time_limit_s=3 * 3.6)
    env.reset()
    steps = [env.step(0) for _ in range(3)]
    assert [t.step_type for t in steps] == [dm_env.StepType.MID, dm_env.StepType.MID, dm_env.StepType.LAST]
    assert steps[-1].discount == 1.0 and steps[-1].reward == -1.0 and env.outcome == "timeout"
    assert env.elapsed_s == pytest.approx(10.8)


def test_the_default_time_limit_is_84_actions():
    env, _ = _env(Scripted(*[M(outcome="none")] * 90))
    env.reset()
    n = 0
    while not env.step(0).last():
        n += 1
    assert n + 1 == 84 and env.outcome == "timeout"  # 84 x 3.6 s = 302.4 s >= 300 s, as in simulation


def test_step_after_the_end_starts_a_new_episode():
    source = Scripted(M(), M(outcome="success"), M())
    env, _ = _env(source, task="training")
    env.reset()
    assert env.step(0).last()
    assert env.step(0).first()
    assert source.resets == [("training", 0), ("training", 1)]


def test_lost_ball_holds_the_last_estimate_then_fails():
    seen = M(ball=(0.3, 0.2), outcome="none")
    lost = Measurement(robot_pose=(-0.5, 0.0, 0.0), outcome="none")
    env, _ = _env(Scripted(seen, lost, lost, lost, lost))
    s0 = env.reset().observation["state"]
    s1 = env.step(0).observation["state"]
    assert s1[INDEX["ball_x"]] == s0[INDEX["ball_x"]] and s1[INDEX["robot_x"]] == -0.5
    assert env.estimate_age_s["ball"] == pytest.approx(3.6) and env.estimate_age_s["robot"] == 0.0
    env.step(0)
    env.step(0)
    with pytest.raises(PerceptionError, match="no ball estimate"):
        env.step(0)


def test_never_seen_ball_needs_the_fallback():
    lost = Measurement(robot_pose=(-0.5, 0.0, 0.0))
    env, _ = _env(Scripted(lost))
    with pytest.raises(PerceptionError, match="ball"):
        env.reset()
    out = io.StringIO()
    console = OperatorConsole(io.StringIO("-0.5 0 0\n0.1 0.1\n\n"), out)
    env, _ = _env(Scripted(lost), fallback=console)
    s = env.reset().observation["state"]
    assert (s[INDEX["ball_x"]], s[INDEX["ball_y"]]) == (0.1, 0.1)
    assert "perception lost: ball" in out.getvalue()


def test_detected_goal_is_confirmed_by_the_operator():
    class ConsoleLike(Scripted):
        def __init__(self, *m, answers):
            super().__init__(*m)
            self.console = OperatorConsole(io.StringIO(answers), io.StringIO())
            self.asked: list[str] = []

        def confirm_outcome(self, suggested: str) -> str:
            self.asked.append(suggested)
            return self.console.confirm_outcome(suggested)

    in_goal = M(ball=(2.4, 0.0))  # outcome None: the source cannot tell
    source = ConsoleLike(M(), in_goal, in_goal, answers="n\n\n")
    env, _ = _env(source)
    env.reset()
    assert env.step(0).mid()  # operator said no
    ts = env.step(0)
    assert ts.last() and env.outcome == "success" and source.asked == ["success", "success"]


def test_emergency_stop_aborts_the_episode():
    import threading

    tx = DryTransmitter()
    ex = ActionExecutor(tx, hold_s=5.0, watchdog_s=None, handle_signals=False)
    env = RobotEnv(ex, Scripted(M(), M()))
    env.reset()
    threading.Timer(0.1, emergency_stop_all).start()
    ts = env.step(0)
    assert ts.last() and ts.discount == 1.0 and env.outcome == "aborted"
    assert env.step(1).first() and not ex.emergency  # reset clears it
    env.close()


def test_close_stops_and_releases_everything():
    source = Scripted(M())
    env, tx = _env(source)
    env.reset()
    env.close()
    assert tx.sent[-1] == "stop" and tx.closed and source.closed
    env.close()


def test_operator_console_prompts_and_parses():
    out = io.StringIO()
    console = OperatorConsole(io.StringIO("\n1 2\n-0.6 0 90\n0.3 0.1\ng\n"), out)
    console.reset("scoring_test", 3)
    m = console.measure()
    assert m.robot_pose == pytest.approx((-0.6, 0.0, math.pi / 2)) and m.ball_xy == (0.3, 0.1)
    assert m.outcome == "success"
    assert "position 4 of 10" in out.getvalue() and "expected 3 numbers" in out.getvalue()
    with pytest.raises(OperatorQuit):
        console.measure()


def test_measurement_validation():
    with pytest.raises(ValueError, match="robot_pose"):
        Measurement(robot_pose=(1.0, 2.0))
    with pytest.raises(ValueError, match="ball_xy"):
        Measurement(ball_xy=(float("nan"), 0.0))
    with pytest.raises(ValueError, match="outcome"):
        Measurement(outcome="goal")
    with pytest.raises(ValueError, match="unknown field"):
        Measurement.from_json('{"ball": [1, 2]}')
    m = M(ball_ego=(0.1, 0.2), fallen=False, outcome="none", time_s=3.6)
    assert Measurement.from_json(m.to_json()) == m
    # The field markings' ground points: any (n, 2) sequence of finite numbers, none (None) or an empty frame (()).
    lines = Measurement(line_points_ego=np.array([[0.5, 0.1], [0.6, -0.2]]))
    assert lines.line_points_ego == ((0.5, 0.1), (0.6, -0.2))
    assert Measurement.from_json(lines.to_json()) == lines and Measurement(line_points_ego=[]).line_points_ego == ()
    for bad in ([[0.5, 0.1, 0.0]], [[0.5, float("inf")]], 3.0, [0.5, 0.1]):
        with pytest.raises(ValueError, match="line_points_ego"):
            Measurement(line_points_ego=bad)


def test_a_world_model_fuses_odometry_posts_and_line_points():
    """With a world model the pose is predicted from the executed action and corrected by what the camera sees: a
    walk forward with no post in view still moves the robot, and a line point fixes its distance to the halfway line."""
    from tasks.perception.world_model import PRIMITIVE_ODOMETRY, WorldModel

    def ego(p, pose):
        d = np.asarray(p) - np.asarray(pose[:2])
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return (c * d[0] + s * d[1], -s * d[0] + c * d[1])

    start = (-0.6, 0.0, 0.0)  # the scoring test's start: known to the world model at reset
    left, right = post_positions(FieldParams())
    # Ahead of the robot after one walk (0.126 m): the halfway line (x = 0), 6 cm further than the odometry says.
    truth = (-0.6 + PRIMITIVE_ODOMETRY[0][0][0] + 0.06, 0.0, 0.0)
    halfway = [ego((0.0, y), truth) for y in np.linspace(-0.4, 0.4, 9)]
    first = Measurement(ball_ego=(0.5, 0.0), left_post_ego=ego(left, start), right_post_ego=ego(right, start))
    blind = Measurement(ball_ego=(0.3, 0.0))
    seen_lines = Measurement(ball_ego=(0.3, 0.0), line_points_ego=halfway)
    for lines, want_x in ((None, -0.6 + PRIMITIVE_ODOMETRY[0][0][0]), (seen_lines, truth[0])):
        wm = WorldModel()
        env, _ = _env(Scripted(first, lines or blind, blind, blind, blind), world_model=wm)
        env.reset()
        s = env.step(0).observation["state"]
        assert s[INDEX["robot_x"]] == pytest.approx(want_x, abs=0.015), lines
        assert np.allclose(s, wm.state())
        # A lost post is predicted, not stale: the episode goes on without a fallback.
        for _ in range(3):
            env.step(2)
        assert env.estimate_age_s["robot"] == pytest.approx((4 if lines is None else 3) * 3.6)


def test_make_robot_env_configuration_errors():
    with pytest.raises(TypeError, match="holds_s"):
        make_robot_env("dry:", holds_s=1.0)
    with pytest.raises(ValueError, match="task"):
        make_robot_env("dry:", task="penalty")
    with pytest.raises(ValueError, match="speedup"):
        make_robot_env("dry:", speedup=0)
    with pytest.raises(ValueError, match="scheme"):
        make_robot_env("ir:///dev/lirc0")
    with pytest.raises(ValueError, match="time_limit_s"):
        make_robot_env("dry:", time_limit_s=-1, handle_signals=False)
    env = make_robot_env("dry:", handle_signals=False, watchdog_s=None)
    assert isinstance(env.perception, OperatorConsole) and env.fallback is env.perception
    env.close()


def test_a_camera_style_source_has_goals_confirmed_by_the_fallback_console():
    field = FieldParams()
    left, right = post_positions(field)
    pose, ball = (1.9, 0.0, 0.0), (2.4, 0.05)  # the ball seen past the goal line
    s = compute_state(np.array(pose[:2]), pose[2], np.array(ball), left, right)
    seen = Measurement(ball_ego=(s[INDEX["ball_x_ego"]], s[INDEX["ball_y_ego"]]),
                       left_post_ego=(s[INDEX["left_post_x_ego"]], s[INDEX["left_post_y_ego"]]),
                       right_post_ego=(s[INDEX["right_post_x_ego"]], s[INDEX["right_post_y_ego"]]))
    out = io.StringIO()
    env, _ = _env(Scripted(seen, seen), fallback=OperatorConsole(io.StringIO("g\n"), out))
    env.reset()
    ts = env.step(0)
    assert ts.last() and env.outcome == "success" and ts.reward == 999.0
    assert "perception suggests 'success'" in out.getvalue()


def test_positions_cycle_and_can_be_selected():
    source = Scripted(*[M()] * 4)
    env, _ = _env(source)
    env.reset()
    env.reset(position=7)
    env.reset()
    env.select_position(2)
    env.reset()
    assert source.resets == [("scoring_test", 0), ("scoring_test", 7), ("scoring_test", 8), ("scoring_test", 2)]
    with pytest.raises(ValueError, match="position"):
        env.reset(position=10)
    train, _ = _env(Scripted(), task="training")
    with pytest.raises(ValueError, match="scoring test"):
        train.select_position(1)


def test_the_world_models_prediction_labels_the_cameras_posts():
    """Before each measurement a source that labels what it sees with a pose (`set_prior`, the head camera) gets the
    world model's prediction: the pose after the executed action's odometry (no heading while it is unknown)."""
    from tasks.perception.world_model import PRIMITIVE_ODOMETRY, WorldModel

    class Camera(Scripted):
        def __init__(self, *m):
            super().__init__(*m)
            self.priors = []

        def set_prior(self, pose):
            self.priors.append(np.array(pose))

    seen = Measurement(ball_ego=(0.5, 0.0))
    cam = Camera(seen, seen)
    env, _ = _env(cam, world_model=WorldModel())
    env.reset()
    env.step(0)
    np.testing.assert_allclose(cam.priors[0], (-0.6, 0.0, 0.0))  # the scoring test's start
    np.testing.assert_allclose(cam.priors[1][:2], (-0.6 + PRIMITIVE_ODOMETRY[0][0][0], 0.0), atol=1e-3)
    cam = Camera(Measurement(ball_ego=(0.5, 0.0), robot_pose=(0.0, 0.0, 0.0)))
    env, _ = _env(cam, task="training", world_model=WorldModel())
    env.reset()
    assert np.isnan(cam.priors[0][2])  # a training situation's start is not known


class TurningRobot(Scripted):
    """A head camera on a robot that turns in place: after each `turn_left` sent it has turned by the primitive's
    calibrated yaw; it sees a goal's two posts and the ball only once they are within its +-45 deg view."""

    def __init__(self, tx, pose, ball):
        super().__init__()
        self.tx, self.start, self.ball = tx, np.array(pose, float), np.asarray(ball, float)
        self.field = FieldParams()

    def measure(self) -> Measurement:
        from tasks.perception.world_model import PRIMITIVE_ODOMETRY

        pose = self.start.copy()
        pose[2] += self.tx.sent.count("turn_left") * PRIMITIVE_ODOMETRY[3][0][2]

        def ego(p):
            c, s = math.cos(pose[2]), math.sin(pose[2])
            d = np.asarray(p) - pose[:2]
            e = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
            return tuple(e) if abs(math.atan2(e[1], e[0])) < math.radians(45) else None

        left, right = (ego(p) for p in post_positions(self.field))
        if left is None or right is None:
            left = right = None
        return Measurement(ball_ego=ego(self.ball), left_post_ego=left, right_post_ego=right)


def test_a_training_start_turns_in_place_until_posts_and_ball_are_seen():
    """Put down anywhere, a robot with a world model and a head camera alone knows neither its pose nor the ball: the
    ready phase turns it (turn_left, not part of the episode) until both are measured, then the episode starts."""
    from tasks.perception.world_model import WorldModel

    clock = Clock()
    tx = DryTransmitter(clock=clock)
    ex = ActionExecutor(tx, clock=clock, sleep=clock.sleep, watchdog_s=None, handle_signals=False)
    start = (0.5, 0.3, math.radians(-120))  # facing away from the yellow goal: nothing in view
    cam = TurningRobot(tx, start, ball=(1.2, 0.0))
    env = RobotEnv(ex, cam, task="training", world_model=WorldModel())
    ts = env.reset()
    assert ts.first() and env.steps == 0 and env.elapsed_s == 0.0
    assert 0 < env.ready_turns <= env.world_model.ready_turns_max and tx.sent.count("turn_left") == env.ready_turns
    truth = np.array(start)
    truth[2] += env.ready_turns * math.radians(32.5)
    assert np.hypot(*(env.world_model.pose[:2] - truth[:2])) < 0.02
    assert abs(math.remainder(env.world_model.pose[2] - truth[2], 2 * math.pi)) < math.radians(1)
    np.testing.assert_allclose(env.world_model.ball, (1.2, 0.0), atol=0.02)
    ts = env.step(0)  # the episode's first action is its step 1
    assert env.steps == 1


@pytest.mark.parametrize("turn_deg, circle", [(None, 11), (25.0, 14), (41.0, 9)])
def test_the_ready_phase_gives_up_after_a_full_circle_of_the_robots_turn_and_a_known_start_needs_none(turn_deg, circle):
    from tasks.perception.world_model import PRIMITIVE_ODOMETRY, READY_TURN, WorldModel

    table = dict(PRIMITIVE_ODOMETRY)
    if turn_deg is not None:  # a robot whose calibration says it turns by this much
        (dx, dy, _), sd = table[READY_TURN]
        table[READY_TURN] = ((dx, dy, math.radians(turn_deg)), sd)
    blind = Measurement()
    env, tx = _env(Scripted(*[blind] * (circle + 1)), task="training", world_model=WorldModel(odometry=table))
    with pytest.raises(PerceptionError, match="no robot and no ball"):
        env.reset()
    assert tx.sent.count("turn_left") == circle == env.ready_turns and tx.sent[-1] == "stop"
    env, tx = _env(Scripted(Measurement(ball_ego=(0.5, 0.0))), world_model=WorldModel())  # the scoring test
    env.reset()
    assert env.ready_turns == 0 and "turn_left" not in tx.sent
    env, tx = _env(Scripted(M()), task="training")  # no world model: the measurement is all there is
    env.reset()
    assert env.ready_turns == 0 and "turn_left" not in tx.sent


def test_the_robot_s_rewards_and_time_limit_are_the_simulation_s():
    """One declaration (tasks.rules, numpy only) for the simulation and the robot alike."""
    import subprocess
    import sys

    from tasks import rules, soccer
    from tasks.hardware import robot_env

    for name in ("TIME_LIMIT", "STEP_REWARD", "EVENT_REWARD"):
        assert getattr(robot_env, name) is getattr(soccer, name) is getattr(rules, name), name
    assert inspect.signature(robot_env.RobotEnv).parameters["time_limit_s"].default == soccer.TIME_LIMIT
    # and the robot's side reads them without loading MuJoCo
    code = "import sys, tasks.hardware.robot_env; assert 'mujoco' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0
