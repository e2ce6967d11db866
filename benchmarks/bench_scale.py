"""Speed-up of ``fepg.sde.simulate`` on 2 worker processes, and its memory.

10^6 paths x 1000 Euler steps of the 3-d OU model of ``bench_sde.py`` (``dx = -A x dt +
C dw``, C additive), ``save_at="final"``, ``record_noise=False``, ``chunk_size=16384``
(16 x BLOCK_PATHS: 62 chunks) and the running cost of ``bench_memory.py``
(``accumulate={"cost": (x**2).sum(1) dt}``), the same seed, three ways:

- serial: ``executor=None`` (the chunks one after the other in this process) on one
  thread, ``background_draw=False``: the reference of the speed-up;
- serial as it comes: simulate's default draws each chunk's increments on a second
  thread while it integrates, so it uses up to two cores too (the workers below draw
  on their own thread, the default with an executor);
- process pool: ``executor=ProcessPoolExecutor(2)``, started and warmed before timing;
- Dask: ``executor=distributed.Client(LocalCluster(n_workers=2, threads_per_worker=1))
  .get_executor()`` (when ``distributed`` is installed; ``--no-dask`` skips it), as it comes
  and with ``distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_`` = 32 MiB (Dask's
  ``MALLOC_TRIM_THRESHOLD_`` turns glibc's adaptive mmap threshold off in its workers, so
  each step's temporaries of more than 128 KiB are mapped and faulted in anew).

Rounds are interleaved (serial, pool, Dask, serial, ...) so a slow phase of the shared
machine hits every case; the speed-up is best serial / best parallel. Every run's final
states and costs are checked bit for bit against the first serial run. Target: >= 1.7x
with 2 workers. BLAS is pinned to one thread (OPENBLAS_NUM_THREADS=1, ...) so that two
workers do not fight over the cores.

Memory, in untimed runs after the timing: the serial run's tracemalloc peak in units of
the dW of one chunk (as ``bench_memory.py``), and with the pool, the peak RSS of the
largest worker (``RUSAGE_CHILDREN`` after the pool is shut down) above the parent's RSS
before it forked, and this process's tracemalloc peak (what travels back: O(K)).

Run:  python benchmarks/bench_scale.py                   (~5-15 min on 2 busy cores)
      python benchmarks/bench_scale.py --paths 65536 --steps 200 --repeats 1  (quick)
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import logging  # noqa: E402
import pathlib  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402

import numpy as np  # noqa: E402
from _common import cpu_model, now, source_fingerprint  # noqa: E402
from bench_sde import ENV_VARS, X0, C, drift  # noqa: E402

import fepg.sde as fs  # noqa: E402
from fepg.sde import JumpDiffusion, simulate  # noqa: E402

SEED = 2024
MIB = 2**20
TARGET = 1.7
DEFAULT_OUT = pathlib.Path(__file__).parent / "results" / "bench_scale.txt"
MODEL = JumpDiffusion(drift, C, noise="additive", name="OU additive")
ACCUMULATE = {"cost": lambda s: (s.x**2).sum(axis=1) * s.dt}
PRE_SPAWN = "distributed.nanny.pre-spawn-environ"


SERIAL = "serial, one thread"
SERIAL_DEFAULT = "serial, draw thread (default)"


def run(n_paths, n_steps, chunk_size, executor=None, background_draw=None):
    t = np.linspace(0.0, 1.0, n_steps + 1)
    return simulate(MODEL, X0, t, n_paths, seed=SEED, save_at="final", record_noise=False,
                    accumulate=ACCUMULATE, chunk_size=chunk_size, executor=executor,
                    progress=False, background_draw=background_draw)  # fmt: skip


def maxrss_mib(who=resource.RUSAGE_SELF) -> float:
    return resource.getrusage(who).ru_maxrss / 1024  # Linux: KiB


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def cpu_seconds(executor, client=None) -> float:
    """CPU time (user + system) so far of this process and the executor's workers
    (``client``: the Dask client whose workers run ``executor``'s tasks)."""
    total = time.process_time()
    if isinstance(executor, ProcessPoolExecutor):
        tick = os.sysconf("SC_CLK_TCK")
        for pid in list(executor._processes):  # the pool's worker pids
            with open(f"/proc/{pid}/stat", encoding="ascii") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    elif client is not None:
        total += sum(client.run(time.process_time).values())
    return total


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--paths", type=int, default=10**6)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--chunk-size", type=int, default=16 * fs.BLOCK_PATHS)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2, help="interleaved rounds (best of)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="report file ('' for none)")
    args = ap.parse_args(argv)
    lines: list[str] = []

    def say(text=""):
        print(text, flush=True)
        lines.append(text)

    k, n, chunk, w = args.paths, args.steps, args.chunk_size, args.workers
    n_chunks = -(-k // chunk)
    dw_chunk = min(chunk, k) * n * 3 * 8
    say(f"# bench_scale: {k} paths x {n} steps, chunk_size {chunk} ({n_chunks} chunks), "
        f"{w} workers")  # fmt: skip
    say()
    say(f"date {now()}; {cpu_model()}, os.cpu_count() = {os.cpu_count()}; python "
        f"{platform.python_version()}, numpy {np.__version__}; fepg/sde source "
        f"{source_fingerprint('sde')}")  # fmt: skip
    say("env: " + ", ".join(f"{v}={os.environ.get(v, '<not set>')}" for v in
                            (*ENV_VARS, "MKL_NUM_THREADS")))  # fmt: skip
    say(f"load average before: {tuple(round(x, 2) for x in os.getloadavg())}")
    say('save_at="final", record_noise=False, accumulate={"cost": (x**2).sum(1) dt}, '
        f"seed {SEED}")  # fmt: skip
    say()

    base_rss = maxrss_mib()
    pool = ProcessPoolExecutor(w)
    list(pool.map(abs, range(4 * w)))  # start the workers before timing
    cases = {SERIAL: None, SERIAL_DEFAULT: None, f"process pool ({w})": pool}
    client = cluster = tuned_client = tuned = None
    if not args.no_dask:
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            say("Dask: distributed not installed, skipped (pip install 'dask[distributed]')")
        else:
            cluster = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip
            client = Client(cluster)
            cases[f"Dask LocalCluster ({w})"] = client.get_executor()
            # Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which turns off
            # glibc's adaptive mmap threshold: every temporary > 128 KiB of a step is then
            # mmap'ed and faulted in anew. A fixed 32 MiB mmap threshold undoes that.
            with dask.config.set({f"{PRE_SPAWN}.MALLOC_MMAP_THRESHOLD_": 2**25}):
                tuned = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                     dashboard_address=None,
                                     silence_logs=logging.ERROR)  # fmt: skip
            tuned_client = Client(tuned)
            cases[f"Dask, MALLOC_MMAP_THRESHOLD_ 32 MiB ({w})"] = tuned_client.get_executor()
    best = dict.fromkeys(cases, np.inf)
    cpu = dict.fromkeys(cases, np.inf)
    ref = None
    try:
        run(min(k, 4 * fs.BLOCK_PATHS), 10, chunk, pool)  # warm up the workers' imports
        for name, executor in cases.items():
            if name.startswith("Dask"):
                run(min(k, 4 * fs.BLOCK_PATHS), 10, chunk, executor)
        for r in range(args.repeats):
            for name, executor in cases.items():
                owner = tuned_client if "MALLOC" in name else client if "Dask" in name else None
                c0 = cpu_seconds(executor, owner)
                bg = False if name == SERIAL else None
                seconds, paths = timed(lambda ex=executor, bg=bg: run(k, n, chunk, ex, bg))
                used = cpu_seconds(executor, owner) - c0
                best[name] = min(best[name], seconds)
                cpu[name] = min(cpu[name], used)
                print(f"  round {r + 1}: {name:24s} {seconds:8.1f} s wall, {used:8.1f} s CPU, "
                      f"load {os.getloadavg()[0]:.2f}", flush=True)  # fmt: skip
                if ref is None:
                    ref = paths
                else:
                    assert np.array_equal(paths.x, ref.x), name
                    assert np.array_equal(paths.totals["cost"], ref.totals["cost"]), name
                del paths
        say(f"load average after timing: {tuple(round(x, 2) for x in os.getloadavg())}")
        say()
        say(f"| case | wall, best of {args.repeats} (s) | ns per path-step | speed-up vs "
            "serial (wall) | CPU, all processes (s) | CPU serial / CPU this | "
            f"{w} x that (speed-up on {w} idle cores, projected) |")  # fmt: skip
        say("|---|---:|---:|---:|---:|---:|---:|")
        for name, seconds in best.items():
            eff = cpu[SERIAL] / cpu[name]
            # the serial default's two threads overlap for part of each chunk only
            projected = (
                "–" if name == SERIAL_DEFAULT else f"{(1 if name == SERIAL else w) * eff:.2f}x"
            )
            say(f"| {name} | {seconds:.1f} | {seconds / (k * n) * 1e9:.1f} | "
                f"{best[SERIAL] / seconds:.2f}x | {cpu[name]:.1f} | {eff:.3f} | "
                f"{projected} |")  # fmt: skip
        say()
        say("CPU: this process's process_time plus its workers' (/proc/<pid>/stat for the "
            "pool, process_time on each Dask worker), best of the rounds. The projection "
            f"assumes {w} free cores and balanced chunks; on a busy machine only the CPU "
            "ratio is meaningful, the wall ratio is what this run got.")  # fmt: skip
        say()
        say("final states and costs bit for bit equal across all runs: yes (asserted)")
        for name in list(cases)[2:]:
            ratio = best[SERIAL] / best[name]
            verdict = "MET" if ratio >= TARGET else "MISSED"
            projected = w * cpu[SERIAL] / cpu[name]
            say(
                f"target speed-up >= {TARGET}x with {w} workers, {name}: **{verdict}** "
                f"({ratio:.2f}x wall in this run; {projected:.2f}x projected from CPU time; "
                f"{best[SERIAL_DEFAULT] / best[name]:.2f}x against the serial default)"
            )
        say(f"mean final x = {ref.x[:, -1].mean(axis=0).round(5).tolist()}, "
            f"mean cost = {ref.totals['cost'].mean():.6f}")  # fmt: skip
        say()

        # memory, untimed: serial tracemalloc peak; the pool's workers and this process
        say("## Memory (untimed runs)")
        say()
        say(f"dW of one chunk (chunk x N x m x 8 B): {dw_chunk / MIB:.1f} MiB; returned arrays "
            f"(x final + cost): {k * 4 * 8 / MIB:.1f} MiB")  # fmt: skip
        tracemalloc.start()
        run(k, n, chunk, None, False)
        _, peak_serial = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        say(f"serial: tracemalloc peak {peak_serial / MIB:.1f} MiB = "
            f"{peak_serial / dw_chunk:.2f} x the dW of one chunk")  # fmt: skip
        tracemalloc.start()
        run(k, n, chunk, pool)
        _, peak_main = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        pool.shutdown()
        pool = None
        worker_peak = maxrss_mib(resource.RUSAGE_CHILDREN)
        say(
            f"process pool: this process's tracemalloc peak {peak_main / MIB:.1f} MiB "
            f"({peak_main / (k * 4 * 8):.2f} x the returned arrays: O(K), no chunk's noise)"
        )
        say(f"process pool: largest worker's peak RSS {worker_peak:.1f} MiB, "
            f"{worker_peak - base_rss:.1f} MiB above the parent's RSS when it forked "
            f"({base_rss:.1f} MiB) = {(worker_peak - base_rss) * MIB / dw_chunk:.2f} x the dW "
            "of one chunk")  # fmt: skip
    finally:
        if pool is not None:
            pool.shutdown()
        for c in (client, cluster, tuned_client, tuned):
            if c is not None:
                c.close()
    if args.out:
        out = pathlib.Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("\n".join(lines) + "\n", encoding="utf-8")
        print(f"(written to {out})", file=sys.stderr)


if __name__ == "__main__":
    main()
