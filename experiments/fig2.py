"""Fig. 2 of the paper (setups i-iv at gamma 0.98) on held-out seeds, and the README's results table for it.

    python experiments/fig2.py --teacher-data logs/teacher       # the README's rows: 10 seeds (100-109) x 200 trials
    python experiments/fig2.py --seeds 3 --trials 40 --jobs 1    # a smaller check

It runs `imitq reproduce --setups i ii iii iv --gammas --first-seed 100` with the given size into OUT (finished runs
are skipped, so it continues where it stopped), then prints the table of `experiments/table.py`.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from table import rows  # noqa: E402


def main(argv: list[str] | None = None, setups=("i", "ii", "iii", "iv"), gammas=(), name: str = "fig2",
         doc: str = __doc__) -> int:
    """The figure's runs and table; `doc` is the calling script's docstring, whose first line is its --help."""
    from imitq.flags import Parser
    from robosapien_io.args import ENV_SEED, int_at_least

    p = Parser(prog=f"python experiments/{name}.py", description=doc.split("\n")[0])
    # checked as `imitq reproduce` checks them, so a bad value is this script's one line
    p.add_argument("--seeds", type=int_at_least(1), default=10)
    p.add_argument("--first-seed", type=ENV_SEED, default=100)
    p.add_argument("--trials", type=int_at_least(1), default=200)
    p.add_argument("--jobs", type=int_at_least(1), default=2)
    p.add_argument("--setups", nargs="+", default=list(setups))
    p.add_argument("--teacher-data", default=None)
    p.add_argument("--out", default=f"logs/{name}")
    a = p.parse_args(argv)
    from imitq.cli import main as imitq

    argv = ["-q", "reproduce", "--out", a.out, "--seeds", str(a.seeds), "--first-seed", str(a.first_seed),
            "--trials", str(a.trials), "--jobs", str(a.jobs), "--setups", *a.setups, "--gammas", *map(str, gammas)]
    if a.teacher_data:
        argv += ["--teacher-data", a.teacher_data]
    code = imitq(argv)
    if code:
        return code
    # This grid's runs only, named as imitq.reproduce names them: OUT/runs may hold other grids' runs too (another
    # --seeds or --setups into the same --out), which the table had counted in.
    from imitq.cli_world import soccer_state_spec
    from imitq.reproduce import grid_jobs

    jobs = grid_jobs(Path(a.out), soccer_state_spec().to_json(), "", setups=tuple(a.setups), gammas=tuple(gammas),
                     seeds=a.seeds, first_seed=a.first_seed, trials=a.trials)
    print("\n".join(rows(sorted(Path(j["run_dir"]) for j in jobs))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
