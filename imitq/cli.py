"""The `imitq` command: argument parsing and the subcommands, each importing what it needs lazily.

    imitq teach      record successful teacher episodes into a Minari dataset
    imitq train      one learning run (setup i-iv) into a run folder
    imitq evaluate   success rate and mean duration of a policy file or the hand-coded behaviour
    imitq figures    Fig. 2 / Fig. 3 style figures and a report from run folders
    imitq reproduce  the paper's experiments (Fig. 2 and Fig. 3) over several seeds, in a process pool or on Ray
    imitq view       open a rerun recording
    imitq hardware   the robot tools (tasks.hardware.cli)

The learner's options are generated from `imitq.config.AgentConfig` (`imitq.flags`); the world (`tasks`) is wired in
`imitq.cli_world`, the teacher recording is `imitq.teaching`, the run grid `imitq.reproduce`.
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import sys
from pathlib import Path
from typing import Any

from imitq.backends import BACKENDS
from imitq.callbacks import ALL_EPISODES, DRAW_EVERY, EPISODE_FILTERS, Callback
from imitq.cli_world import (
    SCORING_TASK,
    TASK_NAMES,
    TRAINING_TASK,
    soccer_state_spec,  # noqa: F401  (re-exported: imports tasks only when called)
)
from imitq.config import (
    MAX_SUCCESS_WINDOW,
    MEMORY_SIZE,
    ROBOT_SUCCESS_WINDOW,
    SCORING_POSITIONS,
    SUCCESS_WINDOW,
    TRIALS,
    AgentConfig,
    setup_config,
)
from imitq.flags import Parser, add_config_flags, config_overrides, flag_name, option_type
from imitq.presets import DEFAULT_PRESET, PRESETS
from imitq.reproduce import FIG3_GAMMAS, GRID, QUICK, SETUP_ORDER
from imitq.words import count, listed
from robosapien_io.args import ENV_SEED, INTERRUPTED, SEED_MAX, int_at_least

DEFAULT_LOGS = Path("logs")
REPRODUCE_OUT = {False: DEFAULT_LOGS / "reproduce", True: DEFAULT_LOGS / "reproduce-quick"}  # by --quick
TEACHER_EPISODES = MEMORY_SIZE  # the paper's teacher: as many episodes as the memory holds (teach, reproduce)
TEACHER_SETUPS = tuple(s for s in SETUP_ORDER if setup_config(s).needs_teacher)  # those that learn from a teacher
_TEACHER_SETUPS_TEXT = f"setup{'s' if len(TEACHER_SETUPS) > 1 else ''} {listed(TEACHER_SETUPS)}"  # "setups ii and iv"


def _window(text: str) -> int:
    """`--window`: a whole number in [1, MAX_SUCCESS_WINDOW]."""
    value = int_at_least(1)(text)
    if value > MAX_SUCCESS_WINDOW:
        raise argparse.ArgumentTypeError(f"expected a whole number <= {MAX_SUCCESS_WINDOW}, got {text!r}")
    return value


_window.__name__ = f"whole number in [1, {MAX_SUCCESS_WINDOW}]"  # argparse names the type in some messages


def _given(what: str):
    """An argparse `type=` for a path, URL or name: any text but an empty or blank one, which would name the current
    folder, a default, or nothing at all (`--out ''` wrote into the default folder, `--robot ''` ran the simulation)."""

    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return text

    parse.__name__ = what  # argparse names the type in some messages
    return parse


FOLDER, FILE = _given("a folder"), _given("a file")


class CliError(Exception):
    """A bad argument or input file: printed as `imitq: error: ...`, exit status 2."""


def _world(name: str, *args: Any) -> Any:
    """A part of the world from `imitq.cli_world`, its WorldError as a CliError."""
    from imitq import cli_world as world

    try:
        return getattr(world, name)(*args)
    except world.WorldError as exc:
        raise CliError(str(exc)) from exc


def _sim_ids() -> tuple[str, str]:
    return _world("sim_ids")


def _robot_env(args: argparse.Namespace, task: str) -> Any:
    return _world("robot_env", args.robot, task, args.perception, args.tracker, args.odometry)


def _sim_options(args: argparse.Namespace) -> dict[str, Any]:
    """`--perception` / `--variation` for the simulated envs ({} on the robot, where the world is real)."""
    if getattr(args, "robot", None):
        if args.variation is not None:
            raise CliError("--variation changes the simulated physics; it has no meaning with --robot")
        if args.start_pose is not None:
            raise CliError("--start-pose is the simulation's: the robot's training situations start unknown, and a "
                           "ready phase finds the pose (tasks/hardware/README.md)")
        if args.gait is not None:
            raise CliError("--gait sets the simulated robot's gait; the real robot walks its own")
        return {}
    if getattr(args, "tracker", None) is not None:
        raise CliError("--tracker measures a real robot: it needs --robot URL")
    return _world("sim_env_options", args.perception, args.variation, args.start_pose, args.gait, args.odometry)


def _note_world(args: argparse.Namespace) -> None:
    """A note (not an error) on world options that run but are likely not what was meant: a simulated robot walking a
    fitted `--gait` while its world model predicts the model's own primitives (no `--odometry`), which leaves the
    belief behind each action (tasks/hardware/README.md, "Calibration": 121.3 against 110.2 s a goal)."""
    if getattr(args, "gait", None) is None or getattr(args, "odometry", None) is not None or getattr(args, "robot", None):
        return
    if _world("keeps_world_model", _sim_options(args)):
        print("imitq: note: --gait without --odometry: the world model predicts the model's own primitives, not this "
              "gait's; give it the calibration the gait was fitted to (--odometry calib.json)", file=sys.stderr)


def _note_teacher_conditions(teacher_data: str | None, robot: str | None, env_kwargs: dict[str, Any]) -> None:
    """One line on stderr where the teacher played in other conditions than this run's (another perception or
    physics, or the robot against the simulation): imitating it may be meant (a simulated teacher for a camera
    learner), so it is a note, not an error; the teacher's episodes are replayed as recorded."""
    from imitq.dataset import TeacherDataError, teacher_conditions

    if not teacher_data:
        return
    try:
        taught = teacher_conditions(teacher_data)
    except TeacherDataError:
        return  # the run itself reports a missing or damaged dataset
    here = {"robot": robot or None, "env_kwargs": env_kwargs}
    if taught is None or taught == here:
        return

    def where(c: dict[str, Any]) -> str:
        return f"the robot at {c['robot']}" if c["robot"] else f"the simulation with {c['env_kwargs'] or 'its defaults'}"

    print(f"imitq: note: the teacher in {teacher_data} played in {where(taught)}; this run plays in {where(here)}",
          file=sys.stderr)


def _note_partial_teacher(teacher_data: str | None) -> None:
    """One line on stderr where the teacher dataset is what an interrupted `teach` kept (fewer episodes than it was
    asked for): the run learns from the episodes it holds, which may not be meant."""
    if not teacher_data:
        return
    info = _kept_teaching(Path(teacher_data))
    if info is not None:
        print(f"imitq: note: the teacher in {teacher_data} holds {info['n_episodes']} of the {info['wanted']} episodes "
              f"its teach was asked for (it was interrupted); `imitq teach --out {teacher_data} --resume` records the "
              "rest", file=sys.stderr)


def _env(args: argparse.Namespace, task: str) -> Any:
    """The `task` (one of TASK_NAMES) env of a command line: the robot's, or the simulation's (a gymnasium
    id, made under `--perception` / `--variation`)."""
    opts = _sim_options(args)  # first: with --robot it refuses the simulation's options
    if args.robot:
        return _robot_env(args, task)
    train_id, scoring_id = _sim_ids()
    env_id = scoring_id if task == SCORING_TASK else train_id
    if not opts:
        return env_id
    from imitq.envs import adapt

    return adapt(env_id, **opts)


def _sim_envs(args: argparse.Namespace) -> tuple[Any, Any]:
    """The training and scoring envs of a command line."""
    return _env(args, TRAINING_TASK), _env(args, SCORING_TASK)


def _close(*envs: Any) -> None:
    """Close the env objects a command made (the robot: STOP, then release the link); ids need nothing."""
    for env in envs:
        if not isinstance(env, str):
            env.close()


class _Shown:
    """Text made when it is shown: argparse formats a help string's `%(name)s` from the flag's attributes only when
    the help is printed, so a help text can name what the world declares without building the parser importing it."""

    def __init__(self, make: Any) -> None:
        self.make = make

    def __str__(self) -> str:
        return self.make()


def _world_help(action: argparse.Action, **names: str) -> None:
    """Set `action`'s attributes `names` ({attribute: a cli_world function giving names, the default first}) to the
    world's names and `<attribute>_default` to the default, for its help text's %(...)s."""
    for attr, what in names.items():
        setattr(action, attr, _Shown(lambda what=what: " or ".join(_world(what))))
        setattr(action, f"{attr}_default", _Shown(lambda what=what: _world(what)[0]))


def _add_world(p: argparse.ArgumentParser, *, robot: bool = True) -> None:
    """What the robot senses and the physics it meets (in the simulation), or the robot to run on."""
    g = p.add_argument_group("world")
    _world_help(g.add_argument("--perception", metavar="MODE", type=_given("a perception mode"),
                               help="simulation: %(modes)s (default %(modes_default)s; camera: the head camera and a "
                                    "world model); with --robot: camera:DEVICE?calib=FILE"),
                modes="perception_modes")
    g.add_argument("--variation", metavar="NAME|FILE", type=_given("a preset name or a file"),
                   help="a reality-gap preset of tasks.variation.PRESETS or a JSON file of Variation fields")
    g.add_argument("--gait", metavar="FILE", type=FILE,
                   help="simulation: the gait, a JSON file of tasks.gait.GaitParams fields (python -m tasks.sim2real's "
                        "fit to a robot's calibration; default the model's own)")
    g.add_argument("--odometry", metavar="FILE", type=FILE,
                   help="a robot's primitive calibration (imitq hardware calibrate --out FILE) as the world model's "
                        "motion model: with --robot and a head camera, or in the simulation with --perception camera "
                        "(beside --gait, the gait fitted to the same file); default the model's own table")
    _world_help(g.add_argument("--start-pose", metavar="WHAT",
                               help="simulation: %(poses)s (default %(poses_default)s: the world model is told the "
                                    "start; unknown: a ready phase turns the robot until it is localised, which needs "
                                    "camera perception or a noise variation)"),
                poses="start_poses")
    if robot:
        g.add_argument("--robot", metavar="URL", type=_given("a robot URL"),
                       help="run on the robot (serial://, socket://, lirc-dev://, lirc://, dry:; "
                            "tasks.hardware.make_robot_env)")
        g.add_argument("--tracker", metavar="SPEC", type=_given("a tracker spec"),
                       help="with --robot: an overhead tracker, overhead:SOURCE?calib=FILE")


def _hand_coded() -> Any:
    return _world("hand_coded")


def _recorder(args: argparse.Namespace, run_dir: Path, *, resumable: bool) -> list[Any]:
    target = getattr(args, "rerun", None)
    if not target:
        return []
    try:
        from imitq.recording import make_recorder
    except ImportError as exc:
        raise CliError(f"--rerun needs imitq.recording, which is not available ({exc})") from exc
    world = _world("world_logger")
    try:
        return [make_recorder(target, run_dir=run_dir, every=args.rerun_every or RERUN_EVERY,
                              episodes=args.rerun_episodes or RERUN_EPISODES, world_logger=world, resumable=resumable)]
    except ValueError as exc:
        raise CliError(str(exc)) from exc


# --rerun-every / --rerun-episodes where --rerun is given without them. The flags themselves default to None, so that
# one given without --rerun, which would be ignored, is refused (_check_flags).
RERUN_EVERY, RERUN_EPISODES = DRAW_EVERY, ALL_EPISODES


def _add_rerun(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rerun", metavar="PATH|spawn|serve", type=_given("a .rrd path, spawn or serve"),
                   help="record episodes to rerun (.rrd file, viewer, server)")
    p.add_argument("--rerun-every", type=int_at_least(1), metavar="N",
                   help=f"with --rerun: draw every N-th episode of each kind in full (default {RERUN_EVERY})")
    p.add_argument("--rerun-episodes", choices=EPISODE_FILTERS,
                   help=f"with --rerun: which kinds of episode to draw (default {RERUN_EPISODES}; evaluate's episodes "
                        "are scoring ones)")


def _check_flags(args: argparse.Namespace) -> None:
    """CliError for a flag given where nothing reads it: it would be ignored without a word, so a run would go on
    unlike the one asked for (`--rerun-every 2` without `--rerun` records nothing)."""
    rerun_only = {"--rerun-every": ("rerun_every", "sets how often the --rerun recording draws an episode in full"),
                  "--rerun-episodes": ("rerun_episodes", "sets which episodes the --rerun recording draws")}
    if args.command == "evaluate":  # evaluate writes nothing but its recordings
        rerun_only["--out"] = ("out", "is the folder of evaluate's --rerun recordings")
    if not getattr(args, "rerun", None):
        for flag, (dest, what) in rerun_only.items():
            if getattr(args, dest, None) is not None:
                raise CliError(f"{flag} {what}: it needs --rerun PATH|spawn|serve")
    elif args.command == "evaluate" and args.out is not None and (
            args.rerun in ("spawn", "serve") or Path(args.rerun).expanduser().is_absolute()):
        raise CliError(f"--out is the folder of evaluate's relative --rerun paths, and --rerun {args.rerun} names no "
                       "file in it; leave --out out")
    # teach draws training episodes only, evaluate scoring ones (whichever --task): the other filter would draw none,
    # and leave the recording's episode views empty.
    only = {"teach": "training", "evaluate": "scoring"}.get(args.command)
    if only and getattr(args, "rerun", None) and args.rerun_episodes not in (None, ALL_EPISODES, only):
        raise CliError(f"--rerun-episodes {args.rerun_episodes} would draw no episode: imitq {args.command}'s are all "
                       f"{only} ones to the recording; leave it out")
    if args.command == "train" and args.teacher_data and not (agent := agent_from_args(args)).needs_teacher:
        raise CliError(f"--teacher-data: setup {agent.setup} learns from no teacher ({_TEACHER_SETUPS_TEXT} do); "
                       "leave it out")
    if args.command != "reproduce":
        return
    from imitq.reproduce import FIG2_GAMMA, extra_gammas

    grid = reproduce_grid(args)
    if not extra_gammas(grid["setups"], grid["gammas"]):
        for flag, value in (("--gamma-seeds", args.gamma_seeds), ("--gamma-trials", args.gamma_trials)):
            if value is not None:
                raise CliError(f"{flag} sizes the setup iv runs at --gammas other than Fig. 2's {FIG2_GAMMA:g}, and "
                               f"this grid has none; give --gammas, or leave {flag} out")
    if args.teacher_data and args.teacher_episodes is not None:
        raise CliError("--teacher-episodes sizes the teacher the grid records: with --teacher-data it records none")
    # Setups ii and iv learn from the teacher, and every extra gamma is a setup iv run: a grid of i and iii alone
    # neither records nor reads one, so these flags would be ignored without a word.
    learns = (any(setup_config(s).needs_teacher for s in grid["setups"])
              or bool(extra_gammas(grid["setups"], grid["gammas"])))
    for flag, value in (("--teacher-data", args.teacher_data), ("--teacher-episodes", args.teacher_episodes)):
        if value is not None and not learns:
            raise CliError(f"{flag}: no run of this grid learns from a teacher ({_TEACHER_SETUPS_TEXT} do); leave it "
                           "out")
    if args.backend == "ray" and args.jobs is not None:
        raise CliError("--jobs is the local pool's number of processes: --backend ray runs each run as a task of "
                       "one CPU, as many at once as the cluster has CPUs")


def _duration_text(seconds: float | None, label: str) -> str:
    """`label` and the mean duration, or that there was no success to average (the mean is NaN or None then)."""
    return f"{label} {seconds:.1f} s" if seconds is not None and math.isfinite(seconds) else "no successful episode"


# -- teach ------------------------------------------------------------------------------------------------------------
def _kept_teaching(out: Path) -> dict[str, Any] | None:
    """What `teach` recorded beside a dataset at `out` that an interrupted teach kept (fewer episodes than it was asked
    for), else None."""
    from imitq.dataset import TeacherDataError, has_teacher_dataset, teacher_info

    if not has_teacher_dataset(out):
        return None
    try:
        info = teacher_info(out)
    except TeacherDataError:
        return None  # not a dataset teach can go on from; a resume says why, a new teach replaces it
    kept, wanted = info.get("n_episodes"), info.get("wanted")
    return info if isinstance(kept, int) and isinstance(wanted, int) and kept < wanted else None


def _teaching_so_far(out: Path, conditions: dict[str, Any]) -> Any:
    """`teach --resume`: the recording kept in `out` (its episodes and attempts), checked to be one of the same
    teacher, seed and world, on a robot or not (a robot is known by its URL only, which a replug may change); an empty
    one where `out` holds no dataset yet."""
    from imitq.dataset import TeacherDataError, has_teacher_dataset, load_teacher_episodes, teacher_info
    from imitq.teaching import Teaching

    if not has_teacher_dataset(out):
        return Teaching()
    try:
        info = teacher_info(out)
        episodes = load_teacher_episodes(out)
    except TeacherDataError as exc:
        raise CliError(f"--resume: {exc}") from exc
    if not isinstance(info.get("attempts"), int):
        raise CliError(f"--resume: {out} does not record its attempts (a dataset written elsewhere or by an earlier "
                       "version): record into a new --out")
    differ = [f"{k} ({info.get(k)!r} in the dataset, {v!r} asked)" for k, v in conditions.items()
              if k != "robot" and info.get(k) != v]
    if bool(info.get("robot")) != bool(conditions["robot"]):
        differ.append("robot (" + ("a robot in the dataset, the simulation asked" if info.get("robot")
                                   else "the simulation in the dataset, a robot asked") + ")")
    if differ:
        raise CliError(f"--resume: {out} was recorded with another {'; '.join(differ)}")
    return Teaching(episodes, info["attempts"])


def _check_rerun_outside(args: argparse.Namespace, run_dir: Path, out: Path) -> None:
    """CliError where teach's --rerun file (resolved as the recorder resolves it, under `run_dir`) lies inside the
    dataset folder `out`, which the save replaces whole and refuses to replace once it holds more than a dataset."""
    if not getattr(args, "rerun", None):
        return
    try:
        from imitq.recording import target_path
    except ImportError:
        return  # the recorder says that --rerun is not available
    path = target_path(args.rerun, run_dir)
    if path is not None and path.resolve().is_relative_to(out.resolve()):
        raise CliError(f"--rerun {args.rerun}: the recording would be written inside --out {out}, which holds the "
                       "teacher dataset alone; give a path beside it (e.g. --rerun teach.rrd)")


def _aside(out: Path) -> Path:
    """A new folder beside `out` (`out`.kept, .kept2, ...) for recorded episodes that `out` can no longer take."""
    k = 1
    while (aside := out.with_name(f"{out.name}.kept{'' if k == 1 else k}")).exists():
        k += 1
    return aside


def cmd_teach(args: argparse.Namespace) -> int:
    from imitq.dataset import TeacherDataError, check_replaceable, save_teacher_dataset, update_teacher_info
    from imitq.teaching import Teaching, TeachingError, record_teacher_episodes

    out = Path(args.out)
    try:  # before any episode: a robot's teaching run is not to be lost to a bad --out
        check_replaceable(out)
    except TeacherDataError as exc:
        raise CliError(f"--out: {exc}") from exc
    env_kwargs = _sim_options(args)
    conditions = {"teacher": args.teacher, "seed": args.seed, "robot": args.robot, "env_kwargs": env_kwargs}
    partial = _kept_teaching(out)  # an interrupted teach's dataset: hours of teaching, to be finished
    if not args.resume and partial is not None:  # one flag away
        raise CliError(f"--out: {out} holds {partial['n_episodes']} of {partial['wanted']} teacher episodes kept "
                       "from an interrupted teach: --resume goes on from them (to record anew, delete it or choose "
                       "another --out)")
    # A teaching run is a recording of its own, apart from earlier ones in the folder (a resumed one too), written
    # beside the dataset: inside it, the recording would make the folder more than a dataset, which the save refuses.
    rerun_dir = out.parent
    _check_rerun_outside(args, rerun_dir, out)
    so_far = _teaching_so_far(out, conditions) if args.resume else Teaching()
    kept = len(so_far.episodes)
    if partial is not None and args.episodes < kept:
        raise CliError(f"--episodes {args.episodes}: {out} holds {kept} teacher episodes already, kept from an "
                       f"interrupted teach of {partial['wanted']}; give --episodes {kept} to finish it with them, or "
                       "more to record the rest")
    train_env = _env(args, TRAINING_TASK)  # before the keyboard teacher takes the terminal: a bad --robot leaves it as it was
    env_ids = (None, None) if args.robot else _sim_ids()

    def save_to(path: Path) -> None:
        eps = so_far.episodes
        save_teacher_dataset(path, eps, description=count(len(eps), f"successful {args.teacher} teacher episode"),
                             info={**conditions, "attempts": so_far.attempts, "wanted": args.episodes},
                             env_id=env_ids[0], eval_env_id=env_ids[1], env_kwargs=env_kwargs)

    def save() -> None:
        try:
            save_to(out)
        except TeacherDataError as exc:  # --out changed under the recording: the episodes go to a folder of their own
            save_to(aside := _aside(out))
            raise CliError(f"--out: {exc}; kept the {count(len(so_far.episodes), 'teacher episode')} recorded in "
                           f"{aside} instead (teach --out {aside} --resume goes on from them)") from exc

    teacher, started = None, []
    try:
        teacher = _world("keyboard_teacher") if args.teacher == "keyboard" else _hand_coded()
        callbacks = _recorder(args, rerun_dir, resumable=False)
        for cb in callbacks:
            cb.on_run_start({"command": "teach", "episodes": args.episodes}, out.parent)
            started.append(cb)
        record_teacher_episodes(teacher, train_env, args.episodes, args.seed, progress=not args.quiet,
                                callbacks=callbacks, so_far=so_far)
    except BaseException as exc:
        # Whatever ended it (Ctrl-C, a lost link, the operator's quit, too few successes), the episodes recorded are
        # kept: on a robot they are hours of teaching. --resume goes on from them.
        if len(so_far.episodes) > kept:
            save()
            print(f"imitq: kept {count(len(so_far.episodes), 'teacher episode')} of {args.episodes} in {out}; "
                  "the same command with --resume records the rest", file=sys.stderr)
        if isinstance(exc, TeachingError):
            raise CliError(str(exc)) from exc
        raise
    finally:
        for cb in started:
            cb.on_run_end()
        _close(train_env)
        if teacher is not None and args.teacher == "keyboard":
            teacher.close()  # the terminal back in its normal mode, whatever ended the teaching
    eps = so_far.episodes
    if args.resume and len(eps) == kept:
        if partial is not None:  # finished at the count asked: no longer an interrupted teach's
            update_teacher_info(out, wanted=args.episodes)
            print(f"{out} holds {count(kept, 'teacher episode')}, the {args.episodes} asked; none recorded, the dataset "
                  "is complete")
            return 0
        print(f"{out} holds {count(kept, 'teacher episode')} already; none recorded")
        return 0
    save()
    mean_len = sum(len(e) for e in eps) / len(eps)
    print(f"wrote {count(len(eps), 'teacher episode')} (mean {mean_len:.1f} actions) to {out}")
    return 0


# -- train ------------------------------------------------------------------------------------------------------------
def agent_from_args(args: argparse.Namespace, setup: str | None = None) -> AgentConfig:
    """The AgentConfig of a `train` command line: the preset's, then every learner flag given (CliError if bad)."""
    from imitq.presets import agent_config

    over = config_overrides(args)
    setup = setup or over.pop("setup", None)
    if setup is None:
        raise CliError(f"train needs --setup (one of {', '.join(SETUP_ORDER)})")
    over.pop("setup", None)
    try:
        agent = agent_config(setup, args.preset, over)
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    _check_resolutions(over, agent)
    return agent


def _check_resolutions(over: dict[str, Any], agent: AgentConfig) -> None:
    """CliError for a resolution flag of a subset size that no generic feature has: it would change nothing in the
    run but its config.json, whose --resume would then refuse the same command without it."""
    from imitq.features import MAX_SUBSET_SIZE, resolution_field

    sizes = agent.features.subset_sizes
    for n in range(1, MAX_SUBSET_SIZE + 1):
        path = f"features.{resolution_field(n)}"
        if path in over and n not in sizes:
            raise CliError(f"{flag_name(path)} sets the generic features on {count(n, 'variable')}, and --subset-sizes "
                           f"{','.join(map(str, sizes))} makes none; add {n} to --subset-sizes, or leave "
                           f"{flag_name(path)} out")


def _resumed_window(out: Path) -> int | None:
    """The success window a run folder was started with, for a `--resume` that does not give `--window` (whose
    default depends on `--robot`); None where the folder holds no readable config (the resume reports that itself)."""
    from imitq.experiment import read_config

    try:
        return read_config(out / "config.json").window
    except ValueError:
        return None


# What to change on the command line where a resume is refused because the folder's run plays elsewhere, by the
# folder's `robot` value.
_RESUME_WHERE = {True: "this run is on a robot; give --robot URL again",
                 False: "this run is in the simulation; leave out --robot"}


def cmd_train(args: argparse.Namespace) -> int:
    from imitq.dataset import TeacherDataError
    from imitq.experiment import ExperimentConfig, ResumeRefused, RunExists, check_run_folder, run_experiment

    agent = agent_from_args(args)
    if agent.needs_teacher and not args.teacher_data:
        raise CliError(f"setup {agent.setup} needs --teacher-data DIR (create it with `imitq teach --out DIR`)")
    out = Path(args.out) if args.out else DEFAULT_LOGS / f"setup-{agent.setup}_seed{args.seed}"
    if args.window is None:  # a resumed run keeps its own; a new one takes the paper's for where it runs
        args.window = ((_resumed_window(out) if args.resume else None)
                       or (ROBOT_SUCCESS_WINDOW if args.robot else SUCCESS_WINDOW))
    try:
        cfg = ExperimentConfig(agent=agent, trials=args.trials, seed=args.seed, window=args.window,
                               teacher_data=str(Path(args.teacher_data).resolve()) if args.teacher_data else None,
                               env_kwargs=_sim_options(args), robot=bool(args.robot))
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    spec = _world("soccer_state_spec")
    teacher = None
    if agent.needs_teacher:
        from imitq.dataset import load_teacher_episodes

        try:  # read here, before a --rerun recording or the run folder is made: a failed start writes nothing
            teacher = load_teacher_episodes(args.teacher_data, state_dim=spec.dim, n_actions=len(_world("action_names")))
        except TeacherDataError as exc:
            raise CliError(f"--teacher-data: {exc}") from exc
        _note_teacher_conditions(args.teacher_data, args.robot, cfg.env_kwargs)
        _note_partial_teacher(args.teacher_data)
    try:  # before the recorder writes its file into the folder
        check_run_folder(out)
    except FileExistsError as exc:
        raise CliError(str(exc)) from exc
    envs: dict[str, Any] = {}
    callbacks = _recorder(args, out, resumable=True)  # a resumed run continues its recording
    if args.robot:
        train_env, test_env = _sim_envs(args)
        envs = {"train_env": train_env, "test_env": test_env}
        callbacks.append(_world("trial_progress"))
    try:
        summary = run_experiment(cfg, out, spec, teacher=teacher, callbacks=callbacks, resume=args.resume,
                                 progress=not args.quiet, **envs)
    except RunExists as exc:  # the library's words name its resume=True
        raise CliError(f"{exc.run_dir} already holds a run; pass --resume or choose another --out") from exc
    except ResumeRefused as exc:
        where = exc.differences.get("robot")
        raise CliError(f"{exc}: {_RESUME_WHERE[where[0]]}" if where else str(exc)) from exc
    except (TeacherDataError, FileExistsError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    finally:
        _close(*envs.values())
    print(f"{out}: success rate {summary['final_success_rate']:.2f} over the last {count(args.window, 'scoring episode')}, "
          f"{_duration_text(summary['mean_success_duration_s'], 'mean successful duration')}")
    return 0


# -- evaluate ---------------------------------------------------------------------------------------------------------
class _EpisodeLines(Callback):
    """One stderr line per finished evaluation episode: an evaluation cut short (Ctrl-C on the robot, a lost link)
    has still said how its episodes went."""

    def __init__(self, episodes: int) -> None:
        self.episodes = episodes

    def on_episode_end(self, trial: int, kind: str, episode_index: int, outcome: str, episode_return: float,
                       n_actions: int, duration_s: float, success_rate: float) -> None:
        print(f"episode {episode_index + 1}/{self.episodes}: {outcome} after {duration_s:.1f} s "
              f"({count(n_actions, 'action')})", file=sys.stderr, flush=True)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from imitq.experiment import evaluate_policy
    from imitq.policy import PolicyFileError, load_policy

    if args.policy == "handcoded":
        pol = _hand_coded()
        choose, reset = pol, pol.reset
    else:
        try:
            pol = load_policy(args.policy)
        except PolicyFileError as exc:
            hint = "" if Path(args.policy).exists() else " (--policy takes a policy file, a run folder or 'handcoded')"
            raise CliError(f"{exc}{hint}") from exc
        world = _world("soccer_state_spec")
        if pol.q.spec.names != world.names:
            raise CliError(f"--policy {args.policy}: trained on a state of {pol.q.spec.dim} variables "
                           f"({', '.join(pol.q.spec.names[:3])}, ...), the soccer world's has {world.dim} "
                           f"({', '.join(world.names[:3])}, ...)")
        actions = _world("action_names")
        if pol.q.action_map.names != actions:  # an action the world has not would fail mid-episode
            raise CliError(f"--policy {args.policy}: its actions are {', '.join(pol.q.action_map.names)}, the soccer "
                           f"world's {', '.join(actions)}")
        choose, reset = pol.act, None
    task = args.task
    env = _env(args, task)
    out_dir = Path(args.out) if args.out else Path(".")
    callbacks = _recorder(args, out_dir, resumable=False)  # evaluations into one folder are separate recordings
    if not args.quiet:
        callbacks.append(_EpisodeLines(args.episodes))
    for cb in callbacks:
        cb.on_run_start({"command": "evaluate", "policy": args.policy}, out_dir)
    try:
        res = evaluate_policy(env, choose, args.episodes, positions=SCORING_POSITIONS if task == SCORING_TASK else 0,
                              seed=args.seed, reset=reset, callbacks=callbacks)
    finally:
        for cb in callbacks:
            cb.on_run_end()
        _close(env)
    res["policy"], res["task"] = args.policy, task
    if args.json:
        from imitq.experiment import strict_json

        # The top-level floats are the means, NaN over no episode; the episodes' own numbers are always finite.
        print(strict_json(res, indent=2))
    else:
        print(f"{args.policy} on {task}: success rate {res['success_rate']:.2f} ({count(args.episodes, 'episode')}), "
              f"{_duration_text(res['mean_duration_s'], 'mean duration of successful episodes')}")
    return 0


# -- figures / reproduce ----------------------------------------------------------------------------------------------
def cmd_figures(args: argparse.Namespace) -> int:
    from imitq.figures import FigureError, make_figures

    try:
        paths = make_figures([Path(p) for p in args.run_dirs], Path(args.out))
    except FigureError as exc:
        raise CliError(str(exc)) from exc
    for p in paths:
        print(p)
    return 0


def reproduce_grid(args: argparse.Namespace) -> dict[str, Any]:
    """The `imitq.reproduce.grid_jobs` keywords of a `reproduce` command line (`--quick` sets the small grid)."""
    base = dict(QUICK if args.quick else GRID)
    given = {"setups": args.setups, "gammas": args.gammas, "seeds": args.seeds, "trials": args.trials}
    grid = {**base, **{k: v for k, v in given.items() if v is not None}}
    grid.update(first_seed=args.first_seed, gamma_seeds=args.gamma_seeds, gamma_trials=args.gamma_trials,
                preset=args.preset, overrides=config_overrides(args))
    grid["setups"], grid["gammas"] = tuple(grid["setups"]), tuple(grid["gammas"])
    return grid


def cmd_reproduce(args: argparse.Namespace) -> int:
    from imitq.backends import BackendError, make_backend
    from imitq.dataset import TeacherDataError
    from imitq.presets import agent_config
    from imitq.reproduce import reproduce
    from imitq.teaching import TeachingError

    grid = reproduce_grid(args)
    grid["env_kwargs"] = _sim_options(args)
    try:
        backend = make_backend(args.backend, args.address)
    except BackendError as exc:
        raise CliError(str(exc)) from exc
    try:  # a bad combination fails here, before any run starts or any folder is made
        agents = [agent_config(setup, grid["preset"], grid["overrides"]) for setup in grid["setups"]]
    except (TypeError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    for agent in agents:
        _check_resolutions(grid["overrides"], agent)
    for gamma in grid["gammas"]:  # Fig. 3's extra discounts, each a setup iv run
        try:
            agent_config("iv", grid["preset"], {**grid["overrides"], "gamma": gamma})
        except (TypeError, ValueError) as exc:
            raise CliError(f"--gammas {gamma:g}: {exc}") from exc
    # The runs' seeds, checked before any folder is made: first_seed .. first_seed + seeds - 1.
    first, seeds, gamma_seeds = grid["first_seed"], grid["seeds"], grid["gamma_seeds"]
    last = first + max(seeds, gamma_seeds or 0) - 1
    if last > SEED_MAX:
        counts = f"--seeds {seeds}" + ("" if gamma_seeds is None else f" and --gamma-seeds {gamma_seeds}")
        raise CliError(f"--first-seed {first} with {counts} reaches seed {last}; the last may be at most {SEED_MAX}")
    out = Path(args.out) if args.out else REPRODUCE_OUT[args.quick]
    _note_teacher_conditions(args.teacher_data, None, grid["env_kwargs"])
    _note_partial_teacher(args.teacher_data)
    try:
        jobs = None if args.backend == "ray" else args.jobs or os.cpu_count() or 1  # Ray places its tasks itself
        report = reproduce(out, jobs=jobs, teacher_data=args.teacher_data,
                           teacher_episodes=args.teacher_episodes or TEACHER_EPISODES, progress=not args.quiet,
                           backend=backend, **grid)
    except BackendError as exc:
        raise CliError(str(exc)) from exc
    except TeachingError as exc:  # the hand-coded teacher of OUT/teacher failed too often; the runs keep their folders
        raise CliError(f"recording {out / 'teacher'}: {exc}") from exc
    except TeacherDataError as exc:
        # the teacher given, or the one the grid recorded in OUT/teacher (whose message names its folder)
        raise CliError(f"--teacher-data: {exc}" if args.teacher_data else str(exc)) from exc
    except (FileExistsError, ValueError) as exc:  # a run folder that cannot be reused or resumed, named in the message
        raise CliError(str(exc)) from exc
    print(f"report: {report}")
    seen = [line for line in report.read_text().splitlines() if line.startswith("What Fig. 2 shows")]
    if seen:
        print(seen[0])
    return 0


# -- pass-throughs ----------------------------------------------------------------------------------------------------
def cmd_view(args: argparse.Namespace) -> int:
    try:
        from imitq.recording import view
    except ImportError as exc:
        raise CliError(f"imitq view needs imitq.recording ({exc})") from exc
    try:
        return int(view(args.path) or 0)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(str(exc)) from exc


def cmd_hardware(rest: list[str]) -> int:
    try:
        from tasks.hardware.cli import main as hw_main
    except ImportError as exc:
        raise CliError(f"imitq hardware needs tasks.hardware.cli ({exc})") from exc
    return int(hw_main(rest) or 0)


def _add_preset(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET,
                   help="named learner configuration (default paper: the paper's algorithm); flags override it")


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="imitq", description="Imitative Q-learning for RoboSapien soccer.")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser("teach", help="record successful teacher episodes into a Minari dataset")
    t.add_argument("--out", type=FOLDER, default=str(DEFAULT_LOGS / "teacher"), help="dataset folder (default %(default)s)")
    t.add_argument("--episodes", type=int_at_least(1), default=TEACHER_EPISODES,
                   help="successful episodes to keep (default %(default)s)")
    t.add_argument("--seed", type=ENV_SEED, default=0,
                   help="seed of the training situations' reset seeds (default %(default)s)")
    t.add_argument("--teacher", choices=("scripted", "keyboard"), default="scripted",
                   help="the hand-coded behaviour, or you at the keyboard (default %(default)s)")
    t.add_argument("--resume", action="store_true",
                   help="go on from the episodes an interrupted teach kept in --out (the same options)")
    _add_world(t)
    _add_rerun(t)
    t.set_defaults(func=cmd_teach)

    tr = sub.add_parser("train", help="one learning run")
    tr.add_argument("--trials", type=int_at_least(0), default=TRIALS,
                    help="trials, each a training then a scoring episode (default %(default)s)")
    tr.add_argument("--seed", type=ENV_SEED, default=0, help="the run's seed (default %(default)s)")
    tr.add_argument("--out", type=FOLDER, help="run folder (default logs/setup-<s>_seed<n>)")
    tr.add_argument("--teacher-data", metavar="DIR", type=FOLDER, help=f"teacher dataset (needed by {_TEACHER_SETUPS_TEXT})")
    tr.add_argument("--window", type=_window,
                    help=f"success-rate window in scoring episodes, at most {MAX_SUCCESS_WINDOW} (default "
                         f"{SUCCESS_WINDOW}; with --robot {ROBOT_SUCCESS_WINDOW}, the paper's on its robot)")
    tr.add_argument("--resume", action="store_true", help="continue from the last completed trial")
    _add_world(tr)
    _add_rerun(tr)
    _add_preset(tr)
    add_config_flags(tr, AgentConfig, required=("setup",))
    tr.set_defaults(func=cmd_train)

    ev = sub.add_parser("evaluate", help="evaluate a policy file or the hand-coded behaviour")
    ev.add_argument("--policy", required=True, type=_given("a policy file, a run folder or handcoded"),
                    help="policy.json / policy.npz / run folder, or 'handcoded'")
    ev.add_argument("--task", choices=TASK_NAMES, default=SCORING_TASK,
                    help=f"default %(default)s (its {SCORING_POSITIONS} ball positions in turn)")
    ev.add_argument("--episodes", type=int_at_least(1), default=SCORING_POSITIONS, help="default %(default)s")
    ev.add_argument("--seed", type=ENV_SEED, default=0, help="reset seed (default %(default)s)")
    ev.add_argument("--json", action="store_true", help="print the results, episode by episode, as JSON")
    ev.add_argument("--out", type=FOLDER, help="folder for recordings (with --rerun)")
    _add_world(ev)
    _add_rerun(ev)
    ev.set_defaults(func=cmd_evaluate)

    f = sub.add_parser("figures", help="figures and report from run folders")
    f.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", type=FOLDER)
    f.add_argument("--out", type=FOLDER, default=str(DEFAULT_LOGS / "figures"), help="output folder (default %(default)s)")
    f.set_defaults(func=cmd_figures)

    r = sub.add_parser("reproduce", help="the paper's Fig. 2 and Fig. 3 over several seeds")
    r.add_argument("--quick", action="store_true",
                   help=f"{'Fig. 2 only' if not QUICK['gammas'] else 'Fig. 2 and 3'}: {count(QUICK['seeds'], 'seed')} x "
                        f"{QUICK['trials']} trials per setup with a {QUICK['window']}-episode success window (a few "
                        "minutes)")
    r.add_argument("--jobs", type=int_at_least(1), default=None, help="local worker processes (default: cores)")
    r.add_argument("--backend", choices=BACKENDS, default="local",
                   help="where the runs execute: local worker processes, or one Ray task (1 CPU) per run")
    r.add_argument("--address", metavar="ADDR", type=_given("a cluster address"),
                   help="with --backend ray: the cluster's address (e.g. HEAD:6379, from `ray start --head`); "
                        "default: a local Ray instance")
    r.add_argument("--seeds", type=int_at_least(1), default=None, help=f"seeds per configuration (default {GRID['seeds']})")
    r.add_argument("--first-seed", type=ENV_SEED, default=0,
                   help="the first seed (default 0; the README's held-out results use 100)")
    r.add_argument("--trials", type=int_at_least(1), default=None, help=f"trials per run (default {GRID['trials']})")
    r.add_argument("--out", type=FOLDER,
                   help=f"output folder (default {REPRODUCE_OUT[False]}; with --quick {REPRODUCE_OUT[True]})")
    r.add_argument("--teacher-data", metavar="DIR", type=FOLDER, help="reuse a teacher dataset instead of recording one")
    r.add_argument("--teacher-episodes", type=int_at_least(1),
                   help=f"episodes of the teacher it records (default {TEACHER_EPISODES}; not with --teacher-data)")
    r.add_argument("--setups", nargs="+", choices=SETUP_ORDER, default=None,
                   help="Fig. 2's setups to run (default all); Fig. 3's setup iv runs at --gammas come besides "
                        "them unless --gammas is given empty")
    r.add_argument("--gammas", nargs="*", type=option_type(AgentConfig, "gamma"), default=None,
                   help=f"Fig. 3's discounts for setup iv (default {' '.join(f'{g:g}' for g in FIG3_GAMMAS)}; none: "
                        "Fig. 2's setups only)")
    r.add_argument("--gamma-seeds", type=int_at_least(1), default=None, help="seeds per extra gamma (default --seeds)")
    r.add_argument("--gamma-trials", type=int_at_least(1), default=None,
                   help="trials per extra-gamma run (default --trials)")
    _add_world(r, robot=False)
    _add_preset(r)
    add_config_flags(r, AgentConfig, exclude=("setup", "gamma"), title="learner options (the grid sets setup, gamma)")
    r.set_defaults(func=cmd_reproduce)

    v = sub.add_parser("view", help="open a rerun recording")
    v.add_argument("path", type=FILE)
    v.set_defaults(func=cmd_view)

    sub.add_parser("hardware", help="robot tools (tasks.hardware.cli); arguments pass through", add_help=False)
    return p


# How an interrupted command picks up where it stopped, by command and by whether it was given --resume; evaluate
# starts again from the beginning.
_RESUME_HINT = {("train", False): " (the run resumes with --resume)",
                ("train", True): " (the same command resumes the run)",
                ("teach", False): " (teach --resume goes on from the episodes kept)",
                ("teach", True): " (the same command goes on from the episodes kept)",
                ("reproduce", False): " (the same command again skips finished runs and resumes the others)"}


def _resume_hint(args: argparse.Namespace) -> str:
    return _RESUME_HINT.get((args.command, bool(getattr(args, "resume", False))), "")


# The file system's refusals of a write that passed the up-front checks; any other OSError is a bug, and shows as one.
_REFUSED_WRITES = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    # `hardware` hands its whole argument list on, options included, so argparse must not see it.
    lead = [a for a in argv if a in ("-q", "--quiet")]
    rest = [a for a in argv if a not in ("-q", "--quiet")]
    if rest and rest[0] == "hardware":
        try:
            return cmd_hardware(rest[1:])
        except CliError as exc:
            print(f"imitq: error: {exc}", file=sys.stderr)
            return 2
    parser = build_parser()
    args = parser.parse_args(lead + rest)
    try:
        _check_flags(args)
        _note_world(args)
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"imitq: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"imitq: interrupted{_resume_hint(args)}", file=sys.stderr)
        return INTERRUPTED
    except Exception as exc:
        # Robot errors (a lost device, lost perception, the operator's quit or e-stop) come from tasks.hardware, which
        # only a --robot or --teacher keyboard run has imported; the executor has already sent STOP.
        hardware = sys.modules.get("tasks.hardware.errors")
        if hardware is None or not isinstance(exc, hardware.HardwareError):
            if isinstance(exc, OSError) and exc.filename is not None and exc.errno in _REFUSED_WRITES:
                # A file or folder the system refused after the up-front checks (a disk that filled, went read-only
                # or failed): what was written is whole (the writes are atomic), the rest is not.
                print(f"imitq: error: {exc.filename}: {exc.strerror or exc}{_resume_hint(args)}", file=sys.stderr)
                return 1
            raise
        status = hardware.exit_status(exc)  # 2 bad input (a URL, a calibration file), 3 a fault, or the operator's
        kind = {hardware.EXIT_BAD_INPUT: "error", hardware.EXIT_OPERATOR: "stopped by the operator"}.get(status,
                                                                                                        "hardware error")
        print(f"imitq: {kind}: {exc}", file=sys.stderr)
        return status


if __name__ == "__main__":
    sys.exit(main())
