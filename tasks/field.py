"""The soccer field, goals and ball as parameters, and the MJCF fragment generated from them.

`models/field/field.xml` is this module's output for the default `FieldParams` (`python -m tasks.field` rewrites it, and a
test checks the two agree), so the shipped MJCF holds every number while non-default fields can still be built in memory.
Sources and assumptions for each default are in `models/field/README.md`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from robosapien_io import atomic
from robosapien_io.args import Parser, run_script
from robosapien_io.checks import finite_float

# The gymnasium observation space (tasks.gym_env) bounds every position and distance of an observation by this one
# reach (m), the same for every field and time limit: vector envs, a learner's features and recorded datasets share
# one space. A field takes up to FIELD_DIAGONAL_MAX of it: a point of the field is within half that of the centre
# spot, and two points are within that of each other. The rest is the robot's walk off the field, along MuJoCo's
# endless floor plane, in the longest episode (tasks.soccer.TIME_LIMIT_MAX is derived from it).
OBSERVATION_REACH = 50.0
# m: the longest diagonal a field may have (`FieldParams.diagonal`), the carpet and any goal standing beyond it; the
# default's is 7.5 m, so a field several times the size of the default fits.
FIELD_DIAGONAL_MAX = 20.0
# m: how far the standing robot's feet reach from its trunk's axis, the farthest corner of a sole
# (models/robosapien/robosapien.xml: 12 x 7 cm soles centred 1 cm ahead of the ankles, the ankles 4.5 cm either side
# of the centre line; tests/test_field.py checks it against the compiled model).
# The sliding friction of the robot's soles (models/robosapien/robosapien.xml; tests/test_field.py checks it). MuJoCo
# takes the larger of two geoms' friction, so a carpet below it changes nothing.
SOLE_FRICTION = 1.0
ROBOT_FOOT_REACH = math.hypot(0.06 + 0.01, 0.045 + 0.035)
# The scoring test (tasks.soccer.scoring_situation) stands the robot on the centre circle's far point and puts the ball
# on the circle's goal-side half: at least sqrt(2) radii from the robot (the chord to a quarter of the circle, a point
# at +-90 deg). So the ball starts clear of the feet on a circle of radius at least (ROBOT_FOOT_REACH + ball_radius)
# times this:
_SCORING_BALL_CLEARANCE = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class FieldParams:
    """Geometry and material of the pitch, the goals and the ball (SI units)."""

    length: float = 4.5  # inside the lines, along x (goal to goal)
    width: float = 3.0  # inside the lines, along y
    margin: float = 0.75  # carpet beyond the lines
    line_width: float = 0.05
    centre_circle_radius: float = 0.6
    goal_width: float = 1.5  # between the posts' centres
    goal_depth: float = 0.5
    goal_height: float = 0.9
    post_radius: float = 0.04
    net_thickness: float = 0.01  # the nets' half-thickness (an MJCF box size is a half-size): 2 cm thick boxes
    carpet_friction: float = 1.0
    ball_radius: float = 0.0325  # a tennis-ball-sized ball: 6.5 cm diameter
    ball_mass: float = 0.057
    ball_sliding_friction: float = 0.8
    ball_torsional_friction: float = 0.005
    ball_rolling_friction: float = 0.002  # m; alone, about 0.4 m/s^2 of rolling deceleration, a carpet
    # N s/m (and N m s/rad: MuJoCo damps all six dofs of the free joint alike) for air drag and carpet pile; on the
    # rotational dofs it dominates the rolling friction, and a ball rolling at 0.8 m/s stops within 5 cm
    ball_damping: float = 0.002

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            # Computed with in floats (the MJCF's sizes, the world model's geometry): finite as a float.
            if not finite_float(value) or value < 0:
                raise ValueError(f"FieldParams.{f.name} must be a finite number >= 0, got {value!r}")
            if not isinstance(value, int | float):  # a numpy scalar: a plain number, as a run's config.json records it
                object.__setattr__(self, f.name, float(value))
        # Each of these is a size (or half-size) of a geom: MuJoCo refuses to build a zero one.
        for name in ("length", "width", "line_width", "centre_circle_radius", "goal_width", "goal_depth",
                     "goal_height", "post_radius", "net_thickness", "ball_radius", "ball_mass"):
            if getattr(self, name) <= 0:
                raise ValueError(f"FieldParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.carpet_friction < SOLE_FRICTION:  # it had been accepted and changed nothing
            raise ValueError(f"FieldParams.carpet_friction must be >= {SOLE_FRICTION:g}, the robot's soles': MuJoCo "
                             f"takes the larger of two geoms' friction, so {self.carpet_friction!r} would change nothing "
                             "(a slipperier floor: tasks.variation.Variation(friction=...), which scales every geom's)")
        if self.goal_width >= self.width:
            raise ValueError(f"FieldParams.goal_width ({self.goal_width}) must be smaller than width ({self.width})")
        smallest = self.min_centre_circle_radius
        if self.centre_circle_radius < smallest:
            raise ValueError(f"FieldParams.centre_circle_radius must be >= {smallest:.4g} m with ball_radius "
                             f"{self.ball_radius}, so that the scoring test's ball, on the circle, starts clear of the "
                             f"robot's feet at its far point, got {self.centre_circle_radius!r}")
        if self.diagonal > FIELD_DIAGONAL_MAX:
            raise ValueError(f"FieldParams: a field of length {self.length}, width {self.width}, margin {self.margin} "
                             f"and goal_depth {self.goal_depth} is {self.diagonal:.4g} m across; it must be at most "
                             f"{FIELD_DIAGONAL_MAX:g} m (tasks.field.FIELD_DIAGONAL_MAX), what the observation space's "
                             "bounds leave a field")

    @property
    def half_length(self) -> float:
        return 0.5 * self.length

    @property
    def half_width(self) -> float:
        return 0.5 * self.width

    @property
    def carpet_half_size(self) -> tuple[float, float]:
        """m: the carpet's half-length and half-width, the field inside the lines plus the margin."""
        return self.half_length + self.margin, self.half_width + self.margin

    @property
    def diagonal(self) -> float:
        """m: the diagonal of the box holding the carpet and both goals (a goal deeper than the margin stands out)."""
        half_x = self.half_length + max(self.margin, self.goal_depth + 2.0 * self.net_thickness)
        return 2.0 * math.hypot(half_x, self.half_width + self.margin)

    @property
    def min_centre_circle_radius(self) -> float:
        """m: the smallest centre circle whose scoring-test ball starts clear of the robot's feet."""
        return (ROBOT_FOOT_REACH + self.ball_radius) * _SCORING_BALL_CLEARANCE


def _f(x: float) -> str:
    return f"{x:.6g}"


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


GOALS = {"opponent_goal": +1, "own_goal": -1}  # the goals' bodies and their side: x = side * half_length


def goal_posts(p: FieldParams, goal: str = "opponent_goal") -> tuple[tuple[float, float], tuple[float, float]]:
    """A goal's left and right post points on its goal line (x, y), "left" as seen by an attacker facing that goal:
    the MJCF's `<goal>_left_post` / `<goal>_right_post` sites, the posts' axes one post radius behind them."""
    if goal not in GOALS:
        raise ValueError(f"goal: expected one of {list(GOALS)}, got {goal!r}")
    side = GOALS[goal]
    x0, gw = side * p.half_length, 0.5 * p.goal_width
    return (x0, side * gw), (x0, -side * gw)


def _goal(name: str, side: int, p: FieldParams, material: str) -> list[str]:
    """A goal on the goal line at x = side * half_length, opening towards the field centre."""
    x0 = side * p.half_length
    gw, gd, gh, pr, nt = 0.5 * p.goal_width, p.goal_depth, p.goal_height, p.post_radius, p.net_thickness
    back = x0 + side * (gd + nt)
    mid = x0 + side * 0.5 * gd
    lines = [f'    <body name="{name}" pos="0 0 0">']
    for post, (_, y) in zip(("left", "right"), goal_posts(p, name), strict=True):
        lines.append(
            f'      <geom name="{name}_{post}_post" class="goal_post" material="{material}" '
            f'pos="{_v(x0 + side * pr, y, 0.5 * gh)}" size="{_v(pr, 0.5 * gh)}"/>'
        )
        lines.append(f'      <site name="{name}_{post}_post" pos="{_v(x0, y, 0)}" size="0.02" rgba="1 0 0 0"/>')
    # The crossbar and the net's roof are out of reach (the robot is 34.8 cm tall, the ball only rolls): they render
    # but do not collide, which keeps them out of the collision search of every physics step.
    out_of_reach = 'contype="0" conaffinity="0"'
    lines += [
        f'      <geom name="{name}_crossbar" class="goal_post" material="{material}" '
        f'pos="{_v(x0 + side * pr, 0, gh)}" zaxis="0 1 0" size="{_v(pr, gw)}" {out_of_reach}/>',
        f'      <geom name="{name}_net_back" class="net" pos="{_v(back, 0, 0.5 * gh)}" size="{_v(nt, gw + nt, 0.5 * gh)}"/>',
        f'      <geom name="{name}_net_left" class="net" pos="{_v(mid, gw + nt, 0.5 * gh)}" '
        f'size="{_v(0.5 * gd, nt, 0.5 * gh)}"/>',
        f'      <geom name="{name}_net_right" class="net" pos="{_v(mid, -gw - nt, 0.5 * gh)}" '
        f'size="{_v(0.5 * gd, nt, 0.5 * gh)}"/>',
        f'      <geom name="{name}_net_top" class="net" pos="{_v(mid, 0, gh + nt)}" size="{_v(0.5 * gd, gw, nt)}" '
        f'{out_of_reach}/>',
        "    </body>",
    ]
    return lines


def field_xml(p: FieldParams = FieldParams()) -> str:
    """MJCF fragment (a whole <mujoco> element, meant for <include>) of the field, both goals and the ball."""
    hl, hw, lw = p.half_length, p.half_width, p.line_width
    z = 0.0005  # lines sit just above the carpet so they render on top; they have no collision
    lines_xml = [
        f'    <geom name="line_left" class="line" pos="{_v(0, hw, z)}" size="{_v(hl + 0.5 * lw, 0.5 * lw, z)}"/>',
        f'    <geom name="line_right" class="line" pos="{_v(0, -hw, z)}" size="{_v(hl + 0.5 * lw, 0.5 * lw, z)}"/>',
        f'    <geom name="line_goal_opponent" class="line" pos="{_v(hl, 0, z)}" size="{_v(0.5 * lw, hw, z)}"/>',
        f'    <geom name="line_goal_own" class="line" pos="{_v(-hl, 0, z)}" size="{_v(0.5 * lw, hw, z)}"/>',
        f'    <geom name="line_centre" class="line" pos="{_v(0, 0, z)}" size="{_v(0.5 * lw, hw, z)}"/>',
        # The centre circle: a white disc under a slightly smaller green one.
        f'    <geom name="centre_circle" class="line" type="cylinder" pos="{_v(0, 0, z)}" '
        f'size="{_v(p.centre_circle_radius + 0.5 * lw, z)}"/>',
        f'    <geom name="centre_circle_inner" class="line" type="cylinder" material="carpet" pos="{_v(0, 0, 2.2 * z)}" '
        f'size="{_v(p.centre_circle_radius - 0.5 * lw, 1.2 * z)}"/>',
        f'    <geom name="centre_spot" class="line" type="cylinder" pos="{_v(0, 0, 3.5 * z)}" size="{_v(lw, z)}"/>',
    ]
    friction = _v(p.ball_sliding_friction, p.ball_torsional_friction, p.ball_rolling_friction)
    ball_comment = [
        "    <!-- The ball: size, mass, friction, damping as in README.md. Its inertia is MuJoCo's solid sphere, 2/5 m r^2,",
        "         and its contacts keep MuJoCo's default solref / solimp (critically damped: no bounce): assumptions.",
        "         The start position is a placeholder (the `home` keyframe leaves it there); the tasks place the ball. -->",
    ]
    out = [
        '<mujoco model="field">',
        "  <!-- Generated by `python -m tasks.field` from tasks.field.FieldParams; edit the parameters, not this file.",
        "       Sources and assumptions of every number: README.md beside this file. -->",
        "  <default>",
        '    <default class="field">',
        '      <default class="line">',
        '        <geom type="box" contype="0" conaffinity="0" group="2" material="line"/>',
        "      </default>",
        "      <!-- Posts and nets: friction 0.5 and the nets' solref 0.01 1.5 are assumptions. Neither reaches the ball",
        "           (its priority sets its contacts' friction and solref), and against a robot geom MuJoCo takes the",
        "           larger friction (the robot's 1) and the mean solref (0.015 1.25). No mass: the goals are fixed to",
        "           the world, and MuJoCo's default density would give each 77 kg that enters no equation. -->",
        '      <default class="goal_post">',
        '        <geom type="cylinder" group="0" density="0" friction="0.5 0.005 0.0001"/>',
        "      </default>",
        '      <default class="net">',
        '        <geom type="box" group="0" density="0" material="net" friction="0.5 0.005 0.0001" solref="0.01 1.5"/>',
        "      </default>",
        "    </default>",
        "  </default>",
        "  <asset>",
        '    <texture name="carpet" type="2d" builtin="flat" rgb1="0.16 0.5 0.2" width="64" height="64"/>',
        '    <material name="carpet" texture="carpet" rgba="0.16 0.5 0.2 1" reflectance="0"/>',
        '    <material name="line" rgba="1 1 1 1"/>',
        '    <material name="goal_yellow" rgba="0.95 0.85 0.1 1"/>',
        '    <material name="goal_blue" rgba="0.1 0.3 0.9 1"/>',
        '    <material name="net" rgba="0.9 0.9 0.9 0.25"/>',
        '    <material name="ball" rgba="1 0.45 0 1"/>',
        "  </asset>",
        "  <worldbody>",
        "    <!-- The carpet: the field plus its margin; torsional and rolling friction are MuJoCo's defaults, unused",
        "         (the robot's contacts have condim 3, the ball's priority sets its own). -->",
        f'    <geom name="carpet" type="plane" size="{_v(*p.carpet_half_size, 0.05)}" material="carpet" '
        f'friction="{_v(p.carpet_friction, 0.005, 0.0001)}"/>',
        *lines_xml,
        *_goal("opponent_goal", GOALS["opponent_goal"], p, "goal_yellow"),
        *_goal("own_goal", GOALS["own_goal"], p, "goal_blue"),
        *ball_comment,
        f'    <body name="ball" pos="{_v(0.3, 0, p.ball_radius)}">',
        # Damping on a free joint acts on all six dofs; the ball has no other joint to carry it.
        f'      <joint name="ball_root" type="free" damping="{_f(p.ball_damping)}"/>',
        f'      <geom name="ball" type="sphere" size="{_f(p.ball_radius)}" mass="{_f(p.ball_mass)}" material="ball" '
        f'condim="6" friction="{friction}" priority="1"/>',
        "    </body>",
        "  </worldbody>",
        "</mujoco>",
        "",
    ]
    return "\n".join(out)


def default_field_path() -> Path:
    from tasks.assets import models_dir

    return models_dir() / "field" / "field.xml"


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m tasks.field",
                    description="Write models/field/field.xml from the default FieldParams.")
    parser.add_argument("--out", type=Path, default=None, help="output path (default: models/field/field.xml)")
    args = parser.parse_args(argv)
    path = args.out or default_field_path()
    atomic.write_text(path, field_xml())
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_script(main))
