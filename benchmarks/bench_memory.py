"""Peak memory and wall time of a large chunked ``fepg.sde.simulate`` run.

Default: 10^6 paths x 1000 Euler steps of the 3-d OU model of ``bench_sde.py``
(``dx = -A x dt + C dw``, C additive), with ``save_at="final"``,
``record_noise=False``, ``chunk_size=16384`` (16 x BLOCK_PATHS) and a running
cost ``accumulate={"cost": lambda s: (s.x**2).sum(axis=1) * s.dt}``.

Memory is reported two ways:

- ``resource.getrusage(RUSAGE_SELF).ru_maxrss``: peak resident set size of the
  whole process (interpreter, numpy, BLAS buffers included), in MiB, with the
  value just before the run as baseline;
- ``tracemalloc`` peak: the largest total of live traced allocations during the
  run, which includes numpy array buffers (numpy reports them to tracemalloc).
  Disable with ``--no-tracemalloc`` (it adds a small overhead to Python
  allocations; timings are quoted with it on unless stated).

Afterwards a small case (default 5000 paths x 200 steps) checks that chunked
results equal the unchunked ones bit for bit for the same seed.

Run:  python benchmarks/bench_memory.py                          (~3 min on 2 cores)
      python benchmarks/bench_memory.py --paths 65536 --steps 200  (quick)
"""

from __future__ import annotations

import argparse
import datetime
import os
import resource
import time
import tracemalloc

import numpy as np

# the same model as bench_sde.py (this directory is on sys.path when run as a script)
from bench_sde import ENV_VARS, X0, C, drift, source_fingerprint

import fepg.sde as fs
from fepg.sde import JumpDiffusion, simulate

SEED = 2024
MIB = 2**20

MODEL = JumpDiffusion(drift, C, noise="additive", name="OU additive")
ACCUMULATE = {"cost": lambda s: (s.x**2).sum(axis=1) * s.dt}


def maxrss_mib() -> float:
    """Peak RSS of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run(n_paths: int, n_steps: int, chunk_size: int | None, **kw) -> fs.Paths:
    t = np.linspace(0.0, 1.0, n_steps + 1)
    return simulate(
        MODEL,
        X0,
        t,
        n_paths,
        seed=SEED,
        method="euler",
        chunk_size=chunk_size,
        **kw,
    )


def big_run(n_paths: int, n_steps: int, chunk_size: int, trace: bool) -> None:
    m = 3
    chunk = min(chunk_size, n_paths)
    dw_chunk = chunk * n_steps * m * 8
    out_bytes = n_paths * (3 + 1) * 8
    print(f"== {n_paths} paths x {n_steps} steps, chunk_size = {chunk_size} ==")
    print('save_at="final", record_noise=False, accumulate={"cost": (x**2).sum(1) dt}')
    print(f"dW of one chunk (chunk x N x m x 8 B) : {dw_chunk / MIB:9.1f} MiB")
    print(f"returned arrays (x final + cost)      : {out_bytes / MIB:9.1f} MiB")
    base = maxrss_mib()
    if trace:
        tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    paths = run(
        n_paths,
        n_steps,
        chunk_size,
        save_at="final",
        record_noise=False,
        accumulate=ACCUMULATE,
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if trace:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    peak_rss = maxrss_mib()
    assert paths.x.shape == (n_paths, 1, 3) and paths.totals["cost"].shape == (n_paths,)
    assert np.all(np.isfinite(paths.x)) and np.all(np.isfinite(paths.totals["cost"]))
    print(f"wall time                             : {wall:9.1f} s")
    print(f"  process CPU time                    : {cpu:9.1f} s")
    per = wall / (n_paths * n_steps) * 1e9
    print(f"  per path-step                       : {per:9.2f} ns")
    print(f"ru_maxrss before run                  : {base:9.1f} MiB")
    print(f"ru_maxrss after run (process peak)    : {peak_rss:9.1f} MiB")
    print(f"  growth during the run               : {peak_rss - base:9.1f} MiB")
    if trace:
        print(f"tracemalloc peak during the run       : {peak / MIB:9.1f} MiB")
        print(f"  = {peak / dw_chunk:.2f} x the dW of one chunk")
    else:
        print("tracemalloc                           :  disabled (--no-tracemalloc)")
    print(f"mean final x = {paths.x[:, -1].mean(axis=0).round(5).tolist()}")
    print(f"mean cost    = {paths.totals['cost'].mean():.6f}")
    print()


def profile_one_chunk(chunk_size: int, n_steps: int) -> None:
    """cProfile of one chunk of the big run (same settings), top entries by own time."""
    import cProfile
    import io
    import pstats

    kw = {"save_at": "final", "record_noise": False, "accumulate": ACCUMULATE}
    print(f"== cProfile of one chunk: {chunk_size} paths x {n_steps} steps ==")
    prof = cProfile.Profile()
    prof.enable()
    run(chunk_size, n_steps, chunk_size, **kw)
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
    lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
    print("\n".join(lines[2:]))
    print()


def verify_chunking(n_paths: int, n_steps: int) -> None:
    """Chunked runs equal the unchunked run exactly (same seed)."""
    print(f"== chunked == unchunked, {n_paths} paths x {n_steps} steps, seed {SEED} ==")
    for kw in (
        {"save_at": "final", "record_noise": False, "accumulate": ACCUMULATE},
        {"save_at": "all", "record_noise": True, "accumulate": ACCUMULATE},
    ):
        ref = run(n_paths, n_steps, None, **kw)
        for chunk in (2 * fs.BLOCK_PATHS, 1000):
            got = run(n_paths, n_steps, chunk, **kw)
            assert np.array_equal(got.x, ref.x), (kw["save_at"], chunk)
            assert np.array_equal(got.totals["cost"], ref.totals["cost"]), (kw["save_at"], chunk)
            if kw["record_noise"]:
                assert np.array_equal(got.dW, ref.dW), chunk
            what = "x, cost" + (", dW" if kw["record_noise"] else "")
            print(
                f'save_at="{kw["save_at"]}", record_noise={kw["record_noise"]}, '
                f"chunk_size={chunk}: {what} bitwise equal: OK"
            )
    print()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--paths", type=int, default=10**6, help="number of paths (default 10^6)")
    ap.add_argument("--steps", type=int, default=1000, help="number of steps (default 1000)")
    ap.add_argument("--chunk-size", type=int, default=16 * fs.BLOCK_PATHS, help="default 16384")
    ap.add_argument("--no-tracemalloc", action="store_true", help="measure ru_maxrss only")
    ap.add_argument("--profile", action="store_true", help="also cProfile one chunk")
    ap.add_argument("--verify-paths", type=int, default=5000)
    ap.add_argument("--verify-steps", type=int, default=200)
    args = ap.parse_args(argv)

    print(f"date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"cpus: {os.cpu_count()}, numpy {np.__version__}, BLOCK_PATHS {fs.BLOCK_PATHS}")
    print(f"fepg/sde source: {source_fingerprint()}")
    for var in ENV_VARS:
        print(f"{var}: {os.environ.get(var, '<not set>')}")
    if args.chunk_size % fs.BLOCK_PATHS:
        print(f"note: chunk_size {args.chunk_size} is not a multiple of BLOCK_PATHS")
    print()
    print(f"load average before: {os.getloadavg()}")
    big_run(args.paths, args.steps, args.chunk_size, trace=not args.no_tracemalloc)
    print(f"load average after : {os.getloadavg()}")
    verify_chunking(args.verify_paths, args.verify_steps)
    if args.profile:
        profile_one_chunk(args.chunk_size, args.steps)


if __name__ == "__main__":
    main()
