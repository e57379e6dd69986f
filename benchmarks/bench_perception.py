"""Head-camera perception against ground truth, and its speed.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_perception.py [--frames 300] [--actions 1] [--fovy 60]

Views come from the training task (`tasks.load("training", seed=...)`): each reset places the robot and the ball at
random, then `--actions` random macro actions follow, and every one of those states is a view. Ground truth:
- positions: the robot's pose, the ball and the post points (tasks/physics.py), made egocentric;
- visibility: a segmentation render of the same view; the ball is visible with at least `ball_min_area` of its pixels in
  the frame, a post with its foot (a point of the near half of its base circle) inside the frame and at least 10 of its
  pixels visible (so the robot's own body and the other post hide them); both within the distance limits
  (tasks/perception/ego.py).
A detection of a visible target within 10 deg and 30 % of the truth is a true positive; any other detection (nothing
there, too far off, or the left post called right) a false positive. Errors are over all detections of visible targets.

Speed: rendering (mujoco.Renderer, shadows off; a few frames with shadows on for comparison) and detection (colour
segmentation, blobs, ground projection) on the stored frames, OpenCV held to one thread, so one core. The ratio
detection fps / render fps is measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import tasks  # noqa: E402
from robosapien_io import atomic  # noqa: E402
from robosapien_io.args import ENV_SEED, Parser, int_at_least  # noqa: E402
from tasks.perception.camera import CameraConfigError, Intrinsics  # noqa: E402
from tasks.perception.sim import TARGETS, CameraPerception  # noqa: E402

SMALL = os.environ.get("ROBOSAPIEN_SMALL", "") not in ("", "0")
GATE_DEG, GATE_REL = 10.0, 0.30


def ego(p: np.ndarray, pose: np.ndarray) -> np.ndarray:
    d = np.asarray(p)[:2] - pose[:2]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def truth(physics, cp: CameraPerception, seg_renderer: mujoco.Renderer) -> dict[str, tuple[np.ndarray, bool]]:
    """Ground-truth ego position and visibility of each target in the current state."""
    pose = physics.robot_pose()
    model = physics.model.ptr
    cp.update_scene(seg_renderer, physics)
    seg = cp.warp(seg_renderer.render(), nearest=True)
    is_geom = seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM

    def pixels(geom: str) -> int:
        return int(np.count_nonzero(is_geom & (seg[..., 0] == model.geom(geom).id)))

    left, right = physics.post_positions()
    out = {}
    b = ego(physics.ball_position(), pose)
    out["ball"] = (b, pixels("ball") >= cp.detector.ball_min_area and np.hypot(*b) <= cp.limits.ball_max_dist)
    w, h = cp.camera.intrinsics.width, cp.camera.intrinsics.height
    cam_xy = cp.camera.pose_ego(**cp.attitude_of(physics))[1][:2]
    for name, xy, geom in (("left_post", left, "opponent_goal_left_post"),
                           ("right_post", right, "opponent_goal_right_post")):
        e = ego(xy, pose)
        # The foot: any point of the post's base circle (around its axis, one radius behind the goal line) in view.
        axis = ego(xy + np.array([cp.field.post_radius, 0.0]), pose)
        ring = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        base = np.stack([axis[0] + cp.field.post_radius * np.cos(ring), axis[1] + cp.field.post_radius * np.sin(ring),
                         np.zeros(16)], axis=1)
        facing = (base[:, :2] - axis) @ (cam_xy - axis) > 0  # the near half; the post hides the far one
        uv = cp.camera.project_ego(base[facing])
        foot_in = bool(np.any(np.isfinite(uv[:, 0]) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0)
                              & (uv[:, 1] <= h - 1)))
        out[name] = (e, foot_in and pixels(geom) >= 10 and np.hypot(*e) <= cp.limits.post_max_dist)
    return out


def angle_err_deg(a: np.ndarray, b: np.ndarray) -> float:
    d = math.atan2(a[1], a[0]) - math.atan2(b[1], b[0])
    return abs(math.degrees((d + math.pi) % (2 * math.pi) - math.pi))


def fovy_arg(text: str) -> float:
    """`--fovy`: a vertical field of view the camera model takes (its own check, Intrinsics.from_fovy: one range)."""
    try:
        value = float(text)
        Intrinsics.from_fovy(64, 48, value)
    except CameraConfigError as exc:  # a ValueError too: caught first
        raise argparse.ArgumentTypeError(str(exc)) from None
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected degrees, got {text!r}") from None
    return value


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int_at_least(1), default=60 if SMALL else 300)
    ap.add_argument("--actions", type=int_at_least(0), default=1,
                    help="random macro actions after each reset (each one a view)")
    ap.add_argument("--seed", type=ENV_SEED, default=0)
    ap.add_argument("--fovy", type=fovy_arg, default=None, help="vertical field of view to render (deg); default: model")
    ap.add_argument("--attitude", default="nominal", choices=("nominal", "imu", "true"))
    ap.add_argument("--multisample", action="store_true",
                    help="render with the model's multisampling (4x) instead of the camera's default, none")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if args.json:
        try:  # found out now, not after the whole benchmark
            atomic.check_writable_file(args.json, choose="choose another --json")
        except atomic.OutputPathError as exc:
            ap.error(f"--json {exc}")

    cv2.setNumThreads(1)
    env = tasks.load("training", seed=args.seed)
    env.reset()
    physics = env.physics
    cp = CameraPerception(physics, fovy_deg=args.fovy, attitude=args.attitude, multisample=args.multisample)
    seg_r = mujoco.Renderer(physics.model.ptr, cp.render_size[1], cp.render_size[0])
    seg_r.enable_segmentation_rendering()
    rng = np.random.default_rng(args.seed)

    frames, truths, attitudes, pose_list, render_t = [], [], [], [], 0.0
    while len(frames) < args.frames:
        env.reset()
        for k in range(args.actions + 1):
            if k > 0:
                ts = env.step(int(rng.integers(4)))
                if ts.last():
                    break
            t0 = time.perf_counter()
            img = cp.render(physics)
            render_t += time.perf_counter() - t0
            frames.append(img)
            truths.append(truth(physics, cp, seg_r))
            attitudes.append(cp.attitude_of(physics))
            pose_list.append(physics.robot_pose().copy())
            if len(frames) >= args.frames:
                break
    render_fps = len(frames) / render_t

    # Shadows on, for the record (a few frames only: they are slow).
    cp._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = True
    n_sh = min(20, len(frames))
    t0 = time.perf_counter()
    for _ in range(n_sh):
        cp.render(physics)
    shadow_fps = n_sh / (time.perf_counter() - t0)
    cp._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False

    # Detection on the stored frames, with each frame's own pose (the prior for the post labels).
    from tasks.perception.camera import Upright
    from tasks.perception.detect import detect
    from tasks.perception.ego import ego_measurement

    lp, rp = physics.post_positions()
    results = []
    t0 = time.perf_counter()
    for img, att, pose in zip(frames, attitudes, pose_list, strict=True):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        to_ego = np.array([[c, s], [-s, c]])
        predicted = (to_ego @ (lp - pose[:2]), to_ego @ (rp - pose[:2]))
        upright = Upright(cp.camera, **att) if att else cp._upright
        det = detect(img, cp.detector, upright)
        results.append(ego_measurement(det, cp.camera, ball_radius=cp.ball_radius, post_radius=cp.field.post_radius,
                                       goal_width=cp.field.goal_width, post_height=cp.field.goal_height, limits=cp.limits,
                                       predicted_posts=predicted,
                                       goal_normal=to_ego @ np.array([-1.0, 0.0]), **att))
    detect_fps = len(frames) / (time.perf_counter() - t0)

    figures: dict[str, dict[str, float]] = {}
    for name in TARGETS:
        tp = fp = visible = 0
        ang, rel = [], []
        for res, tr in zip(results, truths, strict=True):
            gt, vis = tr[name]
            got = getattr(res, name)
            visible += vis
            if got is None:
                continue
            xy = np.array(got.xy)
            if not vis:
                fp += 1
                continue
            a, r = angle_err_deg(xy, gt), abs(np.hypot(*xy) - np.hypot(*gt)) / np.hypot(*gt)
            ang.append(a)
            rel.append(r)
            if a <= GATE_DEG and r <= GATE_REL:
                tp += 1
            else:
                fp += 1
        figures[name] = {
            "visible": visible, "detected": tp + fp, "tp": tp,
            "recall": tp / visible if visible else math.nan, "precision": tp / (tp + fp) if tp + fp else math.nan,
            "angle_err_median_deg": float(np.median(ang)) if ang else math.nan,
            "angle_err_p90_deg": float(np.percentile(ang, 90)) if ang else math.nan,
            "dist_err_median_rel": float(np.median(rel)) if rel else math.nan,
            "dist_err_p90_rel": float(np.percentile(rel, 90)) if rel else math.nan,
        }
    # The paper's scoring test has all ten ball positions "in the robot's field of view": how many are, here?
    st_env = tasks.load("scoring_test", seed=args.seed)
    seen = []
    for _ in range(10):
        st_env.reset()
        with CameraPerception(st_env.physics, fovy_deg=args.fovy, attitude=args.attitude) as st_cp:
            st_cp.measurements(st_env.physics)
            seen.append(bool(st_cp.status.ball.visible and st_cp.status.left_post.visible
                             and st_cp.status.right_post.visible))
    w, h = cp.camera.intrinsics.width, cp.camera.intrinsics.height
    intr = cp.camera.intrinsics
    print(f"head camera: {w}x{h}, fovy {intr.fovy_deg:.1f} deg, fovx {intr.fovx_deg:.1f} deg, "
          f"attitude {args.attitude}; {len(frames)} views (training task, seed {args.seed}, "
          f"{args.actions} random actions per reset)")
    print(f"{'target':<11} {'visible':>7} {'recall':>7} {'precis.':>7} {'angle med':>9} {'p90':>6} "
          f"{'dist med':>8} {'p90':>6}")
    for name, f in figures.items():
        print(f"{name:<11} {f['visible']:>7d} {f['recall']:>7.3f} {f['precision']:>7.3f} "
              f"{f['angle_err_median_deg']:>8.2f}° {f['angle_err_p90_deg']:>5.2f}° "
              f"{100 * f['dist_err_median_rel']:>7.2f}% {100 * f['dist_err_p90_rel']:>5.1f}%")
    print(f"scoring test: ball and both posts seen at the start of {sum(seen)}/10 positions "
          f"({''.join('x' if v else '.' for v in seen)})")
    print(f"render fps (shadows off): {render_fps:.1f}   render fps (shadows on): {shadow_fps:.1f}   "
          f"detection fps (1 thread): {detect_fps:.1f}")
    print(f"ratio detection fps / render fps (same run): {detect_fps / render_fps:.2f}   "
          f"shadows off / on: {render_fps / shadow_fps:.1f}")
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus, python "
          f"{platform.python_version()}, mujoco {mujoco.__version__}, opencv {cv2.__version__}")
    if args.json:
        atomic.write_text(args.json, json.dumps({"figures": figures, "render_fps": render_fps, "shadow_fps": shadow_fps,
                                         "detect_fps": detect_fps, "frames": len(frames),
                                         "scoring_positions_seen": sum(seen), "args": vars(args) | {
                                             "json": str(args.json)}}, indent=2, default=float) + "\n")
    seg_r.close()
    cp.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
