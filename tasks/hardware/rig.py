"""A whole camera rig without a robot: the emulator on a pty, its views as MJPEG on loopback, the field calibrated.

    backend = DmControlBackend(seed=0, cameras=SimCameras(views=("overhead",)))
    with EmulatedRig(backend, folder) as rig:
        env = make_robot_env(rig.url, tracker=rig.tracker_spec())  # or perception=rig.camera_spec() for the head

stands up what a hobbyist has on the floor (the robot behind its IR bridge, an overhead camera over a field whose
corner markers have been calibrated with `python -m tasks.hardware calibrate-field`), with every part the real one
except the robot and the camera, which are simulated. The camera-chain tests and benchmarks start from it; each keeps
the backend it built, so it can read the simulation's own record of what happened.
"""

from __future__ import annotations

import io
import os
from typing import Any

from tasks.hardware.emulator import DmControlBackend, Emulator, PtyServer

# The emulator's hold check is there to catch mismatched speed-ups (a factor of 2 or more); on a loaded 2-core machine
# a STOP can be read 125 ms late (144 ms is 90 % of a 3.2 s hold at speed-up 20), so a rig allows +-90 %.
HOLD_TOLERANCE = 0.9


class EmulatedRig:
    """The emulator serving `backend` on a pty, and the cameras' calibrations, written to `folder`.

    With the backend's cameras (`DmControlBackend(cameras=SimCameras(...))`) their views are served as MJPEG; with the
    overhead view the field is calibrated from its stream's corner markers (`folder`/field.json, `tracker_spec`), and
    with the head view its intrinsics are written (`folder`/head.json, `camera_spec`), as a hobbyist's OpenCV
    calibration would give them. The first RESET (`scoring_test 0`) goes over the link, so its frames are rendered in
    the serving thread, which owns the cameras' rendering contexts. Without cameras, only the link (`url`).
    """

    def __init__(self, backend: DmControlBackend, folder: str | os.PathLike[str], *, speedup: float = 40.0) -> None:
        self.backend = backend
        self.emulator = Emulator(backend, speedup=speedup, hold_tolerance=HOLD_TOLERANCE)
        self.line = PtyServer(self.emulator).start()
        self.mjpeg: Any = None
        self.field_calibration: str | None = None
        self.head_calibration: str | None = None
        try:
            if backend.cameras is not None:
                self._calibrate(backend.cameras, os.fspath(folder))
        except BaseException:
            self.close()
            raise

    def _calibrate(self, cams: Any, folder: str) -> None:
        from robosapien_io.atomic import write_json
        from tasks.hardware.cli import main as hw_main
        from tasks.hardware.transmitters import open_transmitter

        self.mjpeg = self.emulator.serve_cameras()
        with open_transmitter(self.line.url) as tx:
            reply = tx.request("RESET scoring_test 0", timeout=60)
        if reply != "OK RESET":
            raise RuntimeError(f"EmulatedRig: the emulator answered {reply!r} to its first RESET")
        if "overhead" in cams.views:
            self.field_calibration = os.path.join(folder, "field.json")
            x, y, z = cams.camera_xyz
            # Its report (the markers found, the reprojection error) is dropped; a failure's line goes to stderr.
            if hw_main(["calibrate-field", "--camera", self.camera_url("overhead"), "--out", self.field_calibration,
                        "--camera-at", f"{x},{y},{z}"], stdout=io.StringIO()) != 0:
                raise RuntimeError("EmulatedRig: calibrate-field failed (its error is above)")
            # The tracker corrects the camera's parallax at the height of the head's marker plate.
            top, _ = cams.head_top(self.backend.physics)
            self.marker_height = float(top[2])
        if "head" in cams.views:
            self.head_calibration = os.path.join(folder, "head.json")
            write_json(self.head_calibration, cams.head_calibration(self.backend.physics))

    @property
    def url(self) -> str:
        """The robot's link, for `make_robot_env`, `open_transmitter` and the CLI's `--robot`."""
        return self.line.url

    def camera_url(self, view: str) -> str:
        return self.mjpeg.url(view)

    def tracker_spec(self, **params: Any) -> str:
        """The overhead tracker on this rig's stream and field; `params` add to (or replace) its query."""
        if self.field_calibration is None:
            raise RuntimeError("EmulatedRig.tracker_spec: the backend's cameras have no overhead view")
        query = {"calib": self.field_calibration, "marker_height": f"{self.marker_height:.3f}",
                 "marker_size": f"{self.backend.cameras.marker_size_m:g}",
                 "marker_offset": f"{self.backend.cameras.marker_offset_m:g}", **params}
        return f"overhead:{self.camera_url('overhead')}?" + "&".join(f"{k}={v}" for k, v in query.items())

    def camera_spec(self) -> str:
        """The head camera's stream and intrinsics, for `make_robot_env(perception=...)`."""
        if self.head_calibration is None:
            raise RuntimeError("EmulatedRig.camera_spec: the backend's cameras have no head view")
        return f"camera:{self.camera_url('head')}?calib={self.head_calibration}"

    def close(self) -> None:
        if self.mjpeg is not None:
            self.mjpeg.stop()
        self.line.stop()  # the serving thread frees the cameras' contexts as it ends

    def __enter__(self) -> EmulatedRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
