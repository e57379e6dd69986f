"""rerun recordings of experiments: learning curves, episode summaries and (through a world logger) the robot itself.

This module knows rerun and numpy only. It never imports mujoco, dm_control or `tasks`: the CLI hands it a world logger
(`tasks.rerun_world.WorldLogger`) that draws the field and the robot; without one only the experiment-level series are
recorded.

Entity paths written here (timelines `episode` and `trial`, both sequences):

| path                                  | what                                                              |
|---------------------------------------|-------------------------------------------------------------------|
| `experiment/config`                   | the run's configuration (static TextDocument, JSON)               |
| `experiment/<kind>/return`            | episode return, per training / scoring episode                    |
| `experiment/<kind>/duration_s`        | simulated duration of the episode                                 |
| `experiment/<kind>/n_actions`         | macro actions in the episode                                      |
| `experiment/<kind>/outcome`           | success / failure / fall / timeout (TextLog)                      |
| `curves/<setup>/seed<k>/success_rate` | running success rate of the scoring test (Fig. 2)                 |
| `curves/<setup>/seed<k>/duration_s`   | mean duration of the last `window` successful scoring episodes (Fig. 3) |
"""

from __future__ import annotations

import atexit
import csv
import dataclasses
import json
import math
import os
import re
import shlex
import socket
import subprocess
import sys
import tempfile
import time
import uuid
import warnings
from collections import deque
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from imitq import atomic
from imitq.callbacks import ALL_EPISODES, DRAW_EVERY, EPISODE_FILTERS, Callback
from imitq.envs import MACRO_ACTION_S
from robosapien_io.rrd import existing_parts, file_recording_id, new_recording

_RRD_MAGIC = b"RRF2"
_DEFAULT_WINDOW = 50


def _part(name: Any) -> str:
    return re.sub(r"[^A-Za-z0-9_\-.]", "_", str(name)) or "_"


def _config_dict(config: Any) -> dict[str, Any]:
    if config is None:
        return {}
    if isinstance(config, dict):
        return dict(config)
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return dataclasses.asdict(config)
    return {k: v for k, v in vars(config).items() if not k.startswith("_")} if hasattr(config, "__dict__") else {}


def _get(cfg: dict[str, Any], key: str, default: Any = None) -> Any:
    """A config value at the top level or under "agent" (imitq.experiment nests the learner's settings there)."""
    if key in cfg:
        return cfg[key]
    agent = cfg.get("agent")
    return agent.get(key, default) if isinstance(agent, dict) else default


def series_name(config: Any) -> tuple[str, str]:
    """(setup, seed part) naming a run's curves, e.g. ("iv", "seed3"), from its configuration."""
    cfg = _config_dict(config)
    seed = _get(cfg, "seed")
    return _part(_get(cfg, "setup", "run")), f"seed{seed}" if seed is not None else "seed_"


def _duration_window(cfg: dict[str, Any]) -> int:
    for key in ("duration_window", "window"):
        value = _get(cfg, key)
        if isinstance(value, int | float) and not isinstance(value, bool) and value >= 1:
            return int(value)
    return _DEFAULT_WINDOW


_SUMMARY_KINDS = ("training", "scoring", "evaluate")


def curves_blueprint(series: Sequence[str] = (), *, means: Sequence[str] = (), kinds: Sequence[str] = _SUMMARY_KINDS,
                     summaries: bool = True, curves: bool = True) -> rrb.ContainerLike:
    """Learning curves beside per-episode returns, durations, outcomes and the run's configuration.

    `series` lists the curve prefixes (`curves/<setup>/seed<k>`) to split into the success-rate and duration plots,
    and `means` those with a success rate only (`curves/<setup>/mean`): rerun's view filters match whole subtrees only
    (`/**` at the end), not a metric name inside. Without either both plots show everything under `curves`.
    `kinds`: the episode kinds whose summaries are shown (a command's own: `imitq train` "training" and "scoring",
    `teach` "training", `evaluate` "evaluate"). `summaries=False` leaves out the per-episode panels, and
    `curves=False` the curves (a recording of `imitq teach` or `evaluate`, which learns nothing).
    """
    if series or means:
        rate: Any = [f"{p}/success_rate" for p in (*series, *means)]
        duration: Any = [f"{p}/duration_s" for p in series]
    else:
        rate = duration = "curves/**"
    views: list[Any] = [
        rrb.TimeSeriesView(name="success rate", origin="/", contents=rate, axis_y=rrb.ScalarAxis(range=(0.0, 1.0))),
        rrb.TimeSeriesView(name="mean successful duration (s)", origin="/", contents=duration),
    ] if curves else []
    if summaries:
        def per_episode(name: str) -> list[str]:
            return [f"experiment/{_part(k)}/{name}" for k in kinds]

        views.append(rrb.Horizontal(
            rrb.TimeSeriesView(name="episode return", origin="/", contents=per_episode("return")),
            rrb.TimeSeriesView(name="episode duration (s)", origin="/", contents=per_episode("duration_s")),
            rrb.TimeSeriesView(name="actions per episode", origin="/", contents=per_episode("n_actions")),
            rrb.TextLogView(name="outcomes", origin="/", contents=per_episode("outcome")),
        ))
        views.append(rrb.TextDocumentView(name="configuration", origin="experiment/config"))
    return rrb.Vertical(*views, name="learning")


def _blueprint(world_logger: Any, series: Sequence[str] = (), *, curves: bool = True,
               kinds: Sequence[str] = _SUMMARY_KINDS) -> rrb.Blueprint:
    views: list[Any] = []
    if world_logger is not None and callable(getattr(world_logger, "blueprint", None)):
        views.append(world_logger.blueprint())
    views.append(curves_blueprint(series, curves=curves, kinds=kinds))
    root = rrb.Tabs(*views) if len(views) > 1 else views[0]
    return rrb.Blueprint(root, collapse_panels=True)


def target_path(target: str, run_dir: Path) -> Path | None:
    """The .rrd path that `target` names (a relative one under `run_dir`), before any part number is added; None for
    a viewer (`spawn`, `serve`). Nothing is made."""
    if not target.endswith(".rrd"):
        return None
    path = Path(target).expanduser()
    return path if path.is_absolute() else Path(run_dir) / path


def _resolve_rrd(target: str, run_dir: Path) -> tuple[Path, list[Path]]:
    """The .rrd file to write for `target`, creating its folder, and the earlier parts beside it; never overwrites an
    earlier recording."""
    path = target_path(target, run_dir)
    # A resumed run keeps the earlier file and writes the next part; both share the run's recording id, so the viewer
    # shows them as one recording.
    try:
        out = new_recording(path, parts=True)
    except ValueError as exc:
        raise ValueError(f"rerun target {target!r}: {exc}") from None
    try:
        atomic.make_folder(out.parent, "recording's folder", choose="choose another --rerun")
    except atomic.OutputPathError as exc:
        raise ValueError(f"rerun target {target!r}: {exc}") from None
    return out, existing_parts(path)


def _timeline_ends(paths: Sequence[Path]) -> tuple[float, int]:
    """The last `sim_time` (s) and `action` logged in the recordings at `paths` (0 where none): a run interrupted in
    the middle of a trial drew episodes that its metrics.csv does not count. A file that cannot be read adds nothing."""
    import pyarrow as pa  # rerun-sdk's own dependency: its chunks are arrow record batches
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    end_s, end_action = 0.0, 0
    for path in paths:
        try:
            chunks = list(RrdReader(path).stream().collect().stream())
        except (OSError, ValueError, RuntimeError):
            continue
        for chunk in chunks:
            if chunk.is_static or chunk.num_rows == 0:
                continue
            batch = chunk.to_record_batch()
            names = chunk.timeline_names
            if "sim_time" in names:  # duration[ns]: compared as integers
                end_s = max(end_s, pc.max(batch.column("sim_time").cast(pa.int64())).as_py() / 1e9)
            if "action" in names:
                end_action = max(end_action, pc.max(batch.column("action")).as_py())
    return end_s, end_action


class Recorder(Callback):
    """Experiment callback (see `imitq.experiment.run_experiment`) writing to one rerun recording stream.

    Every episode's summary is recorded; the world (robot, ball, state, actions) only for every `every`-th episode of
    each kind that passes the `episodes` filter, so with `every=10` trials 0, 10, 20, ... are drawn in full.
    """

    def __init__(self, stream: rr.RecordingStream, *, every: int = DRAW_EVERY, episodes: str = ALL_EPISODES,
                 world_logger: Any = None, description: str = "", path: Path | None = None,
                 earlier: Sequence[Path] = ()) -> None:
        self.stream = stream
        self.path = path
        self.earlier = list(earlier)  # a resumed run's earlier parts: this one's timelines start after theirs
        self.server: subprocess.Popen | None = None  # the `serve` target's rerun server, stopped on close
        self.every = every
        self.episodes = episodes
        self.world_logger = world_logger
        self.description = description
        if world_logger is not None and callable(getattr(world_logger, "attach", None)):
            world_logger.attach(stream)
        self._seen: dict[str, int] = {}
        self._recording = False
        self._setup, self._seed = "run", "seed_"
        self._window = _DEFAULT_WINDOW
        self._success_durations: deque[float] = deque(maxlen=_DEFAULT_WINDOW)
        self._rows: list[dict[str, Any]] = []
        self._episodes = 0  # summaries recorded by this recorder
        self._closed = False
        # A caller that never reaches on_run_end (an exception, Ctrl-C) still gets a complete file.
        atexit.register(self.close)

    # -- hook ------------------------------------------------------------------------------------------------------

    def on_run_start(self, config: Any, run_dir: Any) -> None:
        cfg = _config_dict(config)
        self._setup, self._seed = series_name(cfg)
        self._window = _duration_window(cfg)
        self._success_durations = deque(maxlen=self._window)
        text = json.dumps(cfg, indent=2, sort_keys=True, default=str)
        self.stream.log("experiment/config", rr.TextDocument(text, media_type=rr.MediaType.TEXT), static=True)
        # A resumed run: pick up where the earlier part left off, so that the same trials are drawn (0, every, ...),
        # the duration curve matches metrics.csv, and this part's timelines start after the earlier part's.
        prior = _completed_rows(Path(run_dir)) if run_dir is not None else []
        for row in prior:
            self._seen[row["kind"]] = self._seen.get(row["kind"], 0) + 1
            if row["kind"] == "scoring" and row["outcome"] == "success":
                self._success_durations.append(float(row["duration_s"]))
        resume = getattr(self.world_logger, "continue_after", None)
        if prior and callable(resume):
            n = sum(int(r["actions"]) for r in prior)
            end_s, end_action = _timeline_ends(self.earlier)  # episodes of an interrupted trial are not in `prior`
            # past the end even if every earlier episode was drawn
            resume(max(n * MACRO_ACTION_S + len(prior), end_s), max(n, end_action))
        curves = "trials" in cfg  # not `imitq teach` or `evaluate`, which learn nothing
        if curves:
            for name in ("success_rate", "duration_s"):
                self.stream.log(f"curves/{self._setup}/{self._seed}/{name}",
                                rr.SeriesLines(names=f"{self._setup} {self._seed}"), static=True)
        # The recording's one blueprint: now that the run's name is known, the learning plots can pick its curves by
        # path, and the summaries show the command's own kinds of episode.
        series = [f"curves/{self._setup}/{self._seed}"] if curves else []
        kinds = ("training", "scoring") if curves else ("evaluate",) if cfg.get("command") == "evaluate" else ("training",)
        self.stream.send_blueprint(_blueprint(self.world_logger, series, curves=curves, kinds=kinds))

    def wants(self, kind: str) -> bool:
        """Whether the next episode of `kind` is recorded in full (advances the per-kind counter).

        "evaluate" episodes (`imitq evaluate`) run the scoring test, so the "scoring" filter includes them.
        """
        n = self._seen.get(kind, 0)
        self._seen[kind] = n + 1
        family = "scoring" if kind == "evaluate" else kind
        return self.episodes in (ALL_EPISODES, family) and n % self.every == 0

    def on_episode_start(self, trial: int, kind: str, episode_index: int, env: Any) -> None:
        self._recording = self.wants(kind) and self.world_logger is not None
        if self._recording:
            try:
                self.world_logger.log_static(env)
            except TypeError as exc:
                # An env with no simulated world (the real robot): keep recording summaries and curves.
                warnings.warn(f"rerun: the world is not drawn for this run: {exc}", RuntimeWarning, stacklevel=2)
                self.world_logger = None
                self._recording = False
                return
            self.world_logger.log_reset(env, episode_index)

    def on_step(self, env: Any, action: Any, reward: float, info: Any) -> None:
        if self._recording:
            state = info.get("state") if isinstance(info, dict) else None
            self.world_logger.log_step(env, action, reward, state, info if isinstance(info, dict) else {})

    def on_episode_end(self, trial: int, kind: str, episode_index: int, outcome: Any, episode_return: float,
                       n_actions: int, duration_s: float, success_rate: float | None) -> None:
        if self._recording:
            end = getattr(self.world_logger, "end_episode", None)
            if callable(end):
                end(None if outcome is None else str(outcome))
        row = {"trial": int(trial), "kind": str(kind), "episode": int(episode_index),
               "outcome": "" if outcome is None else str(outcome), "return": float(episode_return),
               "n_actions": int(n_actions), "duration_s": float(duration_s),
               "success_rate": math.nan if success_rate is None else float(success_rate)}
        if kind == "scoring" and row["outcome"] == "success":
            self._success_durations.append(row["duration_s"])
        row["mean_success_duration_s"] = (float(np.mean(self._success_durations)) if self._success_durations
                                          else math.nan)
        self._rows.append(row)
        self._episodes += 1
        # Buffer the summaries and write them column-wise: after each fully recorded episode (live viewers see the
        # curves move with the film) or every `every` episodes at the latest.
        if self._recording or len(self._rows) >= self.every:
            self.flush()
        self._recording = False

    def on_run_end(self) -> None:
        self.close()

    # -- writing ---------------------------------------------------------------------------------------------------

    def flush(self) -> None:
        """Write the buffered episode summaries."""
        rows, self._rows = self._rows, []
        if rows:
            _send_rows(self.stream, rows, self._setup, self._seed)
        self.stream.flush()

    def close(self) -> None:
        """Flush everything; for file sinks the file is complete afterwards."""
        if self._closed:
            return
        self.flush()
        close = getattr(self.world_logger, "close", None)
        if callable(close):
            close()
        self.stream.flush()
        if self.path is not None or self.server is not None:
            self.stream.disconnect()  # writes the .rrd footer (its index); the file is complete afterwards
        if self.server is not None:
            stop_server(self.server)
            self.server = None
        if self.path is not None and self._episodes == 0:
            # A command that stopped before its first episode (a bad --out, a folder that already holds a run):
            # no recording file, rather than a stub that takes the next part's name.
            self.path.unlink(missing_ok=True)
        self._closed = True
        atexit.unregister(self.close)


def _send_rows(stream: rr.RecordingStream, rows: Sequence[dict[str, Any]], setup: str, seed: str) -> None:
    for kind in dict.fromkeys(r["kind"] for r in rows):
        sel = [r for r in rows if r["kind"] == kind]
        idx = [rr.TimeColumn("trial", sequence=[r["trial"] for r in sel]),
               rr.TimeColumn("episode", sequence=[r["episode"] for r in sel])]
        for name in ("return", "duration_s", "n_actions"):
            stream.send_columns(f"experiment/{_part(kind)}/{name}", indexes=idx,
                                columns=rr.Scalars.columns(scalars=np.array([r[name] for r in sel], dtype=np.float64)))
        stream.send_columns(f"experiment/{_part(kind)}/outcome", indexes=idx,
                            columns=rr.TextLog.columns(text=[r["outcome"] or "none" for r in sel]))
    scoring = [r for r in rows if r["kind"] == "scoring" and not math.isnan(r["success_rate"])]
    _send_curves(stream, f"curves/{setup}/{seed}", scoring)


def _send_curves(stream: rr.RecordingStream, prefix: str, scoring: Sequence[dict[str, Any]]) -> None:
    if not scoring:
        return
    trials = np.array([r["trial"] for r in scoring], dtype=np.int64)
    stream.send_columns(f"{prefix}/success_rate", indexes=[rr.TimeColumn("trial", sequence=trials)],
                        columns=rr.Scalars.columns(scalars=np.array([r["success_rate"] for r in scoring])))
    dur = np.array([r["mean_success_duration_s"] for r in scoring])
    ok = ~np.isnan(dur)
    if ok.any():
        stream.send_columns(f"{prefix}/duration_s", indexes=[rr.TimeColumn("trial", sequence=trials[ok])],
                            columns=rr.Scalars.columns(scalars=dur[ok]))


def _completed_rows(run_dir: Path) -> list[dict[str, str]]:
    """`imitq.experiment.completed_rows` (the checkpoint the run resumes from); none where it cannot be read, since
    the run itself then stops with that error."""
    from imitq.experiment import completed_rows

    try:
        return completed_rows(run_dir)
    except ValueError:
        return []


def recording_id(run_dir: Path, path: Path | None = None, *, resumable: bool = True) -> str:
    """The rerun recording id of a recorder: the viewer shows the files and streams that share an id as one recording.

    `resumable` (a run that a later command may resume, `imitq train`): the run folder's id, since the folder holds
    that one run, so a resumed run's parts join one recording. Otherwise (a one-off command, `imitq teach` or
    `imitq evaluate`) the id of the file it writes, `path`, which no later command overwrites, so two commands recording
    into one folder stay apart. Both are derived, not drawn: a seeded command repeated at the same place writes the same
    recording. A one-off command streaming to a viewer (`path` None) has no such name and gets a fresh id; a live
    stream leaves no file to repeat.
    """
    if resumable:
        return str(uuid.uuid5(uuid.NAMESPACE_URL, f"imitq:{Path(run_dir).resolve()}"))
    if path is not None:
        return file_recording_id(path, "imitq")
    return str(uuid.uuid4())


def make_recorder(target: str, *, run_dir: Path, app_id: str = "imitq", every: int = DRAW_EVERY, episodes: str = ALL_EPISODES,
                  world_logger: Any = None, resumable: bool = True) -> Recorder:
    """A rerun recorder callback for `run_experiment`.

    `target`: an `.rrd` path (relative paths go under `run_dir`; an existing file is kept and `<stem>.part<k>.rrd`
    written beside it), `"spawn"` (start a native viewer) or `"serve"` (a `rerun --serve-web` child process bound to
    127.0.0.1: gRPC plus web viewer, address printed, no browser opened, stopped when the recorder closes).
    `every`: draw every N-th episode of each kind in full; `episodes`: which kinds to draw ("all", "scoring",
    "training"). `world_logger`: e.g. `tasks.rerun_world.WorldLogger()`. `resumable`: whether the run folder names the
    recording (a run that may be resumed) or the file does (a one-off command); see `recording_id`.
    """
    if not isinstance(target, str) or not target:
        raise ValueError(f"rerun target must be an .rrd path, 'spawn' or 'serve', got {target!r}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"rerun every must be an integer >= 1, got {every!r}")
    if episodes not in EPISODE_FILTERS:
        raise ValueError(f"rerun episodes must be one of {', '.join(EPISODE_FILTERS)}, got {episodes!r}")
    run_dir = Path(run_dir)
    if target not in ("spawn", "serve") and not target.endswith(".rrd"):
        raise ValueError(f"unknown rerun target {target!r}: expected a path ending in .rrd, 'spawn' or 'serve'")
    # The file is chosen first: a one-off command's recording is named by it.
    path, earlier = _resolve_rrd(target, run_dir) if target.endswith(".rrd") else (None, [])
    stream = rr.RecordingStream(app_id, recording_id=recording_id(run_dir, path, resumable=resumable))
    # Logged time is simulated time: no wall-clock timeline, so seeded runs give the same recording.
    stream.set_log_time_enabled(False)
    # A viewer's layout until the run starts (`default_blueprint`); a file gets only the run's own
    # (`Recorder.on_run_start`), so that the blueprint it holds is the one its viewer shows.
    server: subprocess.Popen | None = None
    if path is not None:
        stream.save(path)
        description = str(path)
    elif target == "spawn":
        require_display("--rerun spawn", "record a file (--rerun run.rrd) or serve it (--rerun serve)")
        try:  # rerun-sdk's own binary (an unactivated venv has no `rerun` on PATH), bound to loopback
            stream.connect_grpc(spawn_viewer(), default_blueprint=_blueprint(world_logger))
        except RuntimeError as exc:
            raise ValueError(f"--rerun spawn: the rerun viewer did not start ({str(exc).splitlines()[0]})") from None
        description = "a spawned rerun viewer"
    else:  # serve
        server, uri, web = start_server()
        stream.connect_grpc(uri, default_blueprint=_blueprint(world_logger))
        description = f"rerun server {uri}, web viewer {web}"
        print(f"rerun: open the web viewer at {web} (native viewer: rerun {uri}); it stops when the run ends",
              file=sys.stderr)
    recorder = Recorder(stream, every=every, episodes=episodes, world_logger=world_logger, description=description,
                        path=path, earlier=earlier)
    if target == "serve":
        recorder.server = server
    return recorder


def require_display(what: str, instead: str) -> None:
    """ValueError, naming `what` and what to do `instead`, where the native viewer cannot open a window: on Linux and
    the BSDs it needs an X11 or Wayland display, and without one it fails only after starting, with a Rust error."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd")) and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError(f"{what} needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set); {instead}")


def check_rrd(path: str | Path) -> Path:
    """`path` as a Path if it is an existing rerun .rrd file, else a clear error."""
    p = Path(path).expanduser()
    if not p.exists():
        raise FileNotFoundError(f"no such recording: {p}")
    if not p.is_file():
        raise ValueError(f"{p} is not a file (expected a rerun .rrd recording)")
    if p.suffix != ".rrd":
        raise ValueError(f"{p} is not an .rrd file (expected a rerun recording ending in .rrd)")
    with p.open("rb") as fh:
        head = fh.read(len(_RRD_MAGIC))
    if head != _RRD_MAGIC:
        raise ValueError(f"{p} is not a rerun recording: it does not start with the .rrd header {_RRD_MAGIC!r}")
    return p


def rerun_binary() -> str:
    """The rerun viewer/server executable shipped with rerun-sdk (or $RERUN_CLI_PATH)."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
    if not exe.is_file():
        raise RuntimeError(f"the rerun viewer binary is missing: {exe} (reinstall rerun-sdk)")
    return str(exe)


def _free_port(preferred: int) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", preferred))
        except OSError:
            sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _start_rerun(args: list[str], grpc_port: int, timeout_s: float, what: str, *, detach: bool = False,
                 ) -> subprocess.Popen:
    """Start rerun's binary with `args` (which bind it to 127.0.0.1:`grpc_port`) and wait until it listens there.

    Its messages go to an unlinked temporary file: shown if it fails to start, never blocking it. `detach`: a session
    of its own, so that a Ctrl-C meant for the run does not close a viewer the user is looking at (a server, which
    stops with the run, stays in the run's session and goes with it)."""
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen([rerun_binary(), *args], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                            start_new_session=detach)
    deadline = time.monotonic() + timeout_s
    while True:
        if proc.poll() is not None:
            log.seek(0)
            err = log.read().decode(errors="replace")[-2000:]
            log.close()
            raise RuntimeError(f"{what} failed to start (exit {proc.returncode}): {err.strip()}")
        try:
            with socket.create_connection(("127.0.0.1", grpc_port), timeout=0.5):
                break
        except OSError:
            if time.monotonic() > deadline:
                stop_server(proc)
                log.close()
                raise RuntimeError(f"{what} did not listen on 127.0.0.1:{grpc_port} within {timeout_s:.0f} s") from None
            time.sleep(0.2)
    log.close()  # the child keeps its own descriptor
    return proc


def start_server(grpc_port: int = 9876, web_port: int = 9090, timeout_s: float = 30.0,
                 ) -> tuple[subprocess.Popen, str, str]:
    """Start `rerun --serve-web` bound to 127.0.0.1 only; returns (process, gRPC URI, web viewer URL).

    rerun-sdk's in-process `serve_grpc` / `serve_web_viewer` listen on every interface (0.0.0.0), which would publish a
    run's recording to the network, hence the separate process. Busy ports are replaced by free ones.
    """
    grpc_port, web_port = _free_port(grpc_port), _free_port(web_port)
    proc = _start_rerun(["--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port), "--web-viewer-port",
                         str(web_port)], grpc_port, timeout_s, "rerun server")
    return proc, f"rerun+http://127.0.0.1:{grpc_port}/proxy", f"http://127.0.0.1:{web_port}"


def spawn_viewer(grpc_port: int = 9876, timeout_s: float = 30.0) -> str:
    """Start the native viewer bound to 127.0.0.1 and return the gRPC URI to stream to.

    `rr.spawn` starts it without `--bind`, and the viewer's own server then listens on every interface. Like
    `rr.spawn`'s, the viewer outlives the run; a busy port is replaced by a free one (a viewer already open there
    keeps its recordings)."""
    grpc_port = _free_port(grpc_port)
    _start_rerun(["--bind", "127.0.0.1", "--port", str(grpc_port), "--expect-data-soon"], grpc_port, timeout_s,
                 "the rerun viewer", detach=True)
    return f"rerun+http://127.0.0.1:{grpc_port}/proxy"


def stop_server(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Stop a server from `start_server` (terminate, then kill)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout_s)


def view(path: str | Path) -> int:
    """Open a recording in the native rerun viewer; returns the viewer's exit status (blocks until it closes)."""
    p = check_rrd(path)
    exe = rerun_binary()  # by its path: a venv that is not activated has no `rerun` on PATH
    serve = shlex.join([exe, "--serve-web", "--bind", "127.0.0.1", str(p)])
    require_display("imitq view", f"on a headless machine run `{serve}` and open the printed address")
    # --bind: the viewer's own gRPC server would otherwise listen on every interface and publish the recording.
    return subprocess.call([exe, "--bind", "127.0.0.1", str(p)])


# ------------------------------------------------------------------------------------------------------------------
# Curves from finished runs


def _read_run(run_dir: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    metrics = run_dir / "metrics.csv"
    if not metrics.is_file():
        raise FileNotFoundError(f"{run_dir}: no metrics.csv (is this a run folder?)")
    cfg: dict[str, Any] = {}
    config_path = run_dir / "config.json"
    if config_path.is_file():
        try:
            cfg = json.loads(config_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{config_path}: not valid JSON ({exc})") from exc
    with metrics.open(newline="") as fh:
        reader = csv.DictReader(fh)
        fields = set(reader.fieldnames or ())
        need = {"trial", "kind", "outcome", "duration_s", "success_rate"}
        if not need <= fields:
            raise ValueError(f"{metrics}: missing column(s) {', '.join(sorted(need - fields))}; has {sorted(fields)}")
        rows = []
        for line, r in enumerate(reader, start=2):
            try:
                row = {"trial": int(r["trial"]), "kind": r["kind"], "outcome": r["outcome"],
                       "duration_s": float(r["duration_s"]), "success_rate": _float(r["success_rate"])}
                if "mean_success_duration_s" in fields:
                    row["mean_success_duration_s"] = _float(r["mean_success_duration_s"])
                rows.append(row)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{metrics}, line {line}: {exc}") from exc
    return cfg, rows


def _float(text: str | None) -> float:
    return float(text) if text not in ("", None) else math.nan


def _curve_rows(rows: Sequence[dict[str, Any]], window: int) -> list[dict[str, Any]]:
    """The scoring rows with the mean duration of the last `window` successes (the learner's, when metrics.csv has it)."""
    done: deque[float] = deque(maxlen=window)
    out = []
    for r in rows:
        if r["kind"] != "scoring":
            continue
        if r["outcome"] == "success":
            done.append(r["duration_s"])
        mean = float(np.mean(done)) if done else math.nan
        out.append({**r, "mean_success_duration_s": r.get("mean_success_duration_s", mean)})
    return out


def log_curves(run_dirs: Iterable[str | Path], path: str | Path, *, app_id: str = "imitq") -> Path:
    """Write the success-rate and duration curves of finished runs (folders with metrics.csv) to one .rrd file.

    One series per run, `curves/<setup>/seed<k>/...`, plus the mean over the seeds of each setup,
    `curves/<setup>/mean/success_rate`, over the trials every one of its runs reached. Runs of one setup with
    different gammas (Fig. 3) are told apart as `<setup>_gamma<g>`; two runs of one setup and seed are refused.
    """
    dirs = [Path(d) for d in run_dirs]
    if not dirs:
        raise ValueError("log_curves needs at least one run folder")
    out = Path(path)
    if out.suffix != ".rrd":
        raise ValueError(f"log_curves writes an .rrd file; got {str(out)!r}")
    runs = [(d, *_read_run(d)) for d in dirs]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the folder for {out}: {exc}") from exc
    out = new_recording(out)  # an earlier recording is kept: FileExistsError names it
    gammas: dict[str, set[Any]] = {}
    for _, cfg, _ in runs:
        gammas.setdefault(str(_get(cfg, "setup", "run")), set()).add(_get(cfg, "gamma"))
    curves: list[tuple[str, list[dict[str, Any]]]] = []  # (series prefix, scoring rows) per run
    by_setup: dict[str, list[list[dict[str, Any]]]] = {}
    folders: dict[str, Path] = {}  # series prefix -> the run that named it
    for d, cfg, rows in runs:
        setup = str(_get(cfg, "setup", "run"))
        name = _part(setup if len(gammas[setup]) <= 1 else f"{setup}_gamma{_get(cfg, 'gamma')}")
        seed = f"seed{_get(cfg, 'seed')}" if _get(cfg, "seed") is not None else _part(d.name)
        prefix = f"curves/{name}/{seed}"
        if prefix in folders:  # one series would interleave both runs' trials, and the mean count that seed twice
            raise ValueError(f"runs {folders[prefix]} and {d} are both {name} {seed}: give log_curves one run per setup "
                             "and seed (runs of other options, e.g. presets, in a file of their own)")
        folders[prefix] = d
        scoring = [r for r in _curve_rows(rows, _duration_window(cfg)) if not math.isnan(r["success_rate"])]
        curves.append((prefix, scoring))
        by_setup.setdefault(name, []).append(scoring)
    means: list[tuple[str, np.ndarray, np.ndarray]] = []  # (setup, trials, mean success rate) over 2 seeds or more
    for name, series in by_setup.items():
        n = min(len(s) for s in series)
        if len(series) >= 2 and n > 0:
            means.append((name, np.array([r["trial"] for r in series[0][:n]], dtype=np.int64),
                          np.mean([[r["success_rate"] for r in s[:n]] for s in series], axis=0)))
    blueprint = rrb.Blueprint(curves_blueprint([p for p, _ in curves], means=[f"curves/{m}/mean" for m, _, _ in means],
                                               summaries=False), collapse_panels=True)
    stream = rr.RecordingStream(app_id, recording_id=str(uuid.uuid5(uuid.NAMESPACE_URL, f"curves:{out.resolve()}")))
    stream.set_log_time_enabled(False)
    with atomic.replacing(out) as tmp:  # the blueprint first, and the file whole or not at all
        stream.save(tmp, default_blueprint=blueprint)
        for prefix, scoring in curves:
            label = prefix.removeprefix("curves/").replace("/", " ")
            for metric in ("success_rate", "duration_s"):
                stream.log(f"{prefix}/{metric}", rr.SeriesLines(names=label), static=True)
            _send_curves(stream, prefix, scoring)
        for name, trials, mean in means:
            stream.log(f"curves/{name}/mean/success_rate", rr.SeriesLines(names=f"{name} mean", widths=3.0), static=True)
            stream.send_columns(f"curves/{name}/mean/success_rate", indexes=[rr.TimeColumn("trial", sequence=trials)],
                                columns=rr.Scalars.columns(scalars=mean))
        stream.flush()
        stream.disconnect()  # writes the footer before the file is renamed into place
    return out
