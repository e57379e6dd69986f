"""Which overhead camera and head marker a hobbyist needs: the tracker per frame, per resolution and marker size.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_tracker_sizing.py [--seeds 0,1] [--starts 25]
        [--sizes 640x480,1280x720,1600x1200,1920x1080] [--markers 0.08,0.12] [--blur 0]

For each camera size and head-marker size: the emulator's overhead view (`tasks.hardware.sim_cameras.SimCameras`, from
10 m, the markers drawn in; each camera's lens covers at least the emulator's 4:3 view, so a 16:9 one covers more of
the floor along the field) of the robot standing where training situations put it (`tasks.load("training", seed=S)`,
`--starts` resets per seed: anywhere on the field, any heading), with `--blur SIGMA` blurred by a Gaussian of SIGMA
pixels (`SimCameras(overhead_blur_px=...)`, a webcam's soft lens: an assumption, not a measured camera), and
JPEG-compressed as the emulator's MJPEG stream sends it. The field is calibrated from the first frame's corner
markers, then `OverheadTracker.view` reads every frame. Printed per configuration: the marker's size in pixels, the
frames the robot's marker is found in, the position and heading error of those against the simulation (median and
95th percentile), and the tilt read off the standing robot's marker (95th percentile and largest: the tracker votes a
fall at 50 deg); the baseline, ratio 1, is the emulator's own camera (1600 x 1200, 8 cm).

What a frame alone cannot say, a closed loop does: `bench_hw_camera_chain.py --overhead-size WxH --marker-size M
--blur SIGMA`.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np

from robosapien_io.args import ENV_SEED, Parser, comma_separated

os.environ.setdefault("MUJOCO_GL", "egl")

BASELINE = ((1600, 1200), 0.08)


def _sizes(text: str) -> list[tuple[int, int]]:
    out = []
    for item in text.split(","):
        w, _, h = item.partition("x")
        if not (w.isdigit() and h.isdigit()) or int(w) < 64 or int(h) < 48:
            raise ValueError(f"--sizes: expected WIDTHxHEIGHT items such as 1280x720, got {item!r}")
        out.append((int(w), int(h)))
    return out


def measure(size: tuple[int, int], marker_m: float, seeds: list[int], starts: int, blur: float) -> dict:
    import cv2

    import tasks
    from tasks.hardware.mjpeg import JPEG_QUALITY
    from tasks.hardware.sim_cameras import SimCameras
    from tasks.hardware.tracker import OverheadTracker, calibrate_from_markers

    def as_streamed(frame: np.ndarray) -> np.ndarray:
        ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        return cv2.imdecode(jpeg, cv2.IMREAD_COLOR)

    # Both place a larger marker further back, clear of the ball at the robot's feet (`tracker.marker_offset_for`).
    cams = SimCameras(views=("overhead",), overhead_size=size, marker_size_m=marker_m, overhead_blur_px=blur)
    found, pos, head, px, tilt = 0, [], [], [], []
    tracker = None
    try:
        for seed in seeds:
            env = tasks.load("training", seed=seed)
            for _ in range(starts):
                env.reset()
                physics = env.physics
                frame = as_streamed(cams.frames(physics)["overhead"])
                if tracker is None:
                    calib = calibrate_from_markers(frame, camera_xyz=cams.camera_xyz)
                    top, _ = cams.head_top(physics)
                    tracker = OverheadTracker(None, calib, live=False, marker_size_m=marker_m,
                                              marker_height_m=float(top[2]))
                view = tracker.view(frame)
                truth = physics.robot_pose()
                if view.robot_pose is None:
                    continue
                found += 1
                x, y, yaw = view.robot_pose
                pos.append(100.0 * math.hypot(x - truth[0], y - truth[1]))
                head.append(abs(math.degrees(math.remainder(yaw - truth[2], 2 * math.pi))))
                tilt.append(view.tilt_deg)  # the robot stands: any tilt read is error, and 50 deg votes a fall
                c = view.marker_px
                px.append(float(np.mean([np.linalg.norm(c[i] - c[(i + 1) % 4]) for i in range(4)])))
    finally:
        cams.close()
    n = len(seeds) * starts

    def q(v: list[float], p: float) -> float:
        return float(np.percentile(v, p)) if v else math.nan

    return {"size": size, "marker_m": marker_m, "frames": n, "found": found, "marker_px": q(px, 50),
            "pos_median_cm": q(pos, 50), "pos_p95_cm": q(pos, 95), "head_median_deg": q(head, 50),
            "head_p95_deg": q(head, 95), "tilt_p95_deg": q(tilt, 95), "tilt_max_deg": max(tilt, default=math.nan)}


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=comma_separated(ENV_SEED), default="0,1", help="comma-separated training seeds")
    ap.add_argument("--starts", type=int, default=25, help="robot placements per seed")
    ap.add_argument("--sizes", default="640x480,1280x720,1600x1200,1920x1080", help="camera sizes, WIDTHxHEIGHT")
    ap.add_argument("--markers", default="0.08,0.12", help="head-marker sizes (m, the black square's edge)")
    ap.add_argument("--blur", type=float, default=0.0, help="Gaussian blur sigma in pixels before compression")
    a = ap.parse_args(argv)
    try:
        seeds = a.seeds
        sizes = _sizes(a.sizes)
        marker_sizes = [float(m) for m in a.markers.split(",")]
        if a.starts < 1 or not a.blur >= 0 or not all(0.02 <= m <= 0.3 for m in marker_sizes):
            raise ValueError("--starts must be >= 1, --blur >= 0 and --markers between 0.02 and 0.3 m")
    except ValueError as e:
        print(f"bench_hw_tracker_sizing: {e}", file=sys.stderr)
        return 2
    configs = [BASELINE] + [(s, m) for s in sizes for m in marker_sizes if (s, m) != BASELINE]
    from tasks.hardware.errors import PerceptionError

    try:
        rows = [measure(s, m, seeds, a.starts, a.blur) for s, m in configs]
    except PerceptionError as e:  # a camera too small to see the corner markers cannot be calibrated at all
        print(f"bench_hw_tracker_sizing: {e}", file=sys.stderr)
        return 1
    base = rows[0]
    print(f"overhead tracker per frame: seeds {seeds}, {a.starts} placements each, JPEG as streamed"
          + (f", blur sigma {a.blur:g} px" if a.blur else ""))
    print(f"{'camera':>10s} {'marker':>6s} {'px':>5s} {'found':>9s} {'pos med/p95 cm':>15s} {'head med/p95 deg':>17s}"
          f" {'tilt p95/max':>12s} {'pos p95 / base':>14s} {'head p95 / base':>15s}")
    for r in rows:
        w, h = r["size"]
        print(f"{w:>5d}x{h:<4d} {100 * r['marker_m']:>4.0f}cm {r['marker_px']:>5.1f} {r['found']:>4d}/{r['frames']:<4d} "
              f"{r['pos_median_cm']:>6.2f} / {r['pos_p95_cm']:<6.2f} {r['head_median_deg']:>7.2f} / {r['head_p95_deg']:<7.2f}"
              f" {r['tilt_p95_deg']:>5.1f} / {r['tilt_max_deg']:<4.1f}"
              f" {r['pos_p95_cm'] / base['pos_p95_cm']:>14.2f} {r['head_p95_deg'] / base['head_p95_deg']:>15.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
