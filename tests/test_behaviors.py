"""The hand-coded behaviour scores 10/10 in the scoring test and most training situations."""

import numpy as np
import pytest

from tasks.behaviors import TURN_LEFT, TURN_RIGHT, WALK_BACKWARD, WALK_FORWARD, HandCodedPolicy, main, run_episodes
from tasks.state import INDEX
from tests.conftest import SMALL, handcoded_durations


def test_scores_ten_of_ten():
    result = run_episodes("scoring_test", episodes=10)
    assert result["outcomes"] == ["success"] * 10, result["outcomes"]
    assert all(d < 300 for d in result["durations_s"])


@pytest.mark.slow
def test_training_situations_success_rate():
    n = 20 if SMALL else 100
    result = run_episodes("training", episodes=n, seed=123)
    assert result["success_rate"] >= 0.9, result


def _state(ball, left_post, right_post):
    s = np.zeros(27)
    s[INDEX["ball_x_ego"]], s[INDEX["ball_y_ego"]] = ball
    s[INDEX["left_post_x_ego"]], s[INDEX["left_post_y_ego"]] = left_post
    s[INDEX["right_post_x_ego"]], s[INDEX["right_post_y_ego"]] = right_post
    return s


@pytest.mark.parametrize("ball, left_post, right_post, action", [
    ((0.3, 0.0), (3.3, 0.5), (3.3, -0.5), WALK_FORWARD),  # lined up behind the ball, the goal beyond it: dribble
    ((0.1, 0.0), (-3.0, -0.5), (-3.0, 0.5), WALK_BACKWARD),  # the ball at the toes, the goal behind: room to turn
    ((0.0, 1.0), (-0.5, 4.0), (0.5, 4.0), TURN_LEFT),  # the ball and the goal beyond it on the left
    ((0.0, -1.0), (0.5, -4.0), (-0.5, -4.0), TURN_RIGHT),  # ... and mirrored, on the right
])
def test_acts_on_where_the_observation_puts_the_ball_and_the_goal(ball, left_post, right_post, action):
    assert HandCodedPolicy()(_state(ball, left_post, right_post)) == action


def test_uses_only_the_observation():
    # An episode's states, given to a new controller with no episode behind it, give the episode's actions: the
    # controller keeps nothing between steps and reads nothing but the state vector.
    import tasks

    env, policy = tasks.load("scoring_test", seed=0), HandCodedPolicy()
    ts, states, actions = env.reset(), [], []
    while not ts.last():
        states.append(ts.observation["state"].copy())
        actions.append(policy(states[-1]))
        ts = env.step(actions[-1])
    assert len(set(actions)) >= 3, actions  # a controller that plays one action would pass the rest trivially
    fresh = HandCodedPolicy()
    assert [fresh(s) for s in reversed(states)] == actions[::-1]


def test_cli_rejects_bad_episodes(capsys):
    with pytest.raises(SystemExit) as err:
        main(["--episodes", "0"])
    assert err.value.code != 0
    # the usage names the command a user types, not the file behind it
    assert "python -m tasks.behaviors: error: --episodes must be positive" in capsys.readouterr().err


@pytest.mark.parametrize("seed, match", [("-1", "argument --seed: expected a whole number in [0, 4294967295], got '-1'"),
                                         (str(2**32), "argument --seed: expected a whole number in [0, 4294967295], got "
                                                      "'4294967296'")])
def test_cli_rejects_a_seed_the_reset_does_not_take(capsys, seed, match):
    with pytest.raises(SystemExit) as err:
        main(["--episodes", "1", "--seed", seed])
    assert err.value.code == 2
    out = capsys.readouterr().err
    assert match in out and "Traceback" not in out


@pytest.mark.slow
def test_scores_from_the_head_camera_and_the_world_model():
    # The robot's own view: one rendered frame per action, fused with the odometry; no simulator pose. A ball at the
    # toes must stay in view while dribbling (at fovy 75, 30 deg down, this scored 0/10).
    import tasks

    positions = (2, 5) if SMALL else tuple(range(10))
    env = tasks.load("scoring_test", seed=0, perception="camera")
    policy = HandCodedPolicy()
    outcomes, durations = [], []
    for k in positions:
        env.task.select_position(k)
        ts = env.reset()
        while not ts.last():
            ts = env.step(policy(ts.observation["state"]))
        outcomes.append(env.task.outcome)
        durations.append(env.physics.data.time)
        assert env.task.world_model.pose_age < 30  # the posts were seen on the way
    assert outcomes.count("success") >= (len(positions) if SMALL else 9), outcomes
    # The target for the robot's own view: at most 1.25x the ground-truth duration, over the same starts.
    ok = [(d, t) for o, d, t in zip(outcomes, durations, handcoded_durations(positions), strict=True) if o == "success"]
    assert np.mean([d for d, _ in ok]) <= 1.25 * np.mean([t for _, t in ok]), ok


def test_cli_refuses_an_unknown_start_with_nothing_to_hold_a_belief_in_one_line(capsys):
    assert main(["--task", "training", "--start-pose", "unknown", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "start_pose='unknown' needs a world model" in err


def test_cli_takes_perception_and_a_variation_preset(capsys):
    assert main(["--episodes", "1", "--variation", "nominal", "--json"]) == 0
    assert '"success_rate"' in capsys.readouterr().out


def test_cli_says_the_success_rate_when_no_episode_succeeds(capsys, monkeypatch):
    import tasks.behaviors as behaviors

    def no_goal(task, episodes, seed, **kwargs):
        return {"task": task, "episodes": episodes, "seed": seed, "success_rate": 0.0, "mean_success_duration_s": None,
                "outcomes": ["timeout"], "durations_s": [300.0], "wall_per_action_s": 0.01}

    monkeypatch.setattr(behaviors, "run_episodes", no_goal)
    assert main(["--episodes", "1"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "scoring_test: success rate 0% over 1 episodes; no success"
