"""Gymnasium envs: conformance, ids, info, rendering and the vector path."""

import ctypes
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tasks

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


@pytest.fixture(scope="module")
def display():
    """A display for render_mode="human": the desktop's ($DISPLAY), or a private Xvfb where one is installed; else None."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        yield os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        return
    if shutil.which("Xvfb") is None or not sys.platform.startswith("linux"):
        yield None
        return
    # The X server must outlive this process: GLFW keeps its connection until exit, and Xlib exits the process when its
    # server goes away. So Xvfb ends with pytest (the kernel's parent-death signal), not at the fixture's teardown.
    libc = ctypes.CDLL(None, use_errno=True)
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            preexec_fn=lambda: libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM))
    name = f":{xvfb.stdout.readline().strip()}"
    os.environ["DISPLAY"] = name
    try:
        yield name
    finally:
        del os.environ["DISPLAY"]


@pytest.mark.parametrize("env_id", sorted(tasks.GYM_IDS.values()))
def test_check_env(env_id, display):
    # check_env makes an env for every render mode; "human" needs a display (else test_render_rgb_array covers frames).
    env = gym.make(env_id, time_limit=3 * 3.6, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=display is None)
    env.close()


def test_human_render_opens_the_passive_viewer(display):
    if display is None:
        pytest.skip("no display and no Xvfb")
    env = gym.make("RoboSapien/ScoringTest-v0", render_mode="human", time_limit=2 * 3.6)
    env.reset(seed=0)
    assert env.render() is None
    viewer = env.unwrapped._viewer
    assert viewer is not None and viewer.is_running()
    env.step(0)
    with viewer.lock():
        np.testing.assert_array_equal(viewer.d.qpos, env.unwrapped.physics.data.qpos)  # the viewer shows this world
    env.close()
    assert not viewer.is_running()


def test_make_without_import():
    code = ("import gymnasium as gym; env = gym.make('tasks:RoboSapien/ScoringTest-v0'); "
            "obs, info = env.reset(seed=0); print(obs.shape, info['position'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["(27,)", "0"]


def test_info_and_options():
    env = gym.make("RoboSapien/ScoringTest-v0")
    obs, info = env.reset(seed=1, options={"position": 4})
    assert info["position"] == 4 and info["outcome"] is None and info["sim_time"] == 0.0
    obs, reward, terminated, truncated, info = env.step(0)
    assert reward == -1.0 and not terminated and not truncated
    assert info["sim_time"] == pytest.approx(3.6) and info["action_name"] == "walk_forward"
    with pytest.raises(ValueError, match="position"):
        env.reset(options={"position": 10})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 2})
    # a refused reset changes nothing: neither the seed nor the scoring cycle
    env.reset(seed=1)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=5, options={"position": 7, "bogus": 1})
    assert env.reset()[1]["position"] == 1


def test_step_needs_a_reset_before_the_first_and_after_the_last_action():
    from tasks.gym_env import SoccerEnv

    env = SoccerEnv("scoring_test", time_limit=3.6)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    *_, truncated, _ = env.step(0)
    assert truncated
    with pytest.raises(gym.error.ResetNeeded):  # dm_control would have reset silently, using up position 1
        env.step(0)
    assert env.reset()[1]["position"] == 1


def test_truncation_is_timeout():
    env = gym.make("RoboSapien/Training-v0", time_limit=2 * 3.6)
    env.reset(seed=3)
    env.step(2)
    *_, terminated, truncated, info = env.step(2)
    assert truncated and not terminated and info["outcome"] == "timeout"


def test_render_rgb_array():
    env = gym.make("RoboSapien/ScoringTest-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_bad_kwargs():
    from tasks.gym_env import SoccerEnv

    with pytest.raises(ValueError, match="render_mode"):
        SoccerEnv("scoring_test", render_mode="ansi")
    with pytest.raises(ValueError, match="unknown task"):
        SoccerEnv("penalty")
    with pytest.raises(ValueError, match="variation.friction"):
        gym.make("RoboSapien/Training-v0", variation={"friction": 2.0})
    with pytest.raises(ValueError, match="width must be a positive number of pixels, got 0"):
        SoccerEnv("scoring_test", render_mode="rgb_array", width=0)
    with pytest.raises(ValueError, match=r"camera must be one of the scene's cameras \[.*'overview'.*\], got 'nope'"):
        SoccerEnv("scoring_test", camera="nope")
    with pytest.raises(ValueError, match="field must be a tasks.field.FieldParams, got dict"):
        SoccerEnv("training", field={"half_length": 3.0})
    with pytest.raises(ValueError, match="gait_params must be a tasks.gait.GaitParams or a dict of its fields, got str"):
        SoccerEnv("training", gait_params="gait.json")
    with pytest.raises(ValueError, match=r"gait_params: unknown GaitParams field\(s\) \['tipp'\]"):
        SoccerEnv("training", gait_params={"tipp": 0.2})
    with pytest.raises(ValueError, match="time_limit must be a positive number of seconds, got True"):
        SoccerEnv("training", time_limit=True)


@pytest.mark.parametrize("backend", ["rollout", "async"])
def test_vector_env_matches_single(backend):
    from tasks.gym_env import SoccerEnv, make_vector_env

    venv = make_vector_env("training", num_envs=3, backend=backend, time_limit=3 * 3.6)
    singles = [SoccerEnv("training", time_limit=3 * 3.6) for _ in range(3)]
    obs, _ = venv.reset(seed=[10, 11, 12])
    ref = np.stack([env.reset(seed=10 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(obs, ref)
    if backend == "rollout":  # one seed, numpy's or Python's, gives seed + i (gymnasium's own vector envs want int)
        np.testing.assert_array_equal(venv.reset(seed=np.int64(10))[0], ref)
    rng = np.random.default_rng(0)
    for step in range(4):  # the third step times every world out; the fourth resets them
        actions = rng.integers(0, 4, 3)
        obs, rew, term, trunc, info = venv.step(actions)
        if step < 3:
            ref = [env.step(int(a)) for env, a in zip(singles, actions, strict=True)]
            np.testing.assert_allclose(obs, np.stack([r[0] for r in ref]), atol=1e-9)
            np.testing.assert_array_equal(rew, [r[1] for r in ref])
            assert list(trunc) == [r[3] for r in ref] == [step == 2] * 3
        else:
            assert not trunc.any() and np.all(rew == 0)  # next-step autoreset
    venv.close()


def test_vector_env_bad_actions():
    from tasks.gym_env import make_vector_env

    venv = make_vector_env("training", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="expected 2 actions"):
        venv.step(np.array([0]))
    with pytest.raises(ValueError, match=r"^actions\[1\] must be an int in \[0, 4\) \(.*\), got np.int64\(7\)$"):
        venv.step(np.array([0, 7]))
    with pytest.raises(ValueError, match=r"^actions\[0\] must be .*, got 1.7 \(in a float64 array\)$"):  # not truncated
        venv.step(np.array([1.7, 0.2]))
    with pytest.raises(ValueError, match=r"^actions\[1\] must be an int in \[0, 4\) \(.*\), got nan \(in a float64 array\)$"):
        venv.step(np.array([0, np.nan]))
    with pytest.raises(ValueError, match=r"^actions must be ints in \[0, 4\), got a float64 array \[0.0, 1.0\]; cast it"):
        venv.step(np.array([0.0, 1.0]))  # as gymnasium's Discrete refuses 1.0, and the single envs do
    with pytest.raises(ValueError, match=r"^actions\[1\] must be .*, got 'a'$"):
        venv.step([0, "a"])
    # A list's elements by the single envs' rule: numpy had read [0, True] as ints (True taken for 1, which a single
    # env refuses) and [0, 2.0] as a float array, without naming the element.
    for bad, shown in (([0, True], "True"), ([0, 2.0], "2.0"), ((0, np.bool_(True)), "np.True_")):
        with pytest.raises(ValueError, match=rf"^actions\[1\] must be an int in \[0, 4\) \(.*\), got {re.escape(shown)}$"):
            venv.step(bad)
    venv.step([0, 1])
    with pytest.raises(gym.error.ResetNeeded):
        make_vector_env("training", num_envs=2).step(np.array([0, 0]))
    with pytest.raises(ValueError, match="backend"):
        make_vector_env("training", backend="threads")


def test_human_render_without_a_display_names_the_alternatives(monkeypatch):
    from tasks.gym_env import HumanRenderUnavailable

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    with pytest.raises(HumanRenderUnavailable, match=r"rgb_array.*rerun"):
        gym.make("RoboSapien/ScoringTest-v0", render_mode="human")
    assert "pygame" not in sys.modules  # no silent fallback to gymnasium's pygame wrapper


def test_make_vec_vector_entry_point_builds_the_batched_env():
    from tasks.batch import SoccerVectorEnv

    venv = gym.make_vec("RoboSapien/Training-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        time_limit=2 * 3.6, nthread=2)
    assert isinstance(venv.unwrapped, SoccerVectorEnv) and venv.num_envs == 2
    assert venv.spec.id == "RoboSapien/Training-v0"
    assert isinstance(gym.make_vec("RoboSapien/ScoringTest-v0", num_envs=2).unwrapped, SoccerVectorEnv)  # the default
    venv.close()


def test_make_vec_max_episode_steps_truncates_each_world_in_every_mode():
    """make_vec passes max_episode_steps to a vector entry point, which had refused it ('unknown argument'), so the
    default mode failed where sync worked."""
    runs = {}
    for mode in ("vector_entry_point", "sync"):
        venv = gym.make_vec("RoboSapien/Training-v0", num_envs=2, vectorization_mode=mode, max_episode_steps=2)
        venv.reset(seed=3)
        runs[mode] = [venv.step(np.array([0, 2]))[1:4] for _ in range(4)]
        assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
        venv.close()
    for (rew, term, trunc), (rew_s, term_s, trunc_s) in zip(runs["vector_entry_point"], runs["sync"], strict=True):
        np.testing.assert_array_equal(trunc, trunc_s)
        np.testing.assert_array_equal(term, term_s)
        np.testing.assert_array_equal(rew, rew_s)
    assert [list(t) for _, _, t in runs["sync"]] == [[False, False], [True, True], [False, False], [False, False]]
    from tasks.batch import SoccerVectorEnv

    for bad in (0, True, 1.5):
        with pytest.raises(ValueError, match=f"max_episode_steps must be a positive int, got {bad!r}"):
            SoccerVectorEnv("training", 2, max_episode_steps=bad)
    assert SoccerVectorEnv("training", np.int64(2)).num_envs == 2  # numpy counts, as everywhere else


def test_vector_env_conformance_against_gymnasium_sync():
    """The checks gymnasium's vector tests make: spaces, seeded resets, step types, next-step autoreset, render, close;
    and the batched env behaves as gymnasium's own SyncVectorEnv of the same worlds."""
    kw = {"num_envs": 2, "time_limit": 2 * 3.6, "render_mode": "rgb_array", "width": 64, "height": 48}
    ours = gym.make_vec("RoboSapien/Training-v0", vectorization_mode="vector_entry_point", **kw)
    ref = gym.make_vec("RoboSapien/Training-v0", vectorization_mode="sync", **kw)
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.single_action_space == ref.single_action_space
    assert ours.observation_space == ref.observation_space and ours.action_space == ref.action_space
    assert ours.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP == ref.metadata["autoreset_mode"]
    o1, _ = ours.reset(seed=5)
    o2, _ = ours.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    r1, _ = ref.reset(seed=5)
    np.testing.assert_array_equal(o1, r1)
    assert ours.observation_space.contains(o1)
    actions = np.array([0, 3])
    for step in range(3):  # the second step times out; the third is the autoreset step
        obs, rew, term, trunc, info = ours.step(actions)
        robs, rrew, rterm, rtrunc, _ = ref.step(actions)
        assert obs.dtype == np.float64 and rew.dtype == np.float64 and term.dtype == trunc.dtype == np.bool_
        assert ours.observation_space.contains(obs)
        np.testing.assert_allclose(obs, robs, atol=1e-9)
        np.testing.assert_array_equal(rew, rrew)
        np.testing.assert_array_equal(trunc, rtrunc)
        np.testing.assert_array_equal(term, rterm)
        assert list(trunc) == [step == 1] * 2
    frames = ours.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
    ours.close()
    ours.close()  # closing twice is allowed
    ref.close()
    with pytest.raises(ValueError, match="human"):
        gym.make_vec("RoboSapien/Training-v0", num_envs=2, vectorization_mode="vector_entry_point", render_mode="human")


@pytest.mark.parametrize("seed", [2**32, 2**40, -1, 1.5, True, "3"])
def test_a_bad_seed_is_refused_before_the_env_changes(seed):
    env = gym.make("RoboSapien/ScoringTest-v0")  # gymnasium's checker wraps it, and must stay usable
    env.reset(seed=1)
    rng_state = env.unwrapped.np_random.bit_generator.state
    with pytest.raises(ValueError, match=r"^seed must be a whole number in \[0, 4294967295\], got "):
        env.reset(seed=seed)
    assert env.unwrapped.np_random.bit_generator.state == rng_state
    assert env.reset()[1]["position"] == 1  # the cycle goes on from the last good reset
    env.reset(seed=2**32 - 1)  # the bound itself is a seed


def test_vector_env_seed_plus_i_must_fit():
    from tasks.gym_env import make_vector_env

    venv = make_vector_env("training", num_envs=2, time_limit=3.6)
    obs, _ = venv.reset(seed=4)
    with pytest.raises(ValueError, match=r"seed must be a whole number in \[0, 4294967294\] for 2 worlds "
                                         r"\(they take seed, seed \+ 1, \.\.\., seed \+ 1\), got 4294967295"):
        venv.reset(seed=2**32 - 1)
    with pytest.raises(ValueError, match=r"seed\[1\] must be a whole number in \[0, 4294967295\], got 1.5"):
        venv.reset(seed=[0, 1.5])
    np.testing.assert_array_equal(venv.reset(seed=2**32 - 2)[0].shape, obs.shape)
    venv.close()


def test_a_seeded_reset_restarts_the_cycle_at_the_make_time_position():
    env = gym.make("RoboSapien/ScoringTest-v0", position=3)
    assert env.reset()[1]["position"] == 3
    assert env.reset()[1]["position"] == 4
    assert env.reset(seed=0)[1]["position"] == 3  # as tasks.load("scoring_test", position=3) starts there
    assert env.reset(seed=0, options={"position": 7})[1]["position"] == 7
    assert env.reset(seed=0)[1]["position"] == 3
    dm = tasks.load("scoring_test", position=3)
    dm.reset()
    assert dm.task.position == 3
    assert gym.make("RoboSapien/ScoringTest-v0").reset(seed=0)[1]["position"] == 0


def test_make_refuses_an_unknown_argument_listing_the_accepted_ones():
    with pytest.raises(ValueError, match=r"^RoboSapien/Training-v0: seed is not an argument of gymnasium.make; seed the "
                                         r"env with env.reset\(seed=\.\.\.\)$"):
        gym.make("RoboSapien/Training-v0", seed=3)
    with pytest.raises(ValueError, match=r"^RoboSapien/Training-v0: unknown argument 'position' \(position is for "
                                         r"RoboSapien/ScoringTest-v0 only\); it takes camera, field, .*, width, xml_path$"):
        gym.make("RoboSapien/Training-v0", position=3)
    with pytest.raises(ValueError, match=r"^RoboSapien/ScoringTest-v0: unknown argument 'foo'; it takes .*position"):
        gym.make("RoboSapien/ScoringTest-v0", foo=1)


def test_a_frame_larger_than_the_offscreen_framebuffer_is_refused_at_make():
    with pytest.raises(ValueError, match=r"^width must be at most 640 pixels, the model's offscreen framebuffer width "
                                         r"\(its <visual><global offwidth=\.\.\.> sets it\), got 5000$"):
        gym.make("RoboSapien/ScoringTest-v0", render_mode="rgb_array", width=5000, height=240)
    with pytest.raises(ValueError, match=r"^height must be at most 480 pixels, .*offheight.*got 481$"):
        gym.make("RoboSapien/ScoringTest-v0", render_mode="rgb_array", width=640, height=481)
    env = gym.make("RoboSapien/ScoringTest-v0", render_mode="rgb_array", width=640, height=480)
    env.reset(seed=0)
    assert env.render().shape == (480, 640, 3)
    env.close()


@pytest.mark.parametrize("action", [2.0, np.float64(1.0), True, np.array([1]), 4])
def test_the_gym_env_takes_actions_by_the_dm_envs_rule(action):
    env = gym.make("RoboSapien/Training-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action must be an int in \[0, 4\) \(walk_forward, .*\), got "):
        env.step(action)
    with pytest.raises(ValueError, match=r"^action must be an int"):
        dm = tasks.load("training", seed=0)
        dm.reset()  # a dm_control env's first step would reset it, ignoring the action
        dm.step(action)
    env.step(np.array(2))


def test_human_render_with_a_display_that_cannot_open_raises_instead_of_exiting():
    if not sys.platform.startswith("linux"):
        pytest.skip("the X11 display check is for Linux")
    if os.path.exists("/tmp/.X11-unix/X99"):
        pytest.skip("an X server answers on :99 here")
    # In a child process: before the check, GLFW's failure ended the interpreter (status 1, no Python exception).
    code = ("import gymnasium as gym\nfrom tasks.gym_env import HumanRenderUnavailable\n"
            "try:\n    gym.make('tasks:RoboSapien/ScoringTest-v0', render_mode='human').reset(seed=0)\n"
            "except HumanRenderUnavailable as exc:\n    print('refused:', exc)\n")
    env = {k: v for k, v in os.environ.items() if k != "WAYLAND_DISPLAY"} | {"DISPLAY": ":99"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("refused: render_mode='human' needs a display, and ':99' cannot be opened: GLFW could "
                                 "not open it (X11: Failed to open display :99). Without one, use render_mode='rgb_array'")
    assert "rerun episode.rrd" in out.stdout


def test_make_names_a_scene_file_without_the_soccer_elements_not_the_camera(tmp_path):
    empty = tmp_path / "empty.xml"
    empty.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match=rf"^MJCF {re.escape(str(empty))} is not a soccer scene: it lacks body 'trunk', "):
        gym.make("RoboSapien/Training-v0", xml_path=empty)


def test_the_longest_episode_and_the_largest_field_stay_in_the_observation_space():
    # The longest episode walking forward off the carpet (12 m), and the resets of a field just inside the bound.
    from tasks.field import FIELD_DIAGONAL_MAX, FieldParams
    from tasks.soccer import TIME_LIMIT_MAX

    with pytest.raises(ValueError, match=r"^time_limit must be at most 360 s \(tasks\.soccer\.TIME_LIMIT_MAX"):
        gym.make("RoboSapien/Training-v0", time_limit=3000.0)  # 410 steps of this walked the robot out of the space
    env = gym.make("RoboSapien/Training-v0", time_limit=np.float32(2 * 3.6))  # numpy reals are numbers of seconds
    env.reset(seed=0)
    assert env.step(0)[0] in env.observation_space and env.step(0)[3]
    env = gym.make("RoboSapien/Training-v0", time_limit=TIME_LIMIT_MAX)
    obs, _ = env.reset(seed=3)  # the robot walks away from the ball, and off the carpet, for the whole episode
    steps, done = 0, False
    while not done:
        assert obs in env.observation_space, steps
        obs, _, terminated, truncated, info = env.step(0)
        steps, done = steps + 1, terminated or truncated
    assert obs in env.observation_space and info["outcome"] == "timeout" and steps == 100
    assert abs(obs[tasks.INDEX["robot_x"]]) > 10  # 12 m walked, well within the share a field leaves the robot
    side = FIELD_DIAGONAL_MAX / np.sqrt(2) - 1.5  # a square field just inside the bound, with the default margin
    for env_id in sorted(tasks.GYM_IDS.values()):
        env = gym.make(env_id, field=FieldParams(length=side, width=side))
        for seed in range(3):
            assert env.reset(seed=seed)[0] in env.observation_space


def test_async_workers_render_after_the_parent_has(tmp_path):
    """make_vector_env(backend="async") forked its workers: after the parent had rendered (an EGL context), a camera
    worker hung in its first frame for good, without an error; it spawns them then. A process of its own: the test
    must not leave a context in pytest's."""
    script = tmp_path / "parent_renders.py"
    script.write_text(
        "import numpy as np\n"
        "from tasks.gym_env import SoccerEnv, make_vector_env\n"
        "if __name__ == '__main__':\n"
        "    env = SoccerEnv('scoring_test', render_mode='rgb_array')\n"
        "    env.reset(seed=0)\n"
        "    env.render()\n"
        "    venv = make_vector_env('scoring_test', 2, backend='async', perception='camera')\n"
        "    obs, _ = venv.reset(seed=0)\n"
        "    venv.step(np.array([0, 1]))\n"
        "    venv.close()\n"
        "    print('stepped', obs.shape)\n")
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=180, env=env,
                          cwd=tmp_path)
    assert done.returncode == 0 and "stepped (2, 27)" in done.stdout, done.stderr[-2000:]


def test_a_vector_step_whose_world_diverges_names_it_and_moves_none():
    """World 1 diverging had left world 0 advanced by 3.6 s (its result lost) and the error named no world."""
    from dm_control.rl.control import PhysicsError

    venv = gym.make_vec("RoboSapien/Training-v0", num_envs=2)
    venv.reset(seed=0)
    w0, w1 = venv.unwrapped.envs
    w1.physics.named.data.qvel["ball_root"] = [1e30, 0, 0, 0, 0, 0]
    before = w0.physics.data.qpos.copy(), w0.physics.data.time
    with pytest.raises(PhysicsError, match="^world 1: simulation diverged during a macro action"):
        venv.step(np.array([0, 0]))
    np.testing.assert_array_equal(w0.physics.data.qpos, before[0])
    assert w0.physics.data.time == before[1]
    venv.close()


def test_a_closed_vector_env_says_so():
    """A step after close() had raised MuJoCo's 'rollout requested after thread pool shutdown'."""
    venv = gym.make_vec("RoboSapien/Training-v0", num_envs=2)
    venv.reset(seed=0)
    venv.close()
    for call in (lambda: venv.step(np.array([0, 0])), lambda: venv.reset(seed=0)):
        with pytest.raises(gym.error.ClosedEnvironmentError, match="the env is closed"):
            call()
    venv.close()  # twice, as gymnasium allows


def test_vector_env_masked_reset_and_attributes_as_gymnasium_sync():
    """reset(options={"reset_mask": ...}) resets only the chosen worlds, and call/get_attr/set_attr reach each world,
    the same as gymnasium's own SyncVectorEnv of the same worlds."""
    kw = {"num_envs": 3, "time_limit": 10 * 3.6}
    ours = gym.make_vec("RoboSapien/Training-v0", vectorization_mode="vector_entry_point", **kw)
    ref = gym.make_vec("RoboSapien/Training-v0", vectorization_mode="sync", **kw)
    try:
        with pytest.raises(gym.error.ResetNeeded, match="first reset"):
            ours.reset(seed=1, options={"reset_mask": np.array([True, False, True])})
        np.testing.assert_array_equal(ours.reset(seed=1)[0], ref.reset(seed=1)[0])
        actions = np.array([0, 1, 2])
        stepped, *_ = ours.step(actions)
        ref.step(actions)
        mask = np.array([False, True, False])
        obs, info = ours.reset(seed=[None, 7, None], options={"reset_mask": mask})
        robs, rinfo = ref.reset(seed=[None, 7, None], options={"reset_mask": mask})
        np.testing.assert_allclose(obs, robs, atol=1e-9)
        np.testing.assert_array_equal(obs[~mask], stepped[~mask])  # the others kept their episodes
        assert not np.array_equal(obs[1], stepped[1])
        assert list(info["_sim_time"]) == list(rinfo["_sim_time"]) == [False, True, False]
        for _ in range(2):  # the worlds not reset go on from where they were, as in gymnasium's
            o, r, *_ = ours.step(actions)
            ro, rr, *_ = ref.step(actions)
            np.testing.assert_allclose(o, ro, atol=1e-9)
            np.testing.assert_array_equal(r, rr)
        for bad in (np.array([1, 0, 0]), np.array([True, False]), [True, False, True], np.zeros(3, dtype=bool)):
            with pytest.raises(ValueError, match="reset_mask"):
                ours.reset(options={"reset_mask": bad})

        assert ours.get_attr("render_mode") == ref.get_attr("render_mode") == (None, None, None)
        sims = ours.call("render")  # a method: called in every world (no render mode: None from each)
        assert sims == ref.call("render") == (None, None, None)
        tasks_ = ours.get_attr("task")
        assert len({id(t) for t in tasks_}) == 3  # each world's own
        ours.set_attr("note", ["a", "b", "c"])
        assert ours.get_attr("note") == ("a", "b", "c")
        ours.set_attr("note", "x")
        assert ours.get_attr("note") == ("x", "x", "x")
        with pytest.raises(ValueError, match="3 values"):
            ours.set_attr("note", ["a", "b"])
    finally:
        ours.close()
        ref.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        ours.get_attr("task")
