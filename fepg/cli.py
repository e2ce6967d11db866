"""Command line: ``fepg demo`` simulates a Merton jump diffusion and checks it.

The demo is the toolkit's smoke run: it simulates K paths of geometric Brownian
motion with log-normal jumps with the jump-adapted Euler scheme, compares the
sample mean of x_T with the closed form, and writes a plot and a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fepg.sde import JumpDiffusion, PoissonJumps, simulate


def merton_model(a: float, b: float, rate: float, mu_j: float, sigma_j: float) -> JumpDiffusion:
    """dx = a x dt + b x dw + x (Y - 1) dP, log Y ~ N(mu_j, sigma_j²), P of intensity ``rate``."""
    jumps = PoissonJumps(
        [rate],
        lambda t, x, y: x[:, :, None] * (y[:, None, :] - 1.0),
        marks=lambda rng, size: rng.lognormal(mu_j, sigma_j, size),
    )
    return JumpDiffusion(
        lambda t, x: a * x,
        lambda t, x: b * x,
        jumps,
        noise="diagonal",
        diffusion_derivative=lambda t, x: np.full_like(x, b),
        name="merton",
    )


def run_demo(out: Path, n_paths: int, n_steps: int, seed: int) -> dict:
    """Simulate, check against the closed form, write ``demo.png`` and ``summary.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b, rate, mu_j, sigma_j, horizon, x0 = 0.05, 0.2, 2.0, -0.1, 0.15, 1.0, 1.0
    model = merton_model(a, b, rate, mu_j, sigma_j)
    t = np.linspace(0.0, horizon, n_steps + 1)
    start = time.perf_counter()
    paths = simulate(model, [x0], t, n_paths, seed=seed, method="jump_adapted_euler")
    elapsed = time.perf_counter() - start

    x_t = paths.x[:, -1, 0]
    mean_y = np.exp(mu_j + 0.5 * sigma_j**2)
    exact_mean = x0 * np.exp(a * horizon + rate * horizon * (mean_y - 1.0))
    std_err = x_t.std(ddof=1) / np.sqrt(n_paths)
    # exact solution from the same Brownian path and jump marks
    ev = paths.noise.events
    log_jumps = np.zeros(n_paths)
    np.add.at(log_jumps, ev.path, np.log(ev.mark))
    exact_paths = x0 * np.exp((a - b**2 / 2) * horizon + b * paths.dW[:, :, 0].sum(1) + log_jumps)
    summary = {
        "model": "Merton jump diffusion, jump-adapted Euler",
        "parameters": {
            "a": a,
            "b": b,
            "rate": rate,
            "mu_j": mu_j,
            "sigma_j": sigma_j,
            "T": horizon,
            "x0": x0,
        },
        "n_paths": n_paths,
        "n_steps": n_steps,
        "seed": seed,
        "seconds": round(elapsed, 4),
        "mean_x_T": float(x_t.mean()),
        "exact_mean_x_T": float(exact_mean),
        "standard_error": float(std_err),
        "z_score": float((x_t.mean() - exact_mean) / std_err),
        "strong_error_vs_exact": float(np.mean(np.abs(x_t - exact_paths))),
        "jumps": len(ev),
        "expected_jumps": rate * horizon * n_paths,
    }

    out.mkdir(parents=True, exist_ok=True)
    fig, (ax_paths, ax_hist) = plt.subplots(1, 2, figsize=(10, 4))
    for i in range(min(20, n_paths)):
        ax_paths.plot(paths.t, paths.x[i, :, 0], lw=0.8)
    ax_paths.set(xlabel="t", ylabel="x", title="sample paths (jumps at exact times)")
    ax_hist.hist(x_t, bins=80, density=True, alpha=0.7, label="x_T")
    ax_hist.axvline(exact_mean, color="k", ls="--", label="E[x_T], closed form")
    ax_hist.axvline(x_t.mean(), color="r", ls=":", label="sample mean")
    ax_hist.set(xlabel="x_T", title=f"{n_paths} paths")
    ax_hist.legend()
    fig.tight_layout()
    fig.savefig(out / "demo.png", dpi=120)
    plt.close(fig)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fepg`` command."""
    parser = argparse.ArgumentParser(prog="fepg", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command")
    demo = sub.add_parser("demo", help="simulate a Merton jump diffusion; write plot and summary")
    demo.add_argument("--out", type=Path, default=Path("fepg-output"), help="output folder")
    demo.add_argument("--paths", type=int, default=20000, help="number of paths K")
    demo.add_argument("--steps", type=int, default=200, help="number of time steps N")
    demo.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["demo", *(argv or [])])
    if args.paths < 2 or args.steps < 1:
        parser.error("--paths must be >= 2 and --steps >= 1")
    summary = run_demo(args.out, args.paths, args.steps, args.seed)
    print(json.dumps(summary, indent=2))
    print(f"wrote {args.out / 'demo.png'} and {args.out / 'summary.json'}")
    ok = abs(summary["z_score"]) < 4
    print(
        "E[x_T] matches the closed form within 4 standard errors"
        if ok
        else "WARNING: E[x_T] is more than 4 standard errors from the closed form"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
