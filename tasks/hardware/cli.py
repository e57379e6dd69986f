"""Command line of the hardware adapter (`imitq hardware ...` calls `main`).

    python -m tasks.hardware.cli calibrate --robot URL --out calib.json [--repeats N] [--speedup K] [--tracker SPEC]
    python -m tasks.hardware.cli emulator [--speedup K] [--seed S] [--perception pose|ego] [--fov DEG]
        [--listen HOST:PORT] [--cameras HOST:PORT] [--variation NAME|FILE|JSON] [--gait FILE] [--sleep-after S]
        [--hold-tolerance F]
    python -m tasks.hardware.cli send CMD --robot URL   # CMD: a name (walk_forward, wake_up, noop) or a code (0xEF)
    python -m tasks.hardware.cli codes            # the command table and each frame's timing
    python -m tasks.hardware.cli calibrate-field --camera SOURCE --out field.json [--corners "u,v ..."] [--camera-at X,Y,Z]
    python -m tasks.hardware.cli markers --out DIR [--px N]  # the ArUco markers to print (robot id 0, corners 1-4)
    python -m tasks.hardware.cli battery --run DIR [--swapped]  # a learning run's robot time since the last swap

Exit status: 0 done, 2 bad input (a URL, an option, a file; one line naming it), 3 a hardware fault (the device, the
link, the camera; STOP has been sent where a transmitter was open), 1 stopped by the operator (Ctrl-C too), or
quietly by the reader of its output, gone before a write (`codes | head -1` finds the table in the pipe: 0).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from robosapien_io.args import ENV_SEED, Parser, int_at_least, number_in, positive_number
from tasks.hardware import ir
from tasks.hardware.emulator import HOLD_TOLERANCE, PERCEPTIONS
from tasks.hardware.errors import EXIT_BAD_INPUT, EXIT_OPERATOR, HardwareError, OperatorAbort, exit_status, missing_package
from tasks.hardware.executor import HOLD_S

if TYPE_CHECKING:
    from tasks.variation import Variation

log = logging.getLogger(__name__)
# The head marker's edge (m) that `markers --robot-size` and the benchmarks' marker sizes take: at 2 cm it is 5.5 px in
# the emulator's 1600x1200 overhead view (8 cm is 22 px), less than a pixel for each of its 6 cells across; 30 cm is
# most of the robot's height (35 cm), more than a plate on its head holds.
ROBOT_MARKER_SIZE_M = (0.02, 0.3)
robot_marker_size = number_in(*ROBOT_MARKER_SIZE_M)  # the argparse type of every such option


def _marker_px(text: str) -> int:
    # A 4x4 ArUco marker is 6 cells across with its black border: OpenCV cannot draw it in fewer pixels.
    value = int_at_least(1)(text)
    if value < 6:
        raise argparse.ArgumentTypeError(f"expected at least 6 pixels (one per cell of the 6-cell marker), got {text!r}")
    return value


def _frame_size(text: str) -> tuple[int, int]:
    """`WxH` in pixels, e.g. 1920x1080."""
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        size = (0, 0)
    if not sep or not all(16 <= v <= 16384 for v in size):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (e.g. 1920x1080), got {text!r}")
    return size


def _parser(prog: str) -> argparse.ArgumentParser:
    # Parser: a prefix such as --rep would silently stand for --repeats (or for another option added later); its
    # subparsers are of its class, so they refuse prefixes too.
    p = Parser(prog=prog, description="RoboSapien over infrared: calibrate, emulate, send.")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("calibrate", help="measure each primitive's displacement on the robot")
    c.add_argument("--robot", required=True, help="transmitter URL: lirc://..., serial://..., dry:")
    c.add_argument("--out", required=True, help="calibration JSON to write")
    c.add_argument("--repeats", type=int_at_least(1), default=5, help="repetitions per action (default 5)")
    c.add_argument("--speedup", type=positive_number, default=None,
                   help="divide the action timing (rehearsal; default: the emulator's own, else 1)")
    c.add_argument("--tracker", metavar="overhead:SOURCE?calib=FILE", default=None,
                   help="measure each displacement with the overhead camera instead of typing it in (no start mark)")
    e = sub.add_parser("emulator", help="serve the IR bridge protocol on a pty, the robot simulated in MuJoCo")
    e.add_argument("--speedup", type=positive_number, default=1.0, help="robot seconds per wall second (default 1)")
    e.add_argument("--seed", type=ENV_SEED, default=0, help="the simulation's seed (default 0)")
    e.add_argument("--perception", choices=PERCEPTIONS, default=PERCEPTIONS[0],
                   help="serve the robot pose and ball (pose) or egocentric ball and posts (ego)")
    e.add_argument("--fov", type=positive_number, default=None, help="ego: the ball is unseen beyond this field of view, deg")
    # in (0, 1), as the emulator takes it: at 1 a STOP at once would still walk
    e.add_argument("--hold-tolerance", type=number_in(0.0, 1.0, low_open=True, high_open=True), default=HOLD_TOLERANCE,
                   help=f"accepted relative error of a {HOLD_S:g} s hold, in (0, 1) (default {HOLD_TOLERANCE:g})")
    e.add_argument("--listen", metavar="HOST:PORT", default=None,
                   help="serve on a TCP port (socket://HOST:PORT, as the Wi-Fi bridge) instead of a pty")
    e.add_argument("--cameras", metavar="HOST:PORT", default=None,
                   help="serve the overhead view (with the ArUco markers) and the head camera as MJPEG over HTTP: "
                   "http://HOST:PORT/overhead.mjpg and /head.mjpg (port 0: any free one)")
    e.add_argument("--head-calib", metavar="FILE", default=None,
                   help="with --cameras: write the head camera's calibration (the simulated lens, exact) to FILE, "
                        "for --perception camera:http://HOST:PORT/head.mjpg?calib=FILE")
    e.add_argument("--variation", metavar="NAME|FILE|JSON", default=None,
                   help="the simulated physics' spreads: a tasks.variation.PRESETS name, a JSON file, or an inline "
                        "object of Variation fields, e.g. '{\"friction\": 0.2}'")
    e.add_argument("--gait", metavar="FILE", default=None,
                   help="the simulated robot walks this tasks.gait.GaitParams JSON (a robot unlike the model's own)")
    e.add_argument("--sleep-after", type=positive_number, default=None, metavar="S",
                   help="the robot falls asleep after S seconds of robot time without a frame (default: never)")
    s = sub.add_parser("send", help="send one command: a name or a raw code such as 0xEF")
    s.add_argument("cmd", help=f"one of: {', '.join(ir.COMMANDS)}, or a code 0x80..0xFF")
    s.add_argument("--robot", required=True, help="transmitter URL")
    sub.add_parser("codes", help="print the command table with each frame's timing")
    f = sub.add_parser("calibrate-field", help="the overhead camera's field homography, from corner markers or corners")
    f.add_argument("--camera", required=True, help="an image file, or a camera index, device, video or stream URL")
    f.add_argument("--out", required=True, help="field calibration JSON to write")
    f.add_argument("--corners", default=None, help="the field's corners in pixels instead of markers: 'u,v u,v u,v u,v' "
                   "in the corner markers' order, 1 to 4 (the error of a wrong order names them), or 'click' to "
                   "click them in a window")
    f.add_argument("--camera-at", default=None, metavar="X,Y,Z",
                   help="the camera's position in the field frame, m (corrects the head marker's parallax)")
    f.add_argument("--size", type=_frame_size, default=None, metavar="WxH",
                   help="the frame size to ask of a camera (index or device), e.g. 1920x1080; its driver's default "
                        "otherwise, often 640x480. The tracker asks for the size the calibration was made at")
    b = sub.add_parser("battery", help="the robot time since the last battery swap of a learning run")
    b.add_argument("--run", required=True, help="the run folder (imitq train --out)")
    b.add_argument("--swapped", action="store_true", help="fresh batteries: start the clock again")
    m = sub.add_parser("markers", help="write the tracker's ArUco markers as PNG files to print")
    m.add_argument("--out", required=True, help="folder to write marker_<id>.png into")
    m.add_argument("--px", type=_marker_px, default=600, help="marker side in pixels (default 600; at least 6, a pixel "
                   "per cell)")
    m.add_argument("--robot-size", type=robot_marker_size, default=None, metavar="M",
                   help="the robot's black square to print, edge to edge (m, {:g}-{:g}; default the tracker's 0.08); "
                        "a larger one for a camera with fewer pixels across the field (it prints the tracker's options "
                        "for it)".format(*ROBOT_MARKER_SIZE_M))
    return p


def _calibrate(args: argparse.Namespace, stdin: TextIO, stdout: TextIO) -> int:
    from tasks.hardware import _advertised_speedup
    from tasks.hardware.calibrate import partial_path, run_calibration, write_calibration
    from tasks.hardware.executor import ActionExecutor
    from tasks.hardware.transmitters import open_transmitter

    _check_writable(Path(args.out), "--out")  # before the robot walks for minutes, not after
    with contextlib.ExitStack() as stack:
        source = None
        if args.tracker is not None:  # opened first: a bad spec or calibration file exits 2 before anything moves
            try:
                from tasks.hardware.tracker import open_tracker
            except ImportError as e:
                raise missing_package("calibrate --tracker", e) from None
            source = open_tracker(args.tracker)
            stack.callback(source.close)
        tx = stack.enter_context(open_transmitter(args.robot))
        # As the robot environment does: an emulator at speed-up 40 rejects holds timed at 1 (nothing would move,
        # and the operator would measure nothing).
        speedup = args.speedup if args.speedup is not None else _advertised_speedup(getattr(tx, "identity", ""))
        ex = stack.enter_context(ActionExecutor(tx, speedup=speedup))
        ex.wake()  # asleep, it would ignore the actions, and the operator would measure nothing
        calib = run_calibration(ex, repeats=args.repeats, input=stdin, output=stdout, robot=args.robot,
                                progress=partial_path(args.out), pose_source=source, measured_by=args.tracker)
    path = write_calibration(args.out, calib)
    partial_path(args.out).unlink(missing_ok=True)  # written whole: nothing left to continue
    for action, entry in calib["primitives"].items():
        m, sd = entry["mean"], entry["std"]
        stdout.write(f"{action:14s} dx {m['dx']:+.3f}+-{sd['dx']:.3f} m  dy {m['dy']:+.3f}+-{sd['dy']:.3f} m  "
                     f"dyaw {m['dyaw']:+.1f}+-{sd['dyaw']:.1f} deg\n")
    stdout.write(f"wrote {path}\n")
    return 0


def _check_writable(path: Path, flag: str) -> None:
    """ValueError naming `flag` unless a file can be written at `path` (robosapien_io.atomic.check_writable_file)."""
    from robosapien_io.atomic import OutputPathError, check_writable_file

    try:
        check_writable_file(path, choose=f"choose another {flag}")
    except OutputPathError as e:
        raise ValueError(f"{flag} {e}") from None


def variation_arg(text: str) -> Variation:
    """The emulator's `--variation`: a preset name or a JSON file, as every other command takes it, or an inline JSON
    object of `tasks.variation.Variation` fields. Raises ValueError with one line."""
    import json

    from tasks.variation import Variation

    try:
        return Variation.coerce(json.loads(text) if text.lstrip().startswith("{") else text)
    except json.JSONDecodeError as e:
        raise ValueError(f"--variation: not a JSON object of Variation fields ({e})") from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"--variation: {e}") from None


def _emulator(args: argparse.Namespace, stdout: TextIO) -> int:
    from tasks.hardware.emulator import DmControlBackend, Emulator, PtyServer, TcpServer
    from tasks.hardware.executor import install_signal_handlers

    if args.fov is not None and args.perception != "ego":
        raise ValueError("--fov applies to --perception ego only")
    if args.head_calib is not None:
        if args.cameras is None:
            raise ValueError("--head-calib is the head camera's calibration: it needs --cameras")
        _check_writable(Path(args.head_calib), "--head-calib")
    listen = _host_port(args.listen, "--listen") if args.listen is not None else None
    cameras_at = _host_port(args.cameras, "--cameras") if args.cameras is not None else None
    task_kw = {}
    if args.variation is not None:
        task_kw["variation"] = variation_arg(args.variation)
    if args.gait is not None:
        from tasks.gait import GaitParams

        try:
            task_kw["gait_params"] = GaitParams.from_json(args.gait)
        except ValueError as e:
            raise ValueError(f"--gait: {e}") from None
    install_signal_handlers()
    cameras = None
    if cameras_at is not None:
        from tasks.hardware.sim_cameras import SimCameras

        cameras = SimCameras()
    backend = DmControlBackend(seed=args.seed, perception=args.perception, fov_deg=args.fov, cameras=cameras,
                               **task_kw)
    emulator = Emulator(backend, speedup=args.speedup, hold_tolerance=args.hold_tolerance)
    emulator.sleep_after_s = args.sleep_after
    # A first scene, so that a host that only sends actions (a calibration, `send`) moves a robot from the start: the
    # scoring test's first position, as a RESET from the robot environment would set it up.
    emulator.handle("RESET scoring_test 0")
    try:
        server = PtyServer(emulator) if listen is None else TcpServer(emulator, *listen)
    except OSError as e:  # the port in use, or an address not on this machine: name the option
        raise ValueError(f"--listen {args.listen}: cannot listen there ({e.strerror or e})") from None
    mjpeg = None
    if cameras_at is not None:
        if args.head_calib is not None:
            from robosapien_io.atomic import write_json

            write_json(args.head_calib, cameras.head_calibration(backend.model_physics()))
        try:
            mjpeg = emulator.serve_cameras(*cameras_at)
        except OSError as e:
            server.stop()
            raise ValueError(f"--cameras {args.cameras}: cannot listen there ({e.strerror or e})") from None
    try:
        stdout.write(f"{getattr(server, 'path', server.url)}\n")  # first line: the pty (or URL), for scripts
        stdout.flush()
        sys.stderr.write(f"emulator: robot on {server.url} at speed-up {args.speedup:g}; Ctrl-C ends it\n")
        if mjpeg is not None:
            x, y, z = cameras.camera_xyz
            sys.stderr.write(f"emulator: cameras at {mjpeg.url('overhead')} and {mjpeg.url('head')}; calibrate with "
                             f"--camera {mjpeg.url('overhead')} --camera-at {x:g},{y:g},{z:g}\n")
            if args.head_calib is not None:
                sys.stderr.write(f"emulator: the head camera is --perception camera:{mjpeg.url('head')}"
                                 f"?calib={args.head_calib}\n")
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        if mjpeg is not None:
            mjpeg.stop()
        server.stop()
    return 0


def _host_port(text: str, option: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"{option}: expected HOST:PORT such as 127.0.0.1:7777, got {text!r}")
    return host, int(port)


def _send(args: argparse.Namespace, stdout: TextIO) -> int:
    from tasks.hardware.transmitters import open_transmitter

    code = ir.parse_command(args.cmd)  # a clear error before any device is opened
    with open_transmitter(args.robot) as tx:
        try:
            tx.send(code)
        except HardwareError:
            if code != ir.COMMANDS[ir.STOP]:
                _stop_quietly(tx)
            raise
    stdout.write(f"sent {ir.describe(code)} via {args.robot}\n")
    return 0


def _stop_quietly(tx: object) -> None:
    # A command that failed may still have reached the robot: make sure it stands still before reporting.
    try:
        tx.send(ir.STOP)  # type: ignore[attr-defined]
    except Exception as e:  # noqa: BLE001 - the first error is the one to report
        log.warning("could not send STOP: %s", e)


def _calibrate_field(args: argparse.Namespace, stdout: TextIO) -> int:
    from pathlib import Path

    from tasks.hardware.errors import ConfigError

    try:
        import cv2

        from tasks.hardware import tracker
    except ImportError as e:
        raise missing_package("calibrate-field", e) from None

    _check_writable(Path(args.out), "--out")  # before the camera is read, and in one line naming the option
    xyz = None
    if args.camera_at is not None:
        try:
            typed = tuple(float(v) for v in args.camera_at.split(","))
        except ValueError:
            typed = args.camera_at
        xyz = tracker.checked_camera_xyz(typed, "--camera-at", shown=repr(args.camera_at))
        # The tracker's marker height is its own option; the calibration is checked against the default here, and
        # against the one in use when a tracker opens it.
        tracker.check_camera_clearance(xyz, tracker.MARKER_HEIGHT_M, "--camera-at")
    if args.size is not None and not tracker.is_camera(args.camera):
        raise ConfigError(f"--size is asked of a camera (an index or a device); {args.camera} gives frames of the "
                          "size it holds")
    click = args.corners == "click"
    corners = tracker.parse_corners(args.corners) if args.corners is not None and not click else None
    if Path(args.camera).suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"):
        # A snapshot is a file the operator names: a wrong path is bad input (2), not a lost device (3).
        if not Path(args.camera).is_file():
            raise ConfigError(f"--camera {args.camera}: no such image file")
        frame = cv2.imread(args.camera)
        if frame is None:
            raise ConfigError(f"--camera {args.camera}: not an image OpenCV can read")
    else:
        cap = tracker.open_capture(args.camera, size=args.size)
        try:
            frame = tracker.FrameReader(cap, live=tracker.is_live(args.camera), name=args.camera).latest()
        finally:
            cap.release()
    size = (frame.shape[1], frame.shape[0])
    if click:
        from tasks.hardware.corner_clicker import CornerClicker

        corners = CornerClicker(frame).run()
        stdout.write(f"clicked corners: {' '.join(f'{u:.1f},{v:.1f}' for u, v in corners)}\n")  # to type next time
    if corners is not None:
        calib = tracker.calibrate_from_corners(corners, size, camera=args.camera, camera_xyz=xyz)
    else:
        calib = tracker.calibrate_from_markers(frame, camera=args.camera, camera_xyz=xyz)
    path = tracker.write_field_calibration(args.out, calib)
    stdout.write(f"field homography from {calib.points} {calib.method} on {size[0]}x{size[1]} frames: "
                 f"rms {calib.rms_m * 1000:.1f} mm; wrote {path}\n")
    if xyz is None:
        # The head marker is 0.36 m up: unseen parallax puts the robot too far out, by a sixth of its distance
        # from the point below a camera 2.5 m up.
        log.warning("no --camera-at: the robot's marker, %.2f m above the floor, is measured without its parallax "
                    "correction; calibrate again with --camera-at X,Y,Z (the point below the lens, and its height, m)",
                    tracker.MARKER_HEIGHT_M)
    return 0


def _markers(args: argparse.Namespace, stdout: TextIO) -> int:
    try:
        import cv2

        from tasks.hardware import markers
    except ImportError as e:
        raise missing_package("markers", e) from None
    from robosapien_io import atomic

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file; give the folder to write marker_<id>.png into")
    for marker_id in (markers.ROBOT_MARKER_ID, *markers.CORNER_MARKER_IDS):
        image = markers.marker_image(marker_id, args.px)
        try:
            with atomic.replacing(out / f"marker_{marker_id}.png") as tmp:
                cv2.imwrite(str(tmp), image)
        except OSError as e:
            raise ValueError(f"--out {out}: cannot write marker_{marker_id}.png there ({e.strerror or e})") from None
    from tasks.hardware.tracker import MARKER_SIZE_M, marker_offset_for

    # A print dialog sets the image's width, and the image holds a white quiet zone round the black square.
    per_square = image.shape[1] / args.px
    robot_cm, corner_cm = (args.robot_size or MARKER_SIZE_M) * 100, markers.CORNER_MARKER_SIZE_M * 100
    stdout.write(f"wrote markers {markers.ROBOT_MARKER_ID} (robot) and {list(markers.CORNER_MARKER_IDS)} (corners) "
                 f"to {out}: print the robot's black square at {robot_cm:g} cm edge to edge (marker_"
                 f"{markers.ROBOT_MARKER_ID}.png {robot_cm * per_square:.1f} cm wide with its white margin), the "
                 f"corners' at {corner_cm:g} cm ({corner_cm * per_square:.1f} cm wide)"
                 + (f"; fix it on its plate with its centre {-100 * marker_offset_for(args.robot_size):g} cm behind the "
                    f"head's and track with marker_size={args.robot_size:g}&marker_offset="
                    f"{marker_offset_for(args.robot_size):g}" if args.robot_size else "") + "\n")
    return 0


def _codes(stdout: TextIO) -> int:
    lines = []
    for name, code in ir.COMMANDS.items():
        timings = ir.encode(code)
        lines.append(f"{name:14s} {code:#04x}  {ir.frame_duration_us(timings) / 1000:5.2f} ms  "
                     f"{' '.join(map(str, timings))}\n")
    # One write, under a pipe's buffer: a reader that stops after a line (`codes | head -1`) finds the table in the
    # pipe, and the exit status is 0 however stdout is buffered (line by line under PYTHONUNBUFFERED it was 0 or 1 by
    # which process ran first).
    stdout.write("".join(lines))
    return 0


class _ReaderGone(Exception):
    """The reader of stdout closed its end of the pipe (`codes | head -1`)."""


class _Output:
    """`stdout` whose writes raise `_ReaderGone` where the reader has gone: a BrokenPipeError of a socket or a device
    is the link's fault, and must not be taken for it."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        try:
            return self.stream.write(text)
        except BrokenPipeError:
            raise _ReaderGone from None

    def flush(self) -> None:
        try:
            self.stream.flush()
        except BrokenPipeError:
            raise _ReaderGone from None

    def __getattr__(self, name: str) -> object:  # isatty, fileno, ...: the stream's own
        return getattr(self.stream, name)


def _reader_gone(stream: TextIO) -> int:
    """The exit status once stdout's reader has gone, after Python's "Note on SIGPIPE": stdout points at devnull, so
    that the interpreter's last flush of what is still buffered raises nothing, and nothing is said (the reader took
    what it wanted). Status 1 (this command line's "stopped", here by the reader): not 0, as a command that SIGPIPE
    ends is not (the shells' 141), so a pipeline under `set -o pipefail` knows the output was cut short."""
    with contextlib.suppress(AttributeError, OSError, ValueError):  # a stream without a file descriptor (a test's)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    return EXIT_OPERATOR


def main(argv: list[str] | None = None, *, stdin: TextIO | None = None, stdout: TextIO | None = None,
         prog: str = "imitq hardware") -> int:
    """Run a subcommand; returns the exit status (module doc: 2 bad input, 3 hardware fault, 1 operator stop). `prog`
    is the command as the user typed it, for the usage lines."""
    # The emulator's cameras render offscreen: without a display MuJoCo's default (GLFW) fails with a traceback. As
    # `imitq` does, before anything imports mujoco (nothing here has yet).
    os.environ.setdefault("MUJOCO_GL", "egl")
    stdin = stdin if stdin is not None else sys.stdin
    out = stdout if stdout is not None else sys.stdout
    parser = _parser(prog)
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        if not e.code:  # --help, written to sys.stdout: its reader may be gone too (`--help | head -1`)
            try:
                sys.stdout.flush()
            except BrokenPipeError:
                return _reader_gone(sys.stdout)
        return int(e.code or 0) and EXIT_BAD_INPUT
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    stdout = _Output(out)
    try:
        status = _run(args, stdin, stdout)
        stdout.flush()  # here, not at the interpreter's exit, where a reader gone is a traceback
        return status
    except _ReaderGone:
        return _reader_gone(out)
    except OperatorAbort as e:
        sys.stderr.write(f"stopped: {e}\n")
        return exit_status(e)
    except KeyboardInterrupt:  # Ctrl-C is the operator's stop too (STOP went out on the executor's way out)
        sys.stderr.write("stopped: interrupted\n")
        return exit_status(OperatorAbort())
    except (HardwareError, ValueError) as e:
        status = exit_status(e)
        sys.stderr.write(f"{'error' if status == EXIT_BAD_INPUT else 'hardware error'}: {e}\n")
        return status
    except OSError as e:  # a port in use, a folder that cannot be written: the machine's setup, not the robot
        sys.stderr.write(f"error: {e}\n")
        return EXIT_BAD_INPUT


def _run(args: argparse.Namespace, stdin: TextIO, stdout: TextIO) -> int:
    """The subcommand `args.command`; its errors are `main`'s to report."""
    if args.command == "calibrate":
        return _calibrate(args, stdin, stdout)
    if args.command == "emulator":
        return _emulator(args, stdout)
    if args.command == "send":
        return _send(args, stdout)
    if args.command == "calibrate-field":
        return _calibrate_field(args, stdout)
    if args.command == "markers":
        return _markers(args, stdout)
    if args.command == "battery":
        from tasks.hardware.progress import battery_swapped, read_battery

        if Path(args.run).exists() and not Path(args.run).is_dir():
            raise ValueError(f"--run {args.run}: is a file, not a run folder (imitq train --out)")
        if args.swapped:  # may come before the run's first trial: it makes the folder
            try:
                battery_swapped(args.run)
            except OSError as e:
                raise ValueError(f"--run {args.run}: cannot write its battery clock ({e.strerror or e})") from None
        elif not Path(args.run).is_dir():
            raise ValueError(f"--run {args.run}: no such run folder (pass --swapped to start its battery clock)")
        b = read_battery(args.run, strict=True)
        stdout.write(f"{args.run}: {b['robot_s'] / 60:.1f} min of robot time since the last swap "
                     f"({b['swapped'] or 'the start'})\n")
        return 0
    return _codes(stdout)


if __name__ == "__main__":
    raise SystemExit(main(prog="python -m tasks.hardware.cli"))
