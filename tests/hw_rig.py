"""The emulator with its cameras, for the tests that run the whole camera chain (tests/test_hw_camera_chain.py,
tests/test_hw_calibrate_tracker.py)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from tasks.hardware.cli import main as hw_main  # noqa: E402
from tasks.hardware.emulator import DmControlBackend, Emulator, PtyServer  # noqa: E402
from tasks.hardware.sim_cameras import SimCameras  # noqa: E402

SPEEDUP = 40.0
HOLD_TOLERANCE = 0.9  # see tests/test_hw_emulator.py: a loaded CI machine reads a STOP late


class Rig:
    """The emulator on a pty with its cameras on a loopback HTTP port, and a field calibration made from the stream."""

    def __init__(self, tmp_path, views=("overhead",), backend=DmControlBackend, **task_kw) -> None:
        self.cameras = SimCameras(views=views)
        self.backend = backend(seed=0, cameras=self.cameras, **task_kw)
        self.emulator = Emulator(self.backend, speedup=SPEEDUP, hold_tolerance=HOLD_TOLERANCE)
        self.line = PtyServer(self.emulator).start()
        self.mjpeg = self.emulator.serve_cameras()
        # The first frames come with the first RESET, rendered in the emulator's own thread.
        from tasks.hardware.transmitters import open_transmitter

        with open_transmitter(self.line.url) as tx:
            assert tx.request("RESET scoring_test 0", timeout=60) == "OK RESET"
        self.calib = tmp_path / "field.json"
        x, y, z = self.cameras.camera_xyz
        assert hw_main(["calibrate-field", "--camera", self.mjpeg.url("overhead"), "--out", str(self.calib),
                        "--camera-at", f"{x},{y},{z}"]) == 0
        top, _ = self.cameras.head_top(self.backend._env.physics)
        self.marker_height = float(top[2])

    def tracker_spec(self, **extra) -> str:
        params = "&".join(f"{k}={v}" for k, v in {"calib": self.calib, "marker_height": f"{self.marker_height:.3f}",
                                                   **extra}.items())
        return f"overhead:{self.mjpeg.url('overhead')}?{params}"

    def close(self) -> None:
        self.mjpeg.stop()
        self.line.stop()  # the serving thread frees the cameras' contexts as it ends
