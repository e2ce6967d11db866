"""Time code paths of two fepg trees, interleaved: a change's cost in one run.

Usage:  python benchmarks/before_after/time_paths.py BEFORE_TREE AFTER_TREE [--rounds 7]

Each round runs every case once in each tree (alternating which goes first), each in a
fresh subprocess with the tree first on ``sys.path``; a case's figure is its best time
over rounds, so the machine's drift (2-4x from day to day here) cancels in the ratio.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CASES = {
    "filter rollout K=1": "p = PointAttractor(10, exploration=None); f = lambda: p.rollout(t, 1)",
    "filter rollout K=1000, σ=50": "p = PointAttractor(10, exploration=50.0); "
    "f = lambda: p.rollout(t, 1000, seed=0)",
    "simulate step by step K=10": "p = PointAttractor(10, exploration=50.0); "
    "f = lambda: p.rollout(t, 10, seed=0, use_filter=False)",
    "batch of 1000 θ_i": "p = PointAttractor(10); th = np.ones((1000, 10)); "
    "f = lambda: p.deterministic_states_batch(t, th)",
    "via-point rollouts+score": "task = via_point_task(); th = np.ones(10); "
    "f = lambda: task.rollouts(th, 0)",
    "via-point noiseless cost": "task = via_point_task(); th = np.ones(10); "
    "f = lambda: task.noiseless_cost(th)",
    "rhythmic noiseless cost": "task = rhythmic_task(); th = np.ones(task.n_params); "
    "f = lambda: task.noiseless_cost(th)",
    "via-point free energy, line search": "from fepg.train import train, LineSearch; "
    "from fepg.gradients import FreeEnergy; task = via_point_task(); "
    "f = lambda: train(FreeEnergy(), task, np.zeros(10), max_rollouts=100, seed=0)",
    "via-point PI^BB 200 rollouts": "from fepg.train import PIBB, optimize; "
    "task = via_point_task(); "
    "f = lambda: optimize(PIBB(np.zeros(10), 300.0, seed=0), task, max_rollouts=200, seed=0)",
    "arm true gradient 300 steps": "from fepg.tasks import arm_tracking; "
    "from fepg.train import RecedingHorizon, run_online; arm = arm_tracking('pd'); "
    "f = lambda: run_online(RecedingHorizon(arm.model_gradient(), step_size=100.0), arm, "
    "arm.theta0, n_steps=300, seed=0)",
    "harness job (PI^BB, via point)": "from fepg.harness import run_job, CHOSEN; "
    "f = lambda: run_job(('pibb', 'via-point', 0, CHOSEN['pibb', 'via-point'], 200))",
}

SNIPPET = """
import sys, time, json
sys.path.insert(0, {tree!r})
import numpy as np
from fepg.primitives import PointAttractor
from fepg.tasks import via_point_task, rhythmic_task
t = np.linspace(0.0, 1.0, 1001)
{setup}
f()
n, tic = 0, time.perf_counter()
while time.perf_counter() - tic < 0.3:
    f(); n += 1
best = float("inf")
for _ in range(5):
    tic = time.perf_counter()
    for _ in range(max(1, n // 5)):
        f()
    best = min(best, (time.perf_counter() - tic) / max(1, n // 5))
print(json.dumps(best))
"""


def run(tree: str, setup: str) -> float:
    code = SNIPPET.format(tree=tree, setup=setup)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--cases", default="", help="comma-separated substrings of case names")
    args = ap.parse_args()
    wanted = [w for w in args.cases.split(",") if w]
    cases = {c: s for c, s in CASES.items() if not wanted or any(w in c for w in wanted)}
    best = {(c, w): float("inf") for c in cases for w in ("before", "after")}
    for r in range(args.rounds):
        for case, setup in cases.items():
            order = ("before", "after") if r % 2 == 0 else ("after", "before")
            for which in order:
                tree = args.before if which == "before" else args.after
                best[case, which] = min(best[case, which], run(tree, setup))
    print(f"{'case':32s} {'before':>12s} {'after':>12s} {'after/before':>13s}")
    for case in cases:
        b, a = best[case, "before"], best[case, "after"]
        print(f"{case:32s} {b * 1e6:10.1f}us {a * 1e6:10.1f}us {a / b:12.2f}x")


if __name__ == "__main__":
    main()
