"""Draw the family harness's curves from the recorded settings, without tuning again.

Re-runs the evaluation of ``bench_family.py`` — ``fepg.harness.CHOSEN`` on the evaluation
seeds with the full budgets — and writes ``family_<task>.png``. Every job seeds itself, so
these are the evaluation runs of the recorded report, bit for bit; what it spares is the
tuning (about 5/6 of a full run).

Run:  python benchmarks/plot_family.py --jobs 2 --plot benchmarks/results
"""

from __future__ import annotations

import argparse
import pathlib

from fepg.harness import BUDGETS, CHOSEN, EVAL_SEEDS, TASKS, evaluate, make_executor, plot


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--jobs", type=int, default=1, help="processes (1: serial)")
    parser.add_argument("--plot", metavar="DIR", required=True, help="write the figures there")
    args = parser.parse_args(argv)
    executor, release = make_executor(args.jobs, None)
    try:
        runs = evaluate(dict(CHOSEN), EVAL_SEEDS, BUDGETS, executor)
    finally:
        release()
    for path in plot(runs, BUDGETS, pathlib.Path(args.plot), TASKS):
        print(f"plot: {path}")


if __name__ == "__main__":
    main()
