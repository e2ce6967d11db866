"""Command line: ``fepg list``, ``fepg run TASK``, ``fepg compare TASK`` and ``fepg demo``.

- ``fepg list``: the tasks and the methods that apply to each (the first is the default).
- ``fepg run TASK [--method M] [--seed S] [--rollouts B | --steps N] [--out DIR]
  [--workers W | --scheduler ADDRESS] [--resume]``: trains, writes ``curve.png``,
  ``trajectories.png``, ``history.json``, ``history.csv`` and ``theta.npz`` to DIR and
  prints a summary; ``--resume`` continues the run's ``checkpoint.npz`` in DIR to the
  budget given, as if uninterrupted (every method; cmaes by replaying its generations).
  TASK may be a user's task factory, ``module:function``, ``file.py:function`` or
  ``file.py`` (its ``task``), run by :func:`fepg.train.optimize` with any method whose
  requests the task answers, each method's own settings changed with ``--set KEY=VALUE``
  (:mod:`fepg.cli._user_problem`).
- ``fepg compare TASK --methods A,B --seeds N``: the family harness (:mod:`fepg.harness`)
  with its tuned settings; writes ``table.md``, ``table.csv`` and ``curves.png``.
- ``fepg demo``: the tour (a jump diffusion against its closed form, the two primitive tasks).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import Parser, UsageError, count, writable_folder
from ._compare import compare_command
from ._demo import add_demo, run_demo_command
from ._run import resumable, run_command
from ._tasks import COMPARE_TASKS, RECIPES, TASKS
from ._user_methods import USER_BUDGET
from ._user_problem import user_listing
from ._user_task import is_task_spec

__all__ = ["main"]

_DEBUG = {
    "action": "store_true",
    "default": argparse.SUPPRESS,
    "help": "show the full traceback when a run fails",
}


def _task(text: str) -> str:
    if text not in TASKS and not is_task_spec(text):
        raise argparse.ArgumentTypeError(
            f"unknown task {text!r}; tasks: {', '.join(TASKS)}, or a task factory of your own "
            "(module:function, file.py:function or file.py)"
        )
    return text


_SET_HELP = (
    "on a user task, a setting of the method (repeatable): KEY=VALUE, VALUE true/false, "
    "none, a number, numbers separated by commas or text; each method's own defaults "
    "otherwise (exploration 1); an unknown KEY is refused with the valid ones"
)


def _parser() -> Parser:
    parser = Parser(prog="fepg", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback when a run fails"
    )
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    listing = sub.add_parser("list", help="the tasks and the methods of each")
    listing.add_argument("--debug", **_DEBUG)
    run = sub.add_parser("run", help="train one method on one task; plots, history, θ")
    run.add_argument(
        "task",
        type=_task,
        metavar="TASK",
        help=f"one of {', '.join(TASKS)}, or your own task factory: module:function, "
        "file.py:function or file.py (its function task), called with no argument",
    )
    run.add_argument(
        "--method",
        metavar="M",
        help="a method of the task (fepg list); on a user task any whose requests it answers",
    )
    run.add_argument("--set", action="append", metavar="KEY=VALUE", dest="set", help=_SET_HELP)
    compare = sub.add_parser("compare", help="the family harness on one task: table, curves")
    compare.add_argument(
        "task",
        type=_task,
        metavar="TASK",
        help=f"one of {', '.join(COMPARE_TASKS)} (the tuned settings), or your own task "
        "factory (module:function, file.py:function or file.py): each method's own defaults, "
        f"budget {USER_BUDGET} rollouts unless --rollouts",
    )
    compare.add_argument("--methods", metavar="A,B,C", help="methods (default: all of the task)")
    compare.add_argument("--seeds", type=count(1), default=10, help="seeds 0..N-1 (default 10)")
    for name, p, default in (("run", run, "fepg-run"), ("compare", compare, "fepg-compare")):
        if name == "run":
            p.add_argument("--seed", type=count(0), default=0, help="random seed (>= 0)")
        budget = p.add_mutually_exclusive_group()
        budget.add_argument(
            "--rollouts",
            type=count(1),
            metavar="B",
            help="budget in rollouts (episodes on the arm, trials for jump"
            + (f"; default {USER_BUDGET} on a user task)" if name == "run" else ")"),
        )
        budget.add_argument(
            "--steps", type=count(1), metavar="N", help="budget in system steps (arm, car)"
        )
        p.add_argument(
            "--out",
            type=writable_folder,
            default=Path(default),
            metavar="DIR",
            help=f"output folder (default {default})",
        )
        where = p.add_mutually_exclusive_group()
        where.add_argument(
            "--workers", type=count(1), default=1, metavar="W", help="a process pool of W workers"
        )
        where.add_argument(
            "--scheduler",
            metavar="ADDRESS",
            help="a Dask cluster: distributed.Client(ADDRESS).get_executor()",
        )
        if name == "run":
            p.add_argument(
                "--resume",
                action="store_true",
                help="continue the checkpoint in DIR to this budget, as if uninterrupted",
            )
        p.add_argument("--debug", **_DEBUG)
    add_demo(sub)
    sub.choices["demo"].add_argument("--debug", **_DEBUG)
    return parser


def list_command(args: argparse.Namespace) -> int:
    """Print the tasks and the methods that apply to each (the default first), and how
    ``fepg run`` takes a task factory of the user's.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0.
    """
    for task, about in TASKS.items():
        print(f"{task}: {about}")
        for i, (slug, recipe) in enumerate(RECIPES[task].items()):
            default = " [default]" if i == 0 else ""
            resume = ", --resume" if resumable(recipe) else ""
            print(f"  {slug}{default}: {recipe.about}; {recipe.budget} {recipe.unit}{resume}")
        if task in COMPARE_TASKS:
            print(f"  (fepg compare {task}: the harness's methods with their tuned settings)")
    print("\n".join(user_listing()))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fepg`` command.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (``sys.argv[1:]`` by default); ``demo`` is the default command.

    Returns
    -------
    int
        The exit status: 0 done, 1 the run failed (one line on stderr; the traceback
        with ``--debug``) or the demo's check missed, 2 bad arguments, 130 interrupted.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    debug_first = argv[:1] == ["--debug"]
    rest = argv[1:] if debug_first else argv
    if not rest or (rest[0].startswith("-") and rest[0] not in ("-h", "--help")):
        rest = ["demo", *rest]  # the demo is the default command
    parser = _parser()
    args = parser.parse_args(["--debug", *rest] if debug_first else rest)
    commands = {
        "list": list_command,
        "run": run_command,
        "compare": compare_command,
        "demo": run_demo_command,
    }
    try:
        return commands[args.command](args)
    except UsageError as exc:
        sub = parser._subparsers._group_actions[0].choices[args.command]
        sub.error(str(exc))
    except KeyboardInterrupt:
        print("fepg: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug:
            raise
        message = " ".join(str(exc).split())  # one line, whatever the exception says
        print(
            f"fepg: error: {type(exc).__name__}: {message} (rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
