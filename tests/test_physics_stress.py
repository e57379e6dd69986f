"""The physics stays finite over the accepted variation box (a small version of benchmarks/bench_stress.py)."""

import numpy as np
import pytest

import tasks
from tasks.behaviors import HandCodedPolicy
from tasks.gait import MACRO_DURATION
from tasks.soccer import WALK_PER_ACTION_MAX
from tasks.variation import MAX_SPREAD, PhysicsScaler, Variation

from .conftest import SMALL


@pytest.mark.parametrize("scale", [0.5, 1.5])
def test_scaled_ball_mass_updates_the_derived_constants(scale):
    env = tasks.load("training", seed=0)
    env.reset()
    m, d = env.physics.model.ptr, env.physics.data.ptr
    ball = m.body("ball").id
    nominal = m.body_invweight0[ball].copy()
    scaler = PhysicsScaler(m)
    scaler.apply_scales(m, d, {"friction": 1.0, "ball_mass": scale, "ball_damping": 1.0, "actuator_strength": 1.0})
    # A free body's translational inverse weight is 1 / mass: the contact solver's softness follows the new mass.
    np.testing.assert_allclose(m.body_invweight0[ball], nominal / scale, rtol=1e-6)
    scaler.apply_scales(m, d, dict.fromkeys(("friction", "ball_mass", "ball_damping", "actuator_strength"), 1.0))
    np.testing.assert_allclose(m.body_invweight0[ball], nominal, rtol=1e-12)


def test_no_divergence_at_the_corners_of_the_variation_box():
    # The scoring test puts the ball 0.6 m ahead, so every episode dribbles it: before the masses' constants were
    # recomputed, a ball scaled by 0.6-1.4 diverged in 7-10 of 10 such episodes.
    episodes, actions = (4, 10) if SMALL else (10, 14)
    env = tasks.load("scoring_test", seed=3, variation=Variation(**MAX_SPREAD), variation_draw="extremes",
                     time_limit=actions * MACRO_DURATION)
    policy = HandCodedPolicy()
    masses, walked = set(), []
    for _ in range(episodes):
        ts = env.reset()
        masses.add(round(env.task.physics_scales["ball_mass"], 3))
        while not ts.last():
            before = env.physics.robot_pose()[:2]
            ts = env.step(policy(ts.observation["state"]))  # a PhysicsError fails the test
            walked.append(np.hypot(*(env.physics.robot_pose()[:2] - before)))
        assert np.all(np.isfinite(env.physics.data.qvel))
    assert masses <= {0.5, 1.5} and len(masses) == 2
    # TIME_LIMIT_MAX, and with it the observation space's reach, rests on this bound (benchmarks/bench_stress.py
    # prints the largest step over many more actions)
    assert max(walked) < WALK_PER_ACTION_MAX


def test_bad_draw():
    with pytest.raises(ValueError, match="variation draw must be one of"):
        tasks.load("training", variation_draw="corners")
