"""The static geometry of a MuJoCo model as rerun archetypes, and where each body goes in the entity tree.

`tasks.rerun_world` logs with these: `layout(model)` maps the robot's bodies to `world/robot/<body>`, the ball to
`world/ball` and the fixed bodies to `world/field/...`; `visual_geoms` picks the geoms MuJoCo's viewer shows, and
`geom_archetype` draws one in its body's frame (boxes, ellipsoids, capsules, cylinders, meshes; a plane as a thin box).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import rerun as rr

# MuJoCo's viewer shows geom groups 0-2 by default; Menagerie models put collision-only duplicates in group 3.
_VISIBLE_GROUPS = 3
_PLANE_THICKNESS = 0.002  # m: a plane is drawn as a thin box whose top face is the plane
_INFINITE_PLANE_HALF = 10.0  # m: MuJoCo planes of size 0 are infinite; draw them this large


def part(name: str) -> str:
    """A rerun entity-path part from a MuJoCo name (no slashes or odd characters)."""
    return re.sub(r"[^A-Za-z0-9_\-]", "_", name)


def xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions are (w, x, y, z); rerun's are (x, y, z, w)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return q[..., [1, 2, 3, 0]]


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=np.float64), np.asarray(quat_wxyz, dtype=np.float64))
    return out


def _geom_color(model: mujoco.MjModel, g: int) -> np.ndarray:
    matid = int(model.geom_matid[g])
    rgba = model.mat_rgba[matid] if matid >= 0 else model.geom_rgba[g]
    return np.clip(np.round(np.asarray(rgba) * 255.0), 0, 255).astype(np.uint8)


def geom_archetype(model: mujoco.MjModel, g: int) -> Any | None:
    """A rerun archetype drawing geom `g` in its body's frame, or None for types rerun cannot draw (hfield, sdf)."""
    gtype = int(model.geom_type[g])
    size = np.asarray(model.geom_size[g], dtype=np.float64)
    pos = np.asarray(model.geom_pos[g], dtype=np.float64)
    quat = np.asarray(model.geom_quat[g], dtype=np.float64)
    q = xyzw(quat)[None]
    color = _geom_color(model, g)[None]
    # Translucent geoms (the goal nets) are drawn as wireframes, so they never hide what is behind them.
    fill = "solid" if color[0, 3] == 255 else "majorwireframe"
    T = mujoco.mjtGeom
    if gtype == T.mjGEOM_PLANE:
        half = np.where(size[:2] > 0, size[:2], _INFINITE_PLANE_HALF)
        centre = pos + _rotate(quat, [0.0, 0.0, -0.5 * _PLANE_THICKNESS])
        return rr.Boxes3D(half_sizes=[[half[0], half[1], 0.5 * _PLANE_THICKNESS]], centers=[centre], quaternions=q,
                          colors=color, fill_mode=fill)
    if gtype == T.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=q, colors=color, fill_mode=fill)
    if gtype in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID):
        half = np.full(3, size[0]) if gtype == T.mjGEOM_SPHERE else size
        return rr.Ellipsoids3D(half_sizes=[half], centers=[pos], quaternions=q, colors=color, fill_mode=fill)
    if gtype == T.mjGEOM_CAPSULE:
        # rerun's capsule runs from its origin along +z; MuJoCo's is centred on the geom frame.
        start = pos + _rotate(quat, [0.0, 0.0, -size[1]])
        return rr.Capsules3D(lengths=[2.0 * size[1]], radii=[size[0]], translations=[start], quaternions=q,
                             colors=color, fill_mode=fill)
    if gtype == T.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2.0 * size[1]], radii=[size[0]], centers=[pos], quaternions=q, colors=color,
                              fill_mode=fill)
    if gtype == T.mjGEOM_MESH:
        mid = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        verts = model.mesh_vert[v0:v0 + nv] @ mat.reshape(3, 3).T + pos
        return rr.Mesh3D(vertex_positions=verts, triangle_indices=model.mesh_face[f0:f0 + nf],
                         albedo_factor=color[0])
    return None


def visual_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    """The geoms of `body` to draw: those MuJoCo's viewer shows by default (groups 0-2) if the body has any, else all.

    Menagerie-style models duplicate each shape as a visual geom (group 2) and a collision geom (group 3): drawing only
    the visible groups avoids the duplicates, while bodies whose only geoms are collision geoms (goal posts) still show.
    Fully transparent geoms are never drawn.
    """
    start, num = int(model.body_geomadr[body]), int(model.body_geomnum[body])
    if start < 0:
        return []
    geoms = [g for g in range(start, start + num) if model.geom_rgba[g][3] > 0 or model.geom_matid[g] >= 0]
    visible = [g for g in geoms if model.geom_group[g] < _VISIBLE_GROUPS]
    return visible or geoms


def entity_name(model: mujoco.MjModel, objtype: mujoco.mjtObj, i: int, prefix: str) -> str:
    """The entity-path part naming object `i` of `objtype`: its MuJoCo name, or `prefix` and its index if it has none."""
    name = mujoco.mj_id2name(model, objtype, i)
    return part(name) if name else f"{prefix}{i}"


@dataclass
class Layout:
    """Where each MuJoCo body goes in the entity tree, computed once per model."""

    dynamic: list[int] = field(default_factory=list)  # bodies with a pose to log per sample
    dynamic_paths: list[str] = field(default_factory=list)
    static: list[int] = field(default_factory=list)  # bodies (0 = world) whose pose is fixed
    static_paths: list[str] = field(default_factory=list)
    robot_bodies: list[int] = field(default_factory=list)
    ball_body: int = -1


def layout(model: mujoco.MjModel, robot_root: str = "trunk", ball: str = "ball") -> Layout:
    """Map bodies to entity paths: robot subtree -> `world/robot/<body>`, ball -> `world/ball`, statics -> `world/field`."""
    out = Layout()
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_root)
    robot_rootid = int(model.body_rootid[root]) if root >= 0 else -1
    out.ball_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ball)
    for b in range(model.nbody):
        name = entity_name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body")
        moves = b > 0 and (int(model.body_weldid[b]) != 0 or int(model.body_mocapid[b]) >= 0)
        if b == out.ball_body:
            path = "world/ball"
        elif robot_rootid >= 0 and int(model.body_rootid[b]) == robot_rootid:
            path = f"world/robot/{name}"
            out.robot_bodies.append(b)
        elif moves:
            path = f"world/objects/{name}"
        else:
            path = "world/field" if b == 0 else f"world/field/{name}"
        (out.dynamic if moves else out.static).append(b)
        (out.dynamic_paths if moves else out.static_paths).append(path)
    return out
