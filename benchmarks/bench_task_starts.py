"""What the arm and car tasks start from: the figures behind the feature and PD choices.

Prints (no timing, so the numbers do not depend on the machine):

- arm (``fepg.tasks.ArmFeatures``): the rms residual of the least-squares fit of the
  inverse-dynamics feedforward torque on the acceleration feature plus each choice of
  extra terms (why the default is a bias rather than the paper's sine), and the range of
  the PD start θ₀;
- car (``fepg.tasks.CarFeatures``): how the PD controller θ₀ tracks the figure eight
  (rms of e_lat, e_lon, e_ψ and the mean e_lon on the third lap, seed 0), and the range of
  θ₀'s non-zero entries.

Run: ``python benchmarks/bench_task_starts.py`` (a few seconds).
"""

from __future__ import annotations

import numpy as np

from fepg.tasks import arm_tracking, car_tracking


def arm_report() -> None:
    print("== arm: least-squares feedforward on [acc_scale q̈*, extra terms] ==")
    for terms in (("sin",), ("bias",), ("bias", "sin", "cos")):
        task = arm_tracking("pd+ff", terms=terms)
        feat = task.features
        times = task.dt * np.arange(task.lap_steps)
        ff = task.feedforward(times)
        extra = feat(times, np.asarray(feat.targets(times)))[:, 4:]  # rows 4..: q̈*, extras
        fit = extra @ task.theta0[4:]
        rms = float(np.sqrt(np.mean((fit - ff) ** 2)))
        print(f"terms {terms!s:26}: rms residual {rms:6.2f} N m")
    theta = arm_tracking("pd").theta0
    print(f"PD start θ₀ (pure PD) entries in [{theta.min():.2f}, {theta.max():.2f}]")
    theta = arm_tracking("pd+ff").theta0
    print(f"PD + feedforward θ₀ entries in [{theta.min():.2f}, {theta.max():.2f}]")


def car_report() -> None:
    print("\n== car: the PD start on the figure eight (seed 0, third lap) ==")
    task = car_tracking()
    lap = task.lap_steps
    traj = task.rollout(task.theta0, 3 * lap, seed=0)
    third = traj.states[2 * lap : 3 * lap]
    rms = np.sqrt(np.mean(third**2, axis=0))
    print(f"rms e_lon {100 * rms[0]:.2f} cm, e_lat {100 * rms[1]:.2f} cm, e_ψ {rms[2]:.3f} rad")
    print(f"mean e_lon {100 * third[:, 0].mean():.2f} cm (negative: behind the reference)")
    tracking = task.step_costs(traj.states, traj.controls, tracking=True)[2 * lap :].mean()
    print(f"mean tracking cost per step on the third lap {tracking:.3g}")
    free = task.theta0[task.mask]
    nz = free[free != 0]
    print(f"PD θ₀ non-zero entries in [{nz.min():.3f}, {nz.max():.3f}] ({nz.size} of {free.size})")


if __name__ == "__main__":
    arm_report()
    car_report()
