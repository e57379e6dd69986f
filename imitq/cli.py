"""The `imitq` command: the one place that wires the world (`tasks`) to the learner, lazily per subcommand.

    imitq teach      record successful teacher episodes into a Minari dataset
    imitq train      one learning run (setup i-iv) into a run folder
    imitq evaluate   success rate and mean duration of a policy file or the hand-coded behaviour
    imitq figures    Fig. 2 / Fig. 3 style figures and a report from run folders
    imitq reproduce  the paper's experiments (Fig. 2 and Fig. 3) over several seeds, in a process pool
    imitq view       open a rerun recording
    imitq hardware   the robot tools (tasks.hardware.cli)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

DEFAULT_LOGS = Path("logs")


class CliError(Exception):
    """A bad argument or input file: printed as `imitq: error: ...`, exit status 2."""


# -- the world, lazily ------------------------------------------------------------------------------------------------
def soccer_state_spec():
    """The imitq StateSpec of the soccer state (from tasks.state, plain data)."""
    from imitq.features import StateSpec
    from tasks import state as S  # noqa: N812

    return StateSpec(S.STATE_NAMES, S.STATE_LOW, S.STATE_HIGH, S.INDEX_GROUPS, S.MIRROR_PERM, S.MIRROR_SIGN,
                     S.MIRROR_HALF_INDEX)


def _sim_ids() -> tuple[str, str]:
    from imitq.experiment import SCORING_ID, TRAINING_ID

    return TRAINING_ID, SCORING_ID


def _robot_env(url: str, task: str):
    try:
        from tasks.hardware import make_robot_env
    except ImportError as exc:
        raise CliError(f"--robot needs tasks.hardware.make_robot_env, which is not available ({exc})") from exc
    return make_robot_env(url, task=task)


def _hand_coded():
    try:
        from tasks.behaviors import HandCodedPolicy
    except ImportError as exc:
        raise CliError(f"the hand-coded behaviour (tasks.behaviors.HandCodedPolicy) is not available ({exc})") from exc
    return HandCodedPolicy()


def _recorder(args: argparse.Namespace, run_dir: Path) -> list[Any]:
    target = getattr(args, "rerun", None)
    if not target:
        return []
    try:
        from imitq.recording import make_recorder
    except ImportError as exc:
        raise CliError(f"--rerun needs imitq.recording, which is not available ({exc})") from exc
    try:
        from tasks.rerun_world import WorldLogger
        world = WorldLogger()
    except ImportError as exc:
        raise CliError(f"--rerun needs tasks.rerun_world.WorldLogger, which is not available ({exc})") from exc
    try:
        return [make_recorder(target, run_dir=run_dir, every=args.rerun_every, episodes=args.rerun_episodes,
                              world_logger=world)]
    except ValueError as exc:
        raise CliError(str(exc)) from exc


def _add_rerun(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rerun", metavar="PATH|spawn|serve", help="record episodes to rerun (.rrd file, viewer, server)")
    p.add_argument("--rerun-every", type=_positive_int, default=10, metavar="N", help="draw every N-th episode")
    p.add_argument("--rerun-episodes", choices=("all", "scoring", "training"), default="all")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not v >= 0.0 or math.isinf(v):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {v}")
    return v


def _unit_float(lo_open: bool):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (0.0 < v <= 1.0 if lo_open else 0.0 <= v <= 1.0) or math.isnan(v):
            raise argparse.ArgumentTypeError(f"expected a number in {'(0, 1]' if lo_open else '[0, 1]'}, got {v}")
        return v
    return parse


def _resolution(text: str) -> tuple[int, int]:
    try:
        e2, e3 = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two integers E2,E3 (e.g. 6,4), got {text!r}") from None
    if e2 < 1 or e3 < 1:
        raise argparse.ArgumentTypeError(f"resolutions must be >= 1, got {text!r}")
    return e2, e3


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {v}")
    return v


def _zeta_exponent(text: str) -> float:
    v = _finite_float(text)
    if not (v == 0.0 or v > 1.0):
        raise argparse.ArgumentTypeError(f"expected 0 (off) or a number > 1, got {v}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {v}")
    return v


# -- teach ------------------------------------------------------------------------------------------------------------
def record_teacher_episodes(teacher, train_env, test_env, n: int, seed: int, scoring_first: int = 0,
                            max_attempts: int | None = None, progress: bool = True, callbacks=()) -> list:
    """Successful episodes of `teacher`: first the scoring positions 0..scoring_first-1, then training situations
    with reset seeds derive_seed(seed, k, 4) for k = 0, 1, ... until `n` successes (failures are discarded)."""
    from imitq.envs import adapt
    from imitq.experiment import derive_seed, run_episode

    train, test = adapt(train_env), adapt(test_env)
    max_attempts = max_attempts or 5 * n + 20
    episodes, attempts, k = [], 0, 0
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n, desc="teacher episodes", unit="ep", leave=False)
    plan = [("scoring", p) for p in range(min(scoring_first, n))]
    while len(episodes) < n:
        if attempts >= max_attempts:
            raise CliError(f"the teacher succeeded in only {len(episodes)} of {attempts} episodes; wanted {n}")
        if plan:
            kind, pos = plan.pop(0)
            env, rseed, options = test, derive_seed(seed, pos, 5), {"position": pos}
            meta = {"kind": kind, "position": pos, "seed": rseed}
        else:
            env, rseed, options = train, derive_seed(seed, k, 4), None
            meta = {"kind": "training", "seed": rseed}
            k += 1
        if hasattr(teacher, "reset"):
            teacher.reset()
        for cb in callbacks:
            getattr(cb, "on_episode_start", lambda *a: None)(0, meta["kind"], attempts, env.env)
        res = run_episode(env, teacher, seed=rseed, options=options, callbacks=callbacks, raw_env=env.env)
        for cb in callbacks:
            getattr(cb, "on_episode_end", lambda *a: None)(0, meta["kind"], attempts, res.outcome, res.ret,
                                                           res.n_actions, res.duration_s, math.nan)
        attempts += 1
        if res.outcome == "success":
            ep = res.episode
            ep.source, ep.meta = "teacher", {**meta, "duration_s": res.duration_s}
            episodes.append(ep)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return episodes


def cmd_teach(args: argparse.Namespace) -> int:
    from imitq.dataset import save_teacher_dataset

    out = Path(args.out)
    if args.teacher == "keyboard":
        try:
            from tasks.hardware.teleop import KeyboardTeacher
        except ImportError as exc:
            raise CliError(f"--teacher keyboard needs tasks.hardware.teleop.KeyboardTeacher ({exc})") from exc
        teacher = KeyboardTeacher()
    else:
        teacher = _hand_coded()
    if args.robot:
        train_env, test_env = _robot_env(args.robot, "training"), _robot_env(args.robot, "scoring_test")
    else:
        train_env, test_env = _sim_ids()
    callbacks = _recorder(args, out.parent if out.parent != Path("") else Path("."))
    for cb in callbacks:
        getattr(cb, "on_run_start", lambda *a: None)({"command": "teach", "episodes": args.episodes}, out.parent)
    try:
        eps = record_teacher_episodes(teacher, train_env, test_env, args.episodes, args.seed,
                                      scoring_first=args.scoring_first, progress=not args.quiet, callbacks=callbacks)
    finally:
        for cb in callbacks:
            getattr(cb, "on_run_end", lambda: None)()
    save_teacher_dataset(out, eps, description=f"{len(eps)} successful {args.teacher} teacher episodes",
                         info={"teacher": args.teacher, "seed": args.seed, "scoring_first": args.scoring_first,
                               "robot": args.robot})
    mean_len = sum(len(e) for e in eps) / len(eps)
    print(f"wrote {len(eps)} teacher episodes (mean {mean_len:.1f} actions) to {out}")
    return 0


# -- train ------------------------------------------------------------------------------------------------------------
# AgentConfig fields that `train` and `reproduce` take as options of the same name (None: the setup's value), and the
# switches that can only turn an extension on.
AGENT_OPTIONS = ("gamma", "eta", "epsilon", "step_norm", "teacher_margin", "margin_episodes", "margin_form",
                 "pretrain_passes", "memory_size", "n_step", "n_step_weight", "n_step_scope", "q_init",
                 "epsilon_repeat", "epsilon_decay_trials", "count_bonus", "count_bonus_mode")
AGENT_SWITCHES = ("timeout_terminal", "n_step_cut")


def _agent_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The AgentConfig overrides a `train` or `reproduce` command line asks for (options left out are absent)."""
    over: dict[str, Any] = {k: getattr(args, k) for k in AGENT_OPTIONS if getattr(args, k, None) is not None}
    over.update({k: True for k in AGENT_SWITCHES if getattr(args, k, False)})
    if getattr(args, "no_state_features", False):
        over["shared_state_features"] = False
    if getattr(args, "resolution", None) is not None:
        from imitq.features import FeatureConfig

        e2, e3 = args.resolution
        over["features"] = FeatureConfig(resolutions={1: 8, 2: e2, 3: e3})
    return over


def _experiment_config(setup: str, trials: int, seed: int, window: int, teacher_data, label: str = "",
                       agent: dict[str, Any] | None = None, greedy_scoring: bool = False):
    """One run's ExperimentConfig: the paper's `setup` with the `agent` overrides (see `_agent_overrides`)."""
    from imitq.agent import setup_config
    from imitq.experiment import ExperimentConfig

    return ExperimentConfig(agent=setup_config(setup, **(agent or {})), trials=trials, seed=seed, window=window,
                            teacher_data=None if teacher_data is None else str(Path(teacher_data).resolve()),
                            label=label, greedy_scoring=greedy_scoring)


def cmd_train(args: argparse.Namespace) -> int:
    from imitq.dataset import TeacherDataError
    from imitq.experiment import run_experiment

    try:
        cfg = _experiment_config(args.setup, args.trials, args.seed, args.window, args.teacher_data,
                                 agent=_agent_overrides(args), greedy_scoring=args.greedy_scoring)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    if cfg.agent.needs_teacher and not args.teacher_data:
        raise CliError(f"setup {args.setup} needs --teacher-data DIR (create it with `imitq teach --out DIR`)")
    out = Path(args.out) if args.out else DEFAULT_LOGS / f"setup-{args.setup}_seed{args.seed}"
    spec = soccer_state_spec()
    envs: dict[str, Any] = {}
    if args.robot:
        envs = {"train_env": _robot_env(args.robot, "training"), "test_env": _robot_env(args.robot, "scoring_test")}
    try:
        summary = run_experiment(cfg, out, spec, callbacks=_recorder(args, out), resume=args.resume,
                                 progress=not args.quiet, **envs)
    except (TeacherDataError, FileExistsError) as exc:
        raise CliError(str(exc)) from exc
    print(f"{out}: success rate {summary['final_success_rate']:.2f} over the last {args.window} scoring episodes, "
          f"mean successful duration {summary['mean_success_duration_s']:.1f} s")
    return 0


# -- evaluate ---------------------------------------------------------------------------------------------------------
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
            raise CliError(str(exc)) from exc
        choose, reset = pol.act, None
    task = {"scoring_test": "scoring_test", "training": "training"}[args.task]
    if args.robot:
        env = _robot_env(args.robot, task)
    else:
        train_id, scoring_id = _sim_ids()
        env = scoring_id if task == "scoring_test" else train_id
    out_dir = Path(args.out) if args.out else Path(".")
    callbacks = _recorder(args, out_dir)
    for cb in callbacks:
        getattr(cb, "on_run_start", lambda *a: None)({"command": "evaluate", "policy": args.policy}, out_dir)
    try:
        res = evaluate_policy(env, choose, args.episodes, positions=10 if task == "scoring_test" else 0,
                              seed=args.seed, reset=reset, callbacks=callbacks)
    finally:
        for cb in callbacks:
            getattr(cb, "on_run_end", lambda: None)()
    res["policy"], res["task"] = args.policy, task
    if args.json:
        print(json.dumps(res, indent=2, allow_nan=True))
    else:
        print(f"{args.policy} on {task}: success rate {res['success_rate']:.2f} ({args.episodes} episodes), "
              f"mean duration of successful episodes {res['mean_duration_s']:.1f} s")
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


def reproduce(out: Path, *, trials: int, seeds: int, jobs: int, teacher_data: str | None = None,
              teacher_episodes: int = 36, progress: bool = True, gammas=(0.97, 0.98, 0.99, 1.0),
              setups=("i", "ii", "iii", "iv"), gamma_seeds: int | None = None, gamma_trials: int | None = None,
              agent: dict[str, Any] | None = None, greedy_scoring: bool = False) -> Path:
    """Fig. 2 (setups x seeds, gamma 0.98) and Fig. 3 (setup iv x gammas x seeds): teach, run, plot, report.

    Runs are submitted in the order of `setups`, then the extra gammas (`gamma_seeds` seeds each, default `seeds`,
    and `gamma_trials` trials each, default `trials`; gamma 0.98 is setup iv of Fig. 2 and keeps `trials`);
    finished runs are skipped and interrupted ones resume, so the command can simply be run again. `agent` holds
    AgentConfig overrides for every run (see `_agent_overrides`); the grid sets gamma itself.
    """
    import time

    from imitq.experiment import run_jobs
    from imitq.figures import make_figures

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if teacher_data is None:
        teacher_path = out / "teacher"
        if not (teacher_path / "data" / "metadata.json").is_file():
            from imitq.dataset import save_teacher_dataset

            train_id, scoring_id = _sim_ids()
            eps = record_teacher_episodes(_hand_coded(), train_id, scoring_id, teacher_episodes, seed=0,
                                          progress=progress)
            save_teacher_dataset(teacher_path, eps, description="hand-coded teacher episodes",
                                 info={"teacher": "scripted", "seed": 0})
        teacher_data = str(teacher_path)
    spec = soccer_state_spec().to_json()
    configs: dict[tuple[str, float], tuple[int, int]] = {}  # (setup, gamma) -> (seeds, trials)
    for setup in setups:
        configs[(setup, 0.98)] = (seeds, trials)
    for g in gammas:
        configs.setdefault(("iv", float(g)), (seeds if gamma_seeds is None else gamma_seeds,
                                              trials if gamma_trials is None else gamma_trials))
    job_list = []
    for (setup, gamma), (n_seeds, n_trials) in configs.items():
        for seed in range(n_seeds):
            cfg = _experiment_config(setup, n_trials, seed, 50, teacher_data, label=f"{setup}/g{gamma:g}/s{seed}",
                                     agent={**(agent or {}), "gamma": gamma}, greedy_scoring=greedy_scoring)
            run_dir = out / "runs" / f"setup-{setup}_gamma{gamma:g}_seed{seed}"
            job_list.append({"config": cfg.to_json(), "run_dir": str(run_dir), "spec": spec})
    results = run_jobs(job_list, jobs, progress=progress)
    wall = time.perf_counter() - t0
    env_s = sum(r["timing"]["env_s"] for r in results if "timing" in r)
    learn_s = sum(r["timing"]["learner_s"] for r in results if "timing" in r)
    n_trials = sorted({j["config"]["trials"] for j in job_list})
    extra = (f"Run: {len(job_list)} runs x {'/'.join(map(str, n_trials))} trials, {seeds} seeds, {jobs} worker processes, "
             f"wall {wall:.0f} s; summed over runs: env (physics) {env_s:.0f} s, learner {learn_s:.0f} s "
             f"({100 * learn_s / max(env_s + learn_s, 1e-9):.1f} % outside physics).")
    make_figures([Path(j["run_dir"]) for j in job_list], out, extra_md=extra)
    return out / "report.md"


def cmd_reproduce(args: argparse.Namespace) -> int:
    if args.trials is not None:
        trials = args.trials
    else:
        trials = 20 if args.quick else 200
    seeds = args.seeds if args.seeds is not None else (2 if args.quick else 5)
    jobs = args.jobs or os.cpu_count() or 1
    out = Path(args.out) if args.out else DEFAULT_LOGS / ("reproduce-quick" if args.quick else "reproduce")
    try:
        agent = _agent_overrides(args)
        for setup in args.setups:  # a bad combination fails here, before any run starts
            _experiment_config(setup, trials, 0, 50, None, agent=agent)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    report = reproduce(out, trials=trials, seeds=seeds, jobs=jobs, teacher_data=args.teacher_data,
                       teacher_episodes=args.teacher_episodes, progress=not args.quiet, gammas=tuple(args.gammas),
                       setups=tuple(args.setups), gamma_seeds=args.gamma_seeds, gamma_trials=args.gamma_trials,
                       agent=agent, greedy_scoring=args.greedy_scoring)
    print(f"report: {report}")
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


def _add_agent_options(p: argparse.ArgumentParser) -> None:
    """The learning options `train` and `reproduce` share, defined once: the AgentConfig ones (`AGENT_OPTIONS`,
    `AGENT_SWITCHES`) and the protocol's `--greedy-scoring`."""
    p.add_argument("--greedy-scoring", action="store_true",
                   help="the scoring-test episodes act greedily (still learned from), so with --epsilon the success "
                        "rate measures the policy, not its exploration")
    p.add_argument("--eta", type=_positive_float, default=None, help="step size (default 0.2)")
    p.add_argument("--epsilon", type=_unit_float(False), default=None, help="exploration (default 0)")
    p.add_argument("--epsilon-decay-trials", type=_nonneg_int, default=None, metavar="N",
                   help="with --epsilon: epsilon falls linearly to 0 at trial N, then the agent is greedy "
                        "(default 0: constant)")
    p.add_argument("--epsilon-repeat", type=_zeta_exponent, default=None, metavar="MU",
                   help="with --epsilon: repeat each exploratory action n ~ zeta(MU) times, MU > 1 (epsilon-z-greedy, "
                        "Dabney et al. 2021; MU 2 is theirs; default 0: single random actions, the paper's)")
    p.add_argument("--teacher-margin", type=_nonneg_float, default=None, metavar="M",
                   help="> 0: after each replay, a large-margin step keeps the actions the teacher did not take "
                        "this far below its action (an extension, DQfD-style; default 0 = the paper's setups)")
    p.add_argument("--margin-episodes", choices=("replayed", "all", "successes"), default=None,
                   help="episodes the margin uses: the teacher episodes the setup replays (default; in iv they leave "
                        "the memory by trial 18), all teacher episodes for the whole run, or the replayed teacher "
                        "episodes plus the agent's own successful episodes in its memory")
    p.add_argument("--margin-form", choices=("value", "gap"), default=None,
                   help="value (default): push the other actions' values down; gap: DQfD's loss on the action "
                        "heads only, leaving the state value alone")
    p.add_argument("--timeout-terminal", action="store_true",
                   help="replay a time-out as a terminal transition (reward 0, no bootstrap), one reading of the "
                        "paper's 'abortion after 300 s'; default: bootstrapped, as time is not in the state")
    p.add_argument("--pretrain-passes", type=_nonneg_int, default=None, metavar="K",
                   help="replay the teacher episodes (and take the margin step) K times before the first episode, "
                        "as DQfD pre-trains on its demonstrations (an extension; default 0 = the paper's setups)")
    p.add_argument("--memory-size", type=_positive_int, default=None, metavar="N",
                   help="episodes in the episodic memory (default 36, the paper's); in iv the teacher episodes fill it "
                        "first, and the last of them leaves after N own episodes, i.e. after trial N/2")
    p.add_argument("--n-step", type=_positive_int, default=None, metavar="N",
                   help="replays bootstrap N transitions ahead, as DQfD's n-step return (an extension; default 1 = "
                        "the paper's one-step Q-learning; the online update stays one-step)")
    p.add_argument("--n-step-weight", type=_unit_float(False), default=None, metavar="W",
                   help="with --n-step: the target is W x the n-step target + (1 - W) x the 1-step one, DQfD's "
                        "two losses in one step (default 1: the n-step target alone)")
    p.add_argument("--n-step-scope", choices=("all", "teacher", "teacher_phase"), default=None,
                   help="with --n-step: which replays use it: all (default), teacher (teacher episodes only), "
                        "teacher_phase (every replay while teacher episodes are replayed; in iv until the last "
                        "leaves the memory); the others use the 1-step target")
    p.add_argument("--n-step-cut", action="store_true",
                   help="with --n-step: stop each n-step sum at the first later stored action that is not greedy "
                        "now (tree backup with the greedy policy)")
    p.add_argument("--step-norm", choices=("generic", "l2"), default=None,
                   help="step-size normalisation (default generic: eta / number of active generic features)")
    p.add_argument("--no-state-features", action="store_true",
                   help="ablation: drop the 140 shared state-only generic features (action features only)")
    p.add_argument("--resolution", type=_resolution, default=None, metavar="E2,E3",
                   help="intervals per dimension of the 2-D and 3-D generic features (default 8,5)")
    p.add_argument("--q-init", type=_finite_float, default=None, metavar="Q",
                   help="Q(s, a) of every state and action before learning (default 0, the paper's); above the "
                        "values the agent will learn it is optimistic: with epsilon 0 the greedy agent then tries "
                        "the actions it has not yet tried (an extension)")
    p.add_argument("--count-bonus", type=_nonneg_float, default=None, metavar="BETA",
                   help="> 0: a count-based exploration bonus BETA / sqrt(N(s, a) + 1), N a visit pseudo-count on the "
                        "generic features (an extension; default 0, the paper's)")
    p.add_argument("--count-bonus-mode", choices=("act", "reward"), default=None,
                   help="with --count-bonus: act (default) adds it to Q when the agent chooses an action, not in "
                        "greedy evaluation; reward adds it to every reward learned from, online and in replays "
                        "(MBIE-EB), so it also steers towards novel places further ahead")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="imitq", description="Imitative Q-learning for RoboSapien soccer.")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser("teach", help="record successful teacher episodes into a Minari dataset")
    t.add_argument("--out", default=str(DEFAULT_LOGS / "teacher"), help="dataset folder (default logs/teacher)")
    t.add_argument("--episodes", type=_positive_int, default=36)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--teacher", choices=("scripted", "keyboard"), default="scripted")
    t.add_argument("--scoring-first", type=_nonneg_int, default=0,
                   help="first record the scoring positions 0..N-1 (default 0: training situations only)")
    t.add_argument("--robot", metavar="URL", help="teach on the robot (tasks.hardware.make_robot_env)")
    _add_rerun(t)
    t.set_defaults(func=cmd_teach)

    tr = sub.add_parser("train", help="one learning run")
    tr.add_argument("--setup", choices=("i", "ii", "iii", "iv"), required=True)
    tr.add_argument("--trials", type=_nonneg_int, default=200)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--gamma", type=_unit_float(True), default=None, help="discount (default 0.98)")
    tr.add_argument("--out", help="run folder (default logs/setup-<s>_seed<n>)")
    tr.add_argument("--teacher-data", metavar="DIR", help="teacher dataset (needed by setups ii and iv)")
    tr.add_argument("--window", type=_positive_int, default=50, help="success-rate window (robot: 20)")
    tr.add_argument("--resume", action="store_true", help="continue from the last completed trial")
    _add_agent_options(tr)
    tr.add_argument("--robot", metavar="URL", help="learn on the robot")
    _add_rerun(tr)
    tr.set_defaults(func=cmd_train)

    ev = sub.add_parser("evaluate", help="evaluate a policy file or the hand-coded behaviour")
    ev.add_argument("--policy", required=True, help="policy.json / policy.npz / run folder, or 'handcoded'")
    ev.add_argument("--task", choices=("scoring_test", "training"), default="scoring_test")
    ev.add_argument("--episodes", type=_positive_int, default=10)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--json", action="store_true")
    ev.add_argument("--out", help="folder for recordings (with --rerun)")
    ev.add_argument("--robot", metavar="URL")
    _add_rerun(ev)
    ev.set_defaults(func=cmd_evaluate)

    f = sub.add_parser("figures", help="figures and report from run folders")
    f.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    f.add_argument("--out", default=str(DEFAULT_LOGS / "figures"))
    f.set_defaults(func=cmd_figures)

    r = sub.add_parser("reproduce", help="the paper's Fig. 2 and Fig. 3 over several seeds")
    r.add_argument("--quick", action="store_true", help="a small version (2 seeds x 20 trials)")
    r.add_argument("--jobs", type=_positive_int, default=None, help="worker processes (default: cores)")
    r.add_argument("--seeds", type=_positive_int, default=None, help="seeds per configuration (default 5)")
    r.add_argument("--trials", type=_positive_int, default=None, help="trials per run (default 200)")
    r.add_argument("--out", help="output folder (default logs/reproduce)")
    r.add_argument("--teacher-data", metavar="DIR", help="reuse a teacher dataset instead of recording one")
    r.add_argument("--teacher-episodes", type=_positive_int, default=36)
    r.add_argument("--setups", nargs="+", choices=("i", "ii", "iii", "iv"), default=["i", "ii", "iii", "iv"])
    r.add_argument("--gammas", nargs="*", type=_unit_float(True), default=[0.97, 0.98, 0.99, 1.0],
                   help="Fig. 3's discounts for setup iv (default 0.97 0.98 0.99 1.0; none: Fig. 2's setups only)")
    _add_agent_options(r)
    r.add_argument("--gamma-seeds", type=_positive_int, default=None, help="seeds per extra gamma (default --seeds)")
    r.add_argument("--gamma-trials", type=_positive_int, default=None,
                   help="trials per extra-gamma run (default --trials)")
    r.set_defaults(func=cmd_reproduce)

    v = sub.add_parser("view", help="open a rerun recording")
    v.add_argument("path")
    v.set_defaults(func=cmd_view)

    sub.add_parser("hardware", help="robot tools (tasks.hardware.cli); arguments pass through", add_help=False)
    return p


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
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"imitq: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("imitq: interrupted (a run resumes with --resume)", file=sys.stderr)
        return 130
    except Exception as exc:
        # Robot errors (a lost device, lost perception, the operator's quit or e-stop) come from tasks.hardware, which
        # only a --robot or --teacher keyboard run has imported; the executor has already sent STOP.
        hardware = sys.modules.get("tasks.hardware.errors")
        if hardware is None or not isinstance(exc, hardware.HardwareError):
            raise
        kind = "stopped by the operator" if isinstance(exc, hardware.OperatorAbort) else "hardware error"
        print(f"imitq: {kind}: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
