"""The hardware-in-the-loop emulator: its protocol, and the whole chain policy -> env -> serial -> sim -> perception."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

import tasks  # noqa: E402
from tasks.behaviors import HandCodedPolicy  # noqa: E402
from tasks.hardware import make_robot_env  # noqa: E402
from tasks.hardware.emulator import DmControlBackend, Emulator, PtyServer  # noqa: E402
from tasks.hardware.errors import DeviceLostError, PerceptionError, TransmitterError  # noqa: E402
from tasks.hardware.executor import ActionExecutor  # noqa: E402
from tasks.hardware.perception import EmulatorPerception  # noqa: E402
from tasks.hardware.rig import HOLD_TOLERANCE  # noqa: E402
from tasks.hardware.transmitters import open_transmitter  # noqa: E402
from tests.conftest import SMALL  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SPEEDUP = 20.0  # 160 ms of wall time per 3.2 s hold



class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def protocol():
    clock = FakeClock()
    emu = Emulator(DmControlBackend(seed=0), speedup=1.0, clock=clock, sleep=lambda dt: None)
    emu.handle("RESET scoring_test 0")
    return emu, clock


def test_protocol_answers(protocol):
    emu, _ = protocol
    assert emu.handle("PING")[0] == "PONG robosapien-emulator 2 speedup=1"
    assert emu.handle("SEND zz")[0].startswith("ERR ? syntax")
    assert emu.handle("SEND ")[0].startswith("ERR ? syntax")
    assert emu.handle("SEND 7F")[0].startswith("ERR 7F bad-code")
    assert emu.handle("SEND A6")[0] == "ERR A6 not-emulated (step_forward)"
    assert emu.handle("SEND 81")[0] == "ERR 81 not-emulated (no table entry)"
    assert emu.handle("SEND 8E") == ("OK 8E", None)  # STOP while standing: harmless
    assert emu.handle("RESET scoring_test")[0].startswith("ERR syntax")
    assert emu.handle("FLY")[0] == "ERR unknown-request FLY"
    assert emu.handle("") == emu.handle("\r") == (None, None)
    assert emu.handle("   ")[0] == "ERR unknown-request    "  # the sketch answers a blank line that is not empty


def test_a_held_command_becomes_one_macro_action(protocol):
    emu, clock = protocol
    physics = emu.backend.physics
    x0 = physics.robot_pose()[0]
    assert emu.handle("SEND 86") == ("OK 86", None)
    clock.now = 1.0
    assert emu.handle("SEND 86") == ("OK 86", None)  # a repeat keeps the action going
    assert emu.handle("SEND 88")[0].startswith("ERR 88 not-emulated: turn_left while walk_forward")
    clock.now = 3.25
    reply, work = emu.handle("SEND 8E")
    assert reply == "OK 8E" and work is not None
    t0 = physics.data.time
    work()
    assert emu.executed == [0] and physics.data.time - t0 == pytest.approx(3.6, abs=0.01)
    assert physics.robot_pose()[0] > x0  # it walked forward


def test_a_short_hold_moves_nothing_and_is_reported(protocol):
    emu, clock = protocol
    emu.handle("SEND 80")
    clock.now = 0.9
    reply, work = emu.handle("SEND 8E")
    assert reply == "OK 8E" and work is None and emu.rejected_holds == 1
    assert '"rejected_holds":1' in emu.handle("PERCEIVE")[0]


def _episode(env, policy):
    states, ts = [], env.reset()
    policy.reset()
    states.append(ts.observation["state"])
    while not ts.last():
        ts = env.step(policy(ts.observation["state"]))
        states.append(ts.observation["state"])
    return np.array(states), env.outcome


def _direct(position: int, policy):
    sim = tasks.load("scoring_test", seed=0, position=position)
    ts = sim.reset()
    states = [ts.observation["state"]]
    while not ts.last():
        ts = sim.step(policy(ts.observation["state"]))
        states.append(ts.observation["state"])
    return np.array(states), sim.task.outcome


@pytest.mark.parametrize("perception", ["pose", "ego"])
def test_chain_reproduces_the_simulation(perception):
    policy = HandCodedPolicy()
    emulator = Emulator(DmControlBackend(seed=0, perception=perception), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)
    with PtyServer(emulator) as server:
        env = make_robot_env(f"serial://{server.path}", task="scoring_test")
        try:
            assert env.executor.speedup == SPEEDUP  # taken from the emulator's PONG
            states, outcome = _episode(env, policy)
        finally:
            env.close()
        assert server.errors == []
    ref_states, ref_outcome = _direct(0, policy)
    assert outcome == ref_outcome
    assert states.shape == ref_states.shape
    # pose: the same numbers through JSON; ego: through pose_from_posts, exact to rounding.
    assert np.allclose(states, ref_states, atol=1e-9 if perception == "ego" else 0.0)


def test_ego_perception_never_invents_an_unseen_ball():
    backend = DmControlBackend(seed=0, perception="ego", fov_deg=10.0)
    with PtyServer(Emulator(backend, speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)) as server:
        env = make_robot_env(f"serial://{server.path}", task="scoring_test", max_age_s=100.0)
        try:
            env.reset()  # position 0: the ball is 81 deg to the side, outside a 10 deg view
        except PerceptionError as e:
            assert "ball" in str(e)
        else:
            pytest.fail("a ball never seen must not be invented")
        finally:
            env.close()


def test_mismatched_speedups_are_an_error():
    with PtyServer(Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)) as server:
        env = make_robot_env(f"serial://{server.path}", speedup=SPEEDUP / 4)
        try:
            env.reset()
            with pytest.raises(PerceptionError, match="speed-ups"):
                env.step(0)
        finally:
            env.close()


def test_training_and_scoring_envs_share_one_link():
    with PtyServer(Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)) as server:
        train = make_robot_env(f"serial://{server.path}", task="training")
        score = make_robot_env(f"serial://{server.path}", task="scoring_test")
        try:
            assert train.executor.transmitter._inner is score.executor.transmitter._inner
            for env in (train, score, train):
                env.reset()
                assert env.step(2).observation["state"].shape == (27,)
        finally:
            train.close()
            score.close()
        resets = [line for line in server.emulator.received if line.startswith("RESET")]
        assert resets == ["RESET training 0", "RESET scoring_test 0", "RESET training 1"]


def test_lost_emulator_is_a_lost_device():
    server = PtyServer(Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)).start()
    env = make_robot_env(f"serial://{server.path}", retries=1, retry_delay=0.05, boot_wait=0.2)
    try:
        env.reset()
        server.stop()
        with pytest.raises((DeviceLostError, TransmitterError)):
            env.step(0)
    finally:
        env.close()


def test_cli_emulator_prints_its_pty_and_serves():
    cmd = [sys.executable, "-m", "tasks.hardware.cli", "emulator", "--speedup", str(SPEEDUP), "--seed", "3"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/"), proc.stderr.read() if proc.poll() is not None else path
        # Actions with no RESET before them (a calibration's, a `send`): they move the robot of a first scene.
        with open_transmitter(f"serial://{path}") as tx:
            before = EmulatorPerception(tx).measure()
            with ActionExecutor(tx, speedup=SPEEDUP) as ex:
                ex.execute(0)
            after = EmulatorPerception(tx).measure()
        assert before.robot_pose is not None and after.robot_pose is not None
        assert np.hypot(after.robot_pose[0] - before.robot_pose[0], after.robot_pose[1] - before.robot_pose[1]) > 0.05
        env = make_robot_env(f"serial://{path}", task="training")
        try:
            s0 = env.reset().observation["state"]
            s1 = env.step(0).observation["state"]
            assert not np.array_equal(s0, s1)
        finally:
            env.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 128 + signal.SIGTERM  # the shell's status for it
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()


@pytest.mark.slow
def test_hand_coded_behaviour_scores_through_the_emulator():
    """The scoring test on the emulated robot: the paper's hard-coded behaviour scores (10 positions; 2 when small)."""
    positions = [0, 5] if SMALL else list(range(10))
    policy = HandCodedPolicy()
    outcomes = {}
    with PtyServer(Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)) as server:
        env = make_robot_env(f"serial://{server.path}", task="scoring_test")
        try:
            for k in range(max(positions) + 1):
                if k in positions:
                    outcomes[k] = _episode(env, policy)[1]
                else:
                    env.reset()  # the emulator cycles positions with the episode count
        finally:
            env.close()
    assert outcomes == {k: "success" for k in positions}


def test_a_hold_rejected_before_a_run_does_not_fail_it():
    # `send walk_forward` then `send stop` by hand (README, "Setting up, in order", step 4) is a hold the emulator
    # rejects; a run started afterwards on the same emulator must not take it for its own first action's.
    with PtyServer(Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)) as server:
        server.emulator.handle("SEND 86")
        server.emulator.handle("SEND 8E")
        assert server.emulator.rejected_holds == 1
        env = make_robot_env(f"serial://{server.path}")
        try:
            env.reset()
            assert env.step(2).observation["state"].shape == (27,)
        finally:
            env.close()
        assert server.emulator.rejected_holds == 0


def test_calibrate_against_the_emulator_takes_its_speedup(tmp_path):
    # `python -m tasks.hardware calibrate --robot serial:///dev/pts/N` without --speedup: holds timed at speed-up 1
    # against an emulator at 20 would all be rejected, and the operator would type in moves that never happened.
    import io

    from tasks.hardware.cli import main

    # each primitive typed as moving its own way (walk_forward, walk_backward, turn_right, turn_left)
    answers = io.StringIO("".join(f"\n{m}\n" for m in ("0.1 0 0", "-0.08 0 0", "0 0 -30", "0 0 30")))
    with PtyServer(Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)) as server:
        server.emulator.handle("RESET scoring_test 0")
        assert main(["calibrate", "--robot", f"serial://{server.path}", "--out", str(tmp_path / "calib.json"),
                     "--repeats", "1"], stdin=answers, stdout=io.StringIO()) == 0
        assert server.emulator.rejected_holds == 0 and server.emulator.executed == [0, 1, 2, 3]
