"""Exact Jacobians along a trajectory, and all multi-step products (``fepg.systems``).

Target (the PGSD paper's §IV-A set-up): for a 500-step trajectory of
the two-link arm (one 4 s lap of the reference at dt = 0.008 s), the one-step
Jacobians ``A_t, B_t`` (one mapped CasADi call) and all ``H = 5`` products
``∂s_{t'}/∂u_t`` (numpy ``matmul`` over all t per horizon step) in < 50 ms.

The trajectory is a noisy closed-loop rollout of :func:`fepg.sde.simulate`
(PD + inverse-dynamics feedforward), so the states are realistic. Also timed,
for information: the car with H = 25 over 500 steps (10 s), and the first
call for a new trajectory length (which builds the mapped Function once).

Run:  python benchmarks/bench_jacobians.py            (best of 20 rounds, a few seconds)
      python benchmarks/bench_jacobians.py --quick    (best of 3)
"""

from __future__ import annotations

import argparse
import platform
import time

import casadi
import numpy as np

from fepg.sde import simulate
from fepg.systems import LissajousPath, RCCar, TwoLinkArm, joint_reference, multi_step_jacobians

N_STEPS = 500
TARGET_S = 0.050


def arm_trajectory(arm: TwoLinkArm):
    ref = joint_reference(arm, LissajousPath(), arm.dt * np.arange(N_STEPS))
    tau_ff = arm.inverse_dynamics(ref.q, ref.qd, ref.qdd)

    def policy(t, s):
        i = min(round(t / arm.dt), N_STEPS - 1)
        return tau_ff[i] + 40.0 * (ref.q[i] - s[:, :2]) + 8.0 * (ref.qd[i] - s[:, 2:])

    paths = simulate(
        arm.sde(), ref.states[0], arm.dt * np.arange(N_STEPS + 1), 1, seed=0, policy=policy
    )
    return paths.x[0, :-1], paths.u[0], arm.xi_from_dw(paths.dW[0])


def car_trajectory(car: RCCar):
    t = car.dt * np.arange(N_STEPS)
    rng = np.random.default_rng(0)
    u = car.feedforward(t) + rng.normal(0, 0.02, (N_STEPS, 2))
    xi = rng.normal(size=(N_STEPS, 3))
    e = car.rollout(np.zeros(6), u, xi)
    return e[:-1], u, xi


def best_of(fn, rounds: int) -> float:
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="best of 3 instead of 20")
    args = parser.parse_args()
    rounds = 3 if args.quick else 20
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, casadi {casadi.__version__}"
    )

    arm = TwoLinkArm()
    s, u, xi = arm_trajectory(arm)
    t0 = time.perf_counter()
    arm.jacobians(s, u, xi)
    first = time.perf_counter() - t0

    def arm_all():
        a, b = arm.jacobians(s, u, xi)
        return multi_step_jacobians(a, b, 5)

    t_jac = best_of(lambda: arm.jacobians(s, u, xi), rounds)
    t_all = best_of(arm_all, rounds)
    prods = arm_all()
    print(
        f"arm, T = {N_STEPS}, H = 5: one-step A, B {1e3 * t_jac:.2f} ms; with all products "
        f"{prods.shape} {1e3 * t_all:.2f} ms (first call incl. building the map "
        f"{1e3 * first:.2f} ms); target < {1e3 * TARGET_S:.0f} ms: "
        f"{'met' if t_all < TARGET_S else 'NOT met'}"
    )

    car = RCCar()
    e, uc, xic = car_trajectory(car)

    def car_all():
        a, b = car.jacobians(e, uc, xic)
        return multi_step_jacobians(a, b, 25)

    t_car = best_of(car_all, rounds)
    print(f"car, T = {N_STEPS}, H = 25: A, B and all products {1e3 * t_car:.2f} ms")


if __name__ == "__main__":
    main()
