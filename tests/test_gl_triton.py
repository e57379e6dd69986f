"""Rendering and triton in one process (README, "Troubleshooting"; tasks/gl.py).

Each check runs in a subprocess: the failure being guarded against is a segfault, which would take pytest down with it.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest

_PEER = next((m for m in ("triton", "torch") if importlib.util.find_spec(m) is not None), None)
_LINUX = sys.platform.startswith("linux")


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "MUJOCO_GL": "egl", **env})


def _llvm_loaded_expr() -> str:
    # Mesa's driver brings the system's libLLVM when an EGL display is initialised; that is the library triton clashes with.
    return "any('libLLVM' in line for line in open('/proc/self/maps'))"


@pytest.mark.skipif(not _LINUX, reason="reads /proc/self/maps")
def test_gym_make_and_step_make_no_gl_context():
    # Without a frame rendered, no EGL display is initialised, so the system's LLVM is not in the process.
    code = ("import gymnasium as gym, tasks\n"
            "env = gym.make('RoboSapien/Training-v0'); env.reset(seed=0); env.step(0)\n"
            f"print('LLVM', {_llvm_loaded_expr()})\n")
    res = _run(code)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "LLVM False" in res.stdout, res.stdout


def test_dm_control_renders_after_import_tasks():
    # dm_control's renderer is deferred, not disabled: dm_control still renders on request.
    code = ("import tasks\n"
            "from dm_control import _render, mujoco\n"
            "print('BACKEND', _render.BACKEND)\n"
            "p = mujoco.Physics.from_xml_string('<mujoco><worldbody><light pos=\"0 0 2\"/>"
            "<geom size=\".1\" rgba=\"1 0 0 1\"/></worldbody></mujoco>')\n"
            "img = p.render(32, 32)\n"
            "print('STD', float(img.std()))\n")
    res = _run(code)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "BACKEND egl" in res.stdout  # named before the first frame as dm_control would name it
    assert float(res.stdout.split("STD")[1]) > 1.0, res.stdout


@pytest.mark.skipif(_PEER is None, reason="neither triton nor torch is installed")
@pytest.mark.parametrize("render", [False, True], ids=["no-frame", "after-a-frame"])
def test_peer_import_survives_the_envs(render):
    code = ("import gymnasium as gym, tasks\n"
            f"env = gym.make('RoboSapien/Training-v0', render_mode={'rgb_array' if render else None!r})\n"
            "env.reset(seed=0); env.step(0)\n"
            f"frame = env.render() if {render} else None\n"
            "print('FRAME', None if frame is None else frame.shape)\n"
            f"import {_PEER}\n"
            "print('ALIVE')\n")
    res = _run(code)
    assert res.returncode == 0, f"exit {res.returncode} importing {_PEER}: {res.stderr[-2000:]}"
    assert "ALIVE" in res.stdout
    if render:
        assert "FRAME (240, 320, 3)" in res.stdout


@pytest.mark.skipif(_PEER is None, reason="neither triton nor torch is installed")
def test_peer_import_survives_camera_perception():
    code = ("import gymnasium as gym, tasks\n"
            "env = gym.make('RoboSapien/ScoringTest-v0', perception='camera')\n"
            "env.reset(seed=0); env.step(0)\n"
            f"import {_PEER}\n"
            "print('ALIVE')\n")
    res = _run(code)
    assert res.returncode == 0, f"exit {res.returncode} importing {_PEER}: {res.stderr[-2000:]}"
    assert "ALIVE" in res.stdout
