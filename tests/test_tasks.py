"""dm-control soccer tasks: the dm_env contract, outcomes and rewards, determinism and bad input."""

import math
import re
import unittest

import numpy as np
import pytest
from dm_control.rl import control
from dm_env import test_utils

import tasks
from tasks import gait, soccer


class _MixinBase:
    def make_action_sequence(self):
        # Alternate the four actions; the short time limit makes every episode really end.
        for k in range(40):
            yield np.int64(k % 4)


class ScoringTestEnvTest(_MixinBase, test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return tasks.load("scoring_test", seed=0, time_limit=4 * 3.6)


class TrainingEnvTest(_MixinBase, test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return tasks.load("training", seed=0, time_limit=4 * 3.6)


def test_specs_and_step_duration():
    env = tasks.load("scoring_test", seed=0)
    assert env.action_spec().num_values == 4
    assert env.observation_spec()["state"].shape == (27,)
    env.reset()
    ts = env.step(0)
    assert env.physics.data.time == pytest.approx(3.6)
    assert ts.reward == -1.0 and ts.discount == 1.0 and ts.observation["state"].shape == (27,)


def test_scoring_positions_cycle_and_select():
    env = tasks.load("scoring_test", seed=0)
    balls = []
    for _ in range(11):
        env.reset()
        balls.append(env.physics.ball_position()[:2])
        assert env.physics.robot_pose() == pytest.approx([-0.6, 0.0, 0.0], abs=1e-6)
    assert np.allclose(balls[0], balls[10]) and len({tuple(np.round(b, 6)) for b in balls[:10]}) == 10
    for b in balls[:10]:
        assert math.hypot(*b) == pytest.approx(0.6) and b[0] > 0  # on the goal-side half of the circle
    env.task.select_position(7)
    env.reset()
    assert env.task.position == 7
    angle = math.degrees(math.atan2(*env.physics.ball_position()[1::-1]))
    assert angle == pytest.approx(soccer.SCORING_BALL_ANGLES_DEG[7])


def _reset_with_ball(x, y, task="training"):
    env = tasks.load(task, seed=0)
    env.reset()
    with env.physics.reset_context():
        env.physics.place_robot(0.0, 0.0, math.pi)  # facing away, so the robot does not touch the ball
        env.physics.place_ball(x, y)
    return env


def test_ball_in_goal_is_success():
    env = _reset_with_ball(2.25 + 0.2, 0.0)
    ts = env.step(3)
    assert ts.last() and ts.discount == 0.0 and ts.reward == pytest.approx(-1 + 1000)
    assert env.task.outcome == "success"


@pytest.mark.parametrize("xy", [(0.0, 1.7), (-2.5, 0.0), (2.5, 1.0)])
def test_ball_outside_field_is_failure(xy):
    env = _reset_with_ball(*xy)
    ts = env.step(3)
    assert ts.last() and ts.discount == 0.0 and ts.reward == pytest.approx(-1 - 400)
    assert env.task.outcome == "failure"


def test_ball_on_the_line_is_not_out():
    env = _reset_with_ball(0.0, 1.5)  # centre on the line: not entirely outside
    ts = env.step(3)
    assert not ts.last() and env.task.outcome is None


def test_fall_ends_the_episode():
    env = tasks.load("training", seed=0)
    env.reset()
    with env.physics.reset_context():
        env.physics.place_robot(0.0, 0.0, 0.0)
        tilt = math.radians(70)
        env.physics.named.data.qpos["root"][3:7] = (math.cos(tilt / 2), math.sin(tilt / 2), 0, 0)
        env.physics.named.data.qpos["root"][2] += 0.05
    ts = env.step(0)
    assert ts.last() and ts.discount == 0.0 and ts.reward == pytest.approx(-401)
    assert env.task.outcome == "fall"


def _event_along(env, n=20, out_from=None, fall_from=None, tilt_deg=70.0):
    """The task's event for a made-up macro action trajectory: the reset pose held for `n` samples (50 Hz), the ball
    over the touch line from sample `out_from` on, the trunk tilted by `tilt_deg` from sample `fall_from` on."""
    physics = env.physics
    b, r = physics.qpos_index("ball_root"), physics.qpos_index("root")
    qpos = np.tile(physics.data.qpos, (n, 1))
    if out_from is not None:
        qpos[out_from:, b : b + 2] = (0.0, 1.7)
    if fall_from is not None:
        t = math.radians(tilt_deg)
        qpos[fall_from:, r + 3 : r + 7] = (math.cos(t / 2), math.sin(t / 2), 0.0, 0.0)
    return env.task._first_event(physics, qpos)


def test_the_first_event_along_the_macro_action_wins():
    env = tasks.load("training", seed=0)
    env.reset()
    assert _event_along(env) is None
    assert _event_along(env, out_from=5, fall_from=10) == "failure"
    assert _event_along(env, out_from=10, fall_from=5) == "fall"


def test_a_fall_is_a_trunk_tilt_of_more_than_45_degrees():
    env = tasks.load("training", seed=0)
    env.reset()
    assert _event_along(env, fall_from=0, tilt_deg=44.0) is None
    assert _event_along(env, fall_from=0, tilt_deg=46.0) == "fall"


def test_time_out_at_300_s():
    env = tasks.load("scoring_test", seed=0)
    env.reset()
    steps = 0
    while True:
        ts = env.step(2)  # turning in place never reaches the ball
        steps += 1
        if ts.last():
            break
    assert env.task.outcome == "timeout" and ts.discount == 1.0 and ts.reward == -1.0
    assert steps == math.ceil(300 / 3.6)
    assert 300.0 <= env.physics.data.time < 300.0 + 3.6


def test_seeded_trajectories_repeat():
    def run(seed):
        env = tasks.load("training", seed=seed, variation={"timing_jitter": 0.05, "friction": 0.1,
                                                            "position_noise": 0.01})
        obs = [env.reset().observation["state"]]
        for a in (0, 2, 0, 3, 1):
            obs.append(env.step(a).observation["state"])
        return np.array(obs), env.physics.data.qpos.copy()

    (o1, q1), (o2, q2), (o3, _) = run(5), run(5), run(6)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(q1, q2)
    assert not np.array_equal(o1, o3)


def test_macro_runner_matches_python_loop():
    env = tasks.load("scoring_test", seed=0)
    env.reset()
    physics = env.physics
    ref = physics.copy(share_model=True)
    env.step(0)
    from tasks import gait

    ctrl = gait.macro_ctrl(ref.model.ptr, 0)
    import mujoco

    for row in ctrl:
        ref.data.ctrl[:] = row
        mujoco.mj_step(ref.model.ptr, ref.data.ptr)
    np.testing.assert_allclose(physics.data.qpos, ref.data.qpos, atol=1e-8)


def test_skipping_sensors_in_the_rollout_changes_nothing_a_caller_sees():
    import mujoco
    import mujoco.rollout

    from tasks import gait

    env = tasks.load("scoring_test", seed=0)
    env.reset()
    physics = env.physics
    model = physics.model.ptr
    flags = model.opt.disableflags
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, physics.data.ptr, start, full)
    warm = physics.data.qacc_warmstart.copy()
    env.step(0)
    assert model.opt.disableflags == flags  # the sensor stage is back on after the macro action
    # The same macro action rolled out with the sensor stage on: the same states, to the bit.
    ctrl = gait.macro_ctrl(model, 0)
    ref, _ = mujoco.rollout.rollout(model, mujoco.MjData(model), start, ctrl[None], initial_warmstart=warm[None])
    after = np.empty_like(start)
    mujoco.mj_getState(model, physics.data.ptr, after, full)
    np.testing.assert_array_equal(after, ref[0, -1])
    # And the live data's sensors are those of the state the robot is in (not zeros, not the start's).
    fresh = mujoco.MjData(model)
    mujoco.mj_setState(model, fresh, after, full)
    fresh.ctrl[:] = physics.data.ctrl
    mujoco.mj_forward(model, fresh)
    acc = model.sensor("trunk_acc")
    kinematic = np.ones(model.nsensordata, bool)
    kinematic[acc.adr[0] : acc.adr[0] + acc.dim[0]] = False
    assert np.any(physics.data.sensordata[kinematic] != 0)
    np.testing.assert_allclose(physics.data.sensordata[kinematic], fresh.sensordata[kinematic], rtol=0, atol=1e-12)
    # The accelerometer reads the constraint solver's answer, which depends on its warm start: close, not equal.
    np.testing.assert_allclose(physics.data.sensordata[~kinematic], fresh.sensordata[~kinematic], atol=1e-3)


def test_variation_scales_the_model():
    env = tasks.load("training", seed=0, variation={"ball_mass": 0.5, "actuator_strength": 0.3})
    nominal = tasks.load("training", seed=0)
    env.reset()
    nominal.reset()
    m, n = env.physics.model, nominal.physics.model
    assert m.body("ball").mass[0] != n.body("ball").mass[0]
    assert 0.5 * 0.057 <= m.body("ball").mass[0] <= 1.5 * 0.057
    assert not np.allclose(m.actuator_gainprm[:, 0], n.actuator_gainprm[:, 0])
    # Each quantity by the scale drawn for it (within its spread), and nothing the variation leaves alone.
    scales = env.task.physics_scales
    assert abs(scales["ball_mass"] - 1) <= 0.5 and abs(scales["actuator_strength"] - 1) <= 0.3
    assert scales["friction"] == scales["ball_damping"] == 1.0
    ball = m.body("ball").id
    np.testing.assert_allclose(m.body_mass[ball], n.body_mass[ball] * scales["ball_mass"], rtol=1e-12)
    np.testing.assert_allclose(m.body_inertia[ball], n.body_inertia[ball] * scales["ball_mass"], rtol=1e-12)
    k = scales["actuator_strength"]
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], n.actuator_gainprm[:, 0] * k, rtol=1e-12)
    # A position servo's bias is -kp: scaled with the gain, or it would hold a different target.
    np.testing.assert_allclose(m.actuator_biasprm[:, 1], -m.actuator_gainprm[:, 0], rtol=1e-12)
    np.testing.assert_allclose(m.actuator_forcerange, n.actuator_forcerange * k, rtol=1e-12)
    np.testing.assert_array_equal(m.geom_friction, n.geom_friction)


def test_unknown_task_name():
    with pytest.raises(ValueError, match="unknown task 'penalty'"):
        tasks.load("penalty")


@pytest.mark.parametrize("variation, field", [({"friction": -0.1}, "friction"), ({"ball_mass": 1.5}, "ball_mass"),
                                              ({"gravity": 0.1}, "gravity"), ({"timing_jitter": "x"}, "timing_jitter")])
def test_bad_variation(variation, field):
    with pytest.raises(ValueError, match=field):
        tasks.load("training", variation=variation)


def test_malformed_mjcf(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='sphere'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"malformed MJCF .*bad\.xml"):
        tasks.load("training", xml_path=bad)
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        tasks.load("training", xml_path=tmp_path / "missing.xml")


@pytest.mark.parametrize("action", [4, -1, 1.5, 2.0, np.float64(2.0), True, "0", [0, 1], np.array([2])])
def test_bad_action(action):
    # The action spec's rule, as gymnasium's Discrete(4) has it: an integer, never a float, not even 2.0.
    env = tasks.load("training", seed=0)
    env.reset()
    before = env.physics.data.qpos.copy()
    with pytest.raises(ValueError, match=r"^action must be an int in \[0, 4\) \(walk_forward, walk_backward, "
                                         r"turn_right, turn_left\), got "):
        env.step(action)
    np.testing.assert_array_equal(env.physics.data.qpos, before)
    env.step(np.int32(2))
    env.step(np.array(1))


def test_diverging_physics_raises():
    env = tasks.load("training", seed=0)
    env.reset()
    env.physics.named.data.qvel["ball_root"] = [1e30, 0, 0, 0, 0, 0]
    with pytest.raises(control.PhysicsError, match="diverged"):
        env.step(0)


def test_camera_perception_observation_is_close_to_ground_truth():
    cam = tasks.load("scoring_test", seed=0, perception="camera")
    truth = tasks.load("scoring_test", seed=0)
    s_cam, s_true = cam.reset().observation["state"], truth.reset().observation["state"]
    i = tasks.INDEX
    assert abs(s_cam[i["ball_angle"]] - s_true[i["ball_angle"]]) < math.radians(3)
    assert abs(s_cam[i["ball_dist"]] / s_true[i["ball_dist"]] - 1) < 0.1
    assert abs(s_cam[i["left_post_angle"]] - s_true[i["left_post_angle"]]) < math.radians(3)
    with pytest.raises(ValueError, match="perception"):
        tasks.load("scoring_test", perception="sonar")


def test_an_unknown_start_turns_the_robot_until_its_belief_is_ready_and_the_clock_starts_after():
    """start_pose="unknown": the world model is not given the start; the ready phase's turns act on the physics (the
    robot ends turned by them against the same situation with the pose given), the belief is then localised near the
    truth, and the episode's clock starts at 0."""
    turned = []
    for seed in range(4):
        given = tasks.load("training", seed=seed, perception="camera")
        unknown = tasks.load("training", seed=seed, perception="camera", start_pose="unknown")
        given.reset()
        unknown.reset()
        task, wm = unknown.task, unknown.task.world_model
        assert given.task.ready_turns == 0 and 0 <= task.ready_turns <= wm.ready_turns_max == 11
        assert unknown.physics.data.time == 0.0
        start, now = given.physics.robot_pose(), unknown.physics.robot_pose()
        turn = math.remainder(now[2] - start[2], 2 * math.pi)
        assert turn == pytest.approx(math.remainder(math.radians(32.5) * task.ready_turns, 2 * math.pi), abs=0.15)
        assert np.hypot(*(now[:2] - start[:2])) < 0.03 * (task.ready_turns + 1)  # turned in place
        if wm.ready:
            assert np.hypot(*(wm.pose[:2] - now[:2])) < 0.25
        turned.append(task.ready_turns)
        unknown.step(0)
        assert unknown.physics.data.time == pytest.approx(gait.MACRO_DURATION, abs=0.01)
    assert any(turned)  # some situation needed turns


def test_a_start_beside_a_goal_localises_from_the_far_goal_in_the_ready_phase():
    """Beside the yellow goal its two posts are never in one frame, and one sighting of the far blue pair is too
    uncertain to start from: the ready phase fuses the blue pairs of successive turns (`WorldModel._fuse_start_fix`).
    Without the fusion these starts turned a full circle and were never ready (`benchmarks/bench_ready.py`'s seeds 1
    and 2, whose situations these are)."""
    for seed, start in ((1, 0), (2, 19)):
        env = tasks.load("training", seed=seed, perception="camera", start_pose="unknown")
        env.task.random.seed(1000 * seed + start)
        env.reset()
        truth, wm = env.physics.robot_pose(), env.task.world_model
        assert truth[0] > 2.0 and abs(abs(truth[1]) - 0.75) < 0.35  # beside a yellow post
        assert wm.ready and np.hypot(*(wm.pose[:2] - truth[:2])) < 0.1


def test_a_ball_in_view_starts_no_false_pair_of_posts():
    """The orange ball's shaded rim reads as yellow (its darker limb's hue): a small blob at the ball, which, paired
    with a real post, started the belief more than a metre off (`benchmarks/bench_ready.py`'s seed 6, starts 43 and
    53). A post is as tall as the goal, and this blob's top stands a few centimetres above the carpet
    (`PostBlob.top_height`), so it is no post."""
    env = tasks.load("training", seed=6, perception="camera", start_pose="unknown")
    for start in (43, 53):
        env.task.random.seed(6000 + start)
        env.reset()
        truth, wm = env.physics.robot_pose(), env.task.world_model
        assert wm.ready and np.hypot(*(wm.pose[:2] - truth[:2])) < 0.15


def test_start_pose_choices_and_what_they_need():
    with pytest.raises(ValueError, match="start_pose must be one of given, unknown, got .guess.$"):
        tasks.load("training", perception="camera", start_pose="guess")
    with pytest.raises(ValueError, match="needs a world model"):
        tasks.load("training", start_pose="unknown")  # the exact state: nothing to be unknown
    noisy = tasks.load("training", seed=0, variation="measurement_noise", start_pose="unknown")
    noisy.reset()
    assert noisy.task.ready_turns == 0 and noisy.task.world_model.ready  # a tracker's first fix places it


def test_timing_jitter_limit():
    with pytest.raises(ValueError, match="timing_jitter must be <= 0.125"):
        tasks.load("training", variation={"timing_jitter": 0.2})


def test_sensor_skip_restores_a_model_listed_twice():
    import mujoco

    from tasks.physics import sensors_skipped

    model = tasks.load("training", seed=0).physics.model.ptr
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART  # a flag of the caller's own, kept
    flags = model.opt.disableflags
    with sensors_skipped([model, model]):
        assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
    assert model.opt.disableflags == flags


def test_a_field_too_small_for_training_situations_is_an_error_not_a_hang():
    from tasks.field import FieldParams

    env = tasks.load("training", field=FieldParams(width=0.4, goal_width=0.2, margin=0.0))
    with pytest.raises(ValueError, match="no room for that"):
        env.reset()


@pytest.mark.parametrize("seed", [1.5, -1, 2**32, True])
def test_load_refuses_a_bad_seed_naming_it(seed):
    with pytest.raises(ValueError, match=rf"^seed must be a whole number in \[0, 4294967295\], got {seed!r}$"):
        tasks.load("training", seed=seed)


def test_load_refuses_an_unknown_argument_listing_the_accepted_ones():
    with pytest.raises(ValueError, match=r"^tasks.load\('training'\): unknown argument 'foo'; it takes field, gait_params, "
                                         r"odometry, perception, seed, start_pose, time_limit, variation, variation_draw, "
                                         r"xml_path$"):
        tasks.load("training", foo=1)
    with pytest.raises(ValueError, match=r"unknown argument 'position' \(position is for 'scoring_test' only\)"):
        tasks.load("training", position=3)
    assert tasks.load("scoring_test", position=3).task.first_position == 3


def test_a_scene_without_the_soccer_elements_is_refused_naming_the_file_and_what_it_lacks(tmp_path):
    from tasks.assets import models_dir

    empty = tmp_path / "empty.xml"
    empty.write_text("<mujoco><worldbody/></mujoco>")
    lacks = (r"it lacks body 'trunk', body 'ball', joint 'root', joint 'ball_root', geom 'ball', "
             r"site 'opponent_goal_left_post', site 'opponent_goal_right_post', key 'home', "
             r"the actuators waist_roll_act, .*, r_shoulder_pitch_act \(the tasks need")
    for name in ("scoring_test", "training"):
        with pytest.raises(ValueError, match=rf"^MJCF {re.escape(str(empty))} is not a soccer scene: {lacks}"):
            tasks.load(name, xml_path=empty)
    # the robot alone has its own parts, and lacks the field's
    robot = models_dir() / "robosapien" / "robosapien.xml"
    with pytest.raises(ValueError, match=r"robosapien\.xml is not a soccer scene: it lacks body 'ball', "
                                         r"joint 'ball_root', geom 'ball', site 'opponent_goal_left_post', "
                                         r"site 'opponent_goal_right_post' \("):
        tasks.load("scoring_test", xml_path=robot)
    tasks.load("scoring_test", xml_path=models_dir() / "scene.xml").reset()


def test_time_limit_takes_numpy_real_numbers_and_never_a_bool():
    for limit in (np.float32(3.6), np.int64(4), np.float64(3.6), 4, soccer.TIME_LIMIT_MAX):
        env = tasks.load("training", seed=0, time_limit=limit)
        assert env.task.time_limit == float(limit) and type(env.task.time_limit) is float
    for limit in (True, np.True_, 0, -1.0, np.float32("nan"), math.inf, "300", None):
        with pytest.raises(ValueError, match=rf"^time_limit must be a positive number of seconds, got "
                                             rf"{re.escape(repr(limit))}$"):
            tasks.load("training", time_limit=limit)


def test_time_limit_is_capped_where_the_robot_could_walk_out_of_the_observation_bounds():
    from tasks.field import FIELD_DIAGONAL_MAX, OBSERVATION_REACH

    # The cap leaves a field its share of the reach: a whole number of the robot's longest macro actions fills the rest.
    actions = math.ceil(soccer.TIME_LIMIT_MAX / gait.MACRO_DURATION - 1e-9)
    assert FIELD_DIAGONAL_MAX + actions * soccer.WALK_PER_ACTION_MAX <= OBSERVATION_REACH + 1e-9
    assert soccer.TIME_LIMIT <= soccer.TIME_LIMIT_MAX == 360.0
    for limit in (3000.0, np.float32(361.0)):
        with pytest.raises(ValueError, match=rf"^time_limit must be at most 360 s \(tasks\.soccer\.TIME_LIMIT_MAX: a "
                                             rf"longer episode could walk the robot out of the observation space's "
                                             rf"bounds\), got {re.escape(repr(limit))}$"):
            tasks.load("scoring_test", time_limit=limit)


def test_a_scene_without_the_head_camera_plays_from_the_state_and_camera_mode_names_what_it_lacks(tmp_path):
    import shutil

    from tasks.assets import models_dir

    models = shutil.copytree(models_dir(), tmp_path / "models")
    robot = models / "robosapien" / "robosapien.xml"
    text = robot.read_text()
    assert text.count('<camera name="head_cam"') == 1
    robot.write_text(re.sub(r'\s*<camera name="head_cam"[^>]*/>', "", text))
    env = tasks.load("scoring_test", xml_path=models / "scene.xml")
    assert env.reset().observation["state"].shape == (27,) and env.step(0).reward == -1.0
    with pytest.raises(ValueError, match="camera 'head_cam' not found in the model"):
        tasks.load("scoring_test", xml_path=models / "scene.xml", perception="camera").reset()
