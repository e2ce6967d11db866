"""``executor=``: serial, a process pool and a Dask cluster give the same bits; failures surface.

A ``distributed.LocalCluster`` of 2 worker processes is started once for the module, and one
more for each test that kills workers or restarts the cluster. Every call that could hang on
a dead worker runs under a deadline (:func:`within`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import importlib
import logging
import os
import re
import sys
import threading
import time

import numpy as np
import pytest

from fepg.sde import BLOCK_PATHS, ExecutorError, JumpDiffusion, NonFiniteError, simulate
from fepg.sde.examples import merton_jump_diffusion

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")

DEADLINE = 60.0
MERTON = merton_jump_diffusion(0.1, 0.3, 1.5, -0.05, 0.2)  # lambdas inside: cloudpickle
GRID = np.linspace(0.0, 1.0, 21)
COST = {"cost": lambda s: (s.x**2).sum(axis=1) * s.dt}
SENTINEL = 7.0  # a path starting here marks the block that misbehaves


def within(fn, seconds=DEADLINE):
    """``fn()`` in a thread; a call still running after ``seconds`` fails the test (a hang)."""
    runner = cf.ThreadPoolExecutor(1)
    try:
        return runner.submit(fn).result(timeout=seconds)
    except cf.TimeoutError:
        pytest.fail(f"hung: no result and no error within {seconds} s")
    finally:
        runner.shutdown(wait=False)


@contextlib.contextmanager
def local_cluster():
    """A Client of a new LocalCluster of 2 worker processes, fepg imported on both.

    The workers import fepg before any test's deadline starts (under load that alone
    takes seconds). The cluster never takes a nanny for lost: a LocalCluster closes the
    nanny of a worker for good when, distributed.deploy.lost-worker-timeout (15 s) after
    that worker was removed, no worker of its name is connected, and the tests that kill
    workers or restart the cluster count on the nannies to bring them back. (Under load,
    the timer of a worker killed in one test fired during the next test's
    client.restart(), while the workers were away, and left the cluster no worker: every
    later Dask call of the module hung until its deadline.)
    """
    with dask.config.set({"distributed.deploy.lost-worker-timeout": "1h"}):
        cluster = distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            # no dashboard; its HTTP server on a free port, not on 8787, which another
            # cluster (this module's, a user's) may hold: that is a warning
            scheduler_kwargs={"dashboard_address": ":0"},
            silence_logs=logging.CRITICAL,
        )
        dask_client = distributed.Client(cluster)
        try:
            dask_client.wait_for_workers(2, timeout=DEADLINE)
            dask_client.run(importlib.import_module, "fepg.train")
            yield dask_client
        finally:
            dask_client.close()
            cluster.close()


@pytest.fixture(scope="module")
def client():
    """The cluster of the tests that leave it as they found it."""
    with local_cluster() as dask_client:
        yield dask_client


@pytest.fixture
def own_client():
    """A cluster of the test's own, for a test that kills workers or restarts the cluster.

    What such a test leaves behind must not reach the others: under load, chunks of the
    restart test were still running on both workers when the next test began (the
    restart may resubmit them, and a worker cannot stop a running task once its future
    is cancelled), and that test's Dask run waited for them; also workers still
    starting, or a nanny the cluster closed.
    """
    with local_cluster() as dask_client:
        yield dask_client


@pytest.fixture(scope="module")
def pool():
    with cf.ProcessPoolExecutor(2) as executor:
        yield executor


def executors(pool, client):
    return {"process pool": pool, "dask": client.get_executor()}


def assert_same_paths(a, b, what):
    assert np.array_equal(a.x, b.x), what
    assert a.totals.keys() == b.totals.keys(), what
    for name in a.totals:
        assert np.array_equal(a.totals[name], b.totals[name]), (what, name)
    if a.noise is not None:
        assert np.array_equal(a.dW, b.dW) and np.array_equal(a.dN, b.dN), what
        for field in ("path", "step", "time", "mark", "w_offset"):
            assert np.array_equal(getattr(a.noise.events, field), getattr(b.noise.events, field))


# -- bit for bit --------------------------------------------------------------------------------
def test_serial_pool_and_dask_give_the_same_bits_for_1e5_paths_with_jumps(pool, client):
    kw = {"seed": 11, "save_at": "final", "record_noise": False, "accumulate": COST}
    k = 100_000
    serial = simulate(MERTON, [1.0], GRID, k, **kw)
    assert serial.x.shape == (k, 1, 1) and serial.totals["cost"].shape == (k,)
    # the jumps matter: E[x_T] = exp(a + λ(E[Y] − 1)) = 1.0599, without them exp(0.1) = 1.105
    mean = np.exp(0.1 + 1.5 * (np.exp(-0.05 + 0.02) - 1.0))
    se = serial.x[:, -1, 0].std() / np.sqrt(k)
    assert abs(serial.x[:, -1, 0].mean() - mean) < 5 * se
    for name, executor in executors(pool, client).items():
        for chunk_size in (None, 3 * BLOCK_PATHS, 5000):  # whole blocks, and cut blocks
            got = within(lambda ex=executor, c=chunk_size: simulate(
                MERTON, [1.0], GRID, k, executor=ex, chunk_size=c, **kw))  # fmt: skip
            assert_same_paths(got, serial, (name, chunk_size))


def test_recorded_noise_per_path_starts_and_replay_travel_too(pool, client):
    x0 = np.linspace(0.5, 1.5, 5000)[:, None]
    serial = simulate(MERTON, x0, GRID, seed=3, accumulate=COST, method="jump_adapted_euler")
    replay = simulate(MERTON, x0 * 2, GRID, noise=serial.noise, method="jump_adapted_euler")
    for name, executor in executors(pool, client).items():
        got = within(lambda ex=executor: simulate(
            MERTON, x0, GRID, seed=3, accumulate=COST, method="jump_adapted_euler",
            executor=ex, chunk_size=2000))  # fmt: skip
        assert_same_paths(got, serial, name)
        again = within(lambda ex=executor: simulate(
            MERTON, x0 * 2, GRID, noise=serial.noise, method="jump_adapted_euler",
            executor=ex, chunk_size=BLOCK_PATHS))  # fmt: skip
        assert np.array_equal(again.x, replay.x), name


# -- failures -----------------------------------------------------------------------------------
# the sentinel path turns NaN on purpose (numpy's invalid-value warning is expected)
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_worker_that_raises_raises_the_same_error_naming_its_block(pool, client):
    x0 = np.ones((4 * BLOCK_PATHS, 1))
    x0[2500] = SENTINEL  # block 2
    boom = JumpDiffusion(
        lambda t, x: (_ for _ in ()).throw(ValueError("drift refused")) if (x == SENTINEL).any()
        else -x, np.eye(1), noise="additive", name="boom")  # fmt: skip
    diverge = JumpDiffusion(lambda t, x: np.where(x == SENTINEL, np.inf, -x), np.eye(1),
                            noise="additive", name="diverge")  # fmt: skip
    with pytest.raises(NonFiniteError) as serial:
        simulate(diverge, x0, GRID, seed=1, chunk_size=BLOCK_PATHS)
    assert serial.value.path == 2500
    for name, executor in executors(pool, client).items():
        with pytest.raises(ValueError, match="drift refused") as info:
            within(lambda ex=executor: simulate(boom, x0, GRID, seed=1, executor=ex))
        notes = " ".join(getattr(info.value, "__notes__", []))
        if sys.version_info >= (3, 11):
            assert "paths 2048..3071 (block 2)" in notes, (name, notes)
        with pytest.raises(NonFiniteError) as info:
            within(lambda ex=executor: simulate(diverge, x0, GRID, seed=1, executor=ex))
        assert str(info.value) == str(serial.value), name  # the global path index: 2500
        assert (info.value.path, info.value.step) == (2500, 0)


def _die_on_sentinel():
    return {"die": lambda s: os._exit(3) if (s.x == SENTINEL).any() else s.x[:, 0]}


def test_a_killed_pool_worker_raises_naming_its_block_and_does_not_hang():
    x0 = np.ones((6 * BLOCK_PATHS, 1))
    x0[10] = SENTINEL  # block 0: the first chunk submitted is the one that dies
    with cf.ProcessPoolExecutor(2) as broken:
        with pytest.raises(ExecutorError, match=r"paths 0\.\.1023 \(block 0\).*BrokenProcessPool"):
            within(lambda: simulate(MERTON, x0, GRID, seed=1, accumulate=_die_on_sentinel(),
                                    executor=broken))  # fmt: skip


def test_a_killed_dask_worker_raises_naming_its_block_and_the_cluster_recovers(own_client):
    client = own_client
    x0 = np.ones((6 * BLOCK_PATHS, 1))
    x0[4 * BLOCK_PATHS + 5] = SENTINEL
    with pytest.raises(ExecutorError, match=r"paths 4096\.\.5119 \(block 4\).*KilledWorker"):
        within(lambda: simulate(MERTON, x0, GRID, seed=1, accumulate=_die_on_sentinel(),
                                executor=client.get_executor()))  # fmt: skip
    client.wait_for_workers(2, timeout=DEADLINE)
    fine = within(
        lambda: simulate(MERTON, [1.0], GRID, 3000, seed=2, executor=client.get_executor())
    )
    assert np.array_equal(fine.x, simulate(MERTON, [1.0], GRID, 3000, seed=2).x)


def test_a_cluster_restarted_mid_run_gives_an_error_or_the_right_result(own_client):
    client = own_client
    client.wait_for_workers(2, timeout=DEADLINE)
    outcome = {}

    def slow(s):
        time.sleep(0.05)
        return s.x[:, 0]

    def run():
        try:
            outcome["paths"] = simulate(
                MERTON, [1.0], np.linspace(0.0, 1.0, 201), 8 * BLOCK_PATHS, seed=4,
                save_at="final", record_noise=False, accumulate={"slow": slow},
                chunk_size=BLOCK_PATHS, executor=client.get_executor())  # fmt: skip
        except Exception as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    deadline = time.monotonic() + DEADLINE
    while not any(client.processing().values()):  # wait until chunks run on the workers
        assert time.monotonic() < deadline and thread.is_alive(), outcome
        time.sleep(0.05)
    client.restart()
    thread.join(DEADLINE)
    assert not thread.is_alive(), "simulate hung after client.restart()"
    if "paths" in outcome:
        # Dask may resubmit the chunks the restart lost (the client still holds their
        # futures) instead of failing them; what must never happen is a wrong result
        serial = simulate(
            MERTON, [1.0], np.linspace(0.0, 1.0, 201), 8 * BLOCK_PATHS, seed=4,
            save_at="final", record_noise=False, chunk_size=BLOCK_PATHS)  # fmt: skip
        assert np.array_equal(outcome["paths"].x, serial.x)
    else:
        assert isinstance(outcome["error"], ExecutorError), outcome
        assert re.search(r"paths \d+\.\.\d+ \(block \d+\)", str(outcome["error"]))
    client.wait_for_workers(2, timeout=DEADLINE)


def test_a_model_that_cannot_be_sent_is_named_before_anything_runs(pool, monkeypatch):
    lock = threading.Lock()  # not picklable, even by cloudpickle
    locked = JumpDiffusion(lambda t, x: -x if lock else x, np.eye(1), noise="additive",
                           name="locked")  # fmt: skip
    with pytest.raises(TypeError, match=r"the drift of model 'locked' .*cannot be serialised"):
        simulate(locked, [1.0], GRID, 10, seed=0, executor=pool)
    # without cloudpickle a lambda cannot go to a process pool: said, naming it
    monkeypatch.setitem(sys.modules, "cloudpickle", None)
    with pytest.raises(TypeError, match=r"the drift of model 'merton' .*with pickle.*cloudpickle"):
        simulate(MERTON, [1.0], GRID, 10, seed=0, executor=pool)


def test_executor_and_progress_are_checked_where_given():
    with pytest.raises(TypeError, match=r"executor must be a concurrent\.futures\.Executor.*str"):
        simulate(MERTON, [1.0], GRID, 10, seed=0, executor="processes")
    with pytest.raises(ValueError, match="progress must be True or False, got 'yes'"):
        simulate(MERTON, [1.0], GRID, 10, seed=0, progress="yes")


# -- progress bar -------------------------------------------------------------------------------
def test_the_progress_bar_is_shown_on_request_and_off_when_not_a_terminal(capsys):
    simulate(MERTON, [1.0], GRID, 3 * BLOCK_PATHS, seed=0, chunk_size=BLOCK_PATHS, progress=True)
    err = capsys.readouterr().err
    assert "simulate (euler)" in err and "/3072 [" in err  # tqdm's bar over the 3072 paths
    simulate(MERTON, [1.0], GRID, 3 * BLOCK_PATHS, seed=0, chunk_size=BLOCK_PATHS)
    assert capsys.readouterr().err == ""  # standard error is not a terminal under pytest


# -- training and the family harness ------------------------------------------------------------
class WithoutExecutor:
    """A rollout task whose ``rollouts`` takes no ``executor`` (delegating to ``task``)."""

    def __init__(self, task):
        self.task = task
        self.n_rollouts, self.n_params, self.n_steps = task.n_rollouts, task.n_params, task.n_steps

    def rollouts(self, theta, seed, n_rollouts=None):
        return self.task.rollouts(theta, seed, n_rollouts)

    def __getattr__(self, name):
        return getattr(self.task, name)


class NoCoupling:
    """A coupling term adding nothing: the filter is off, the dynamics are the same."""

    def acceleration(self, y, yd):
        return np.zeros_like(y)


def test_training_gives_the_same_bits_serially_on_a_pool_and_on_dask(pool, client):
    from fepg.gradients import FreeEnergy
    from fepg.tasks import via_point_task
    from fepg.train import FixedStep, train

    filtered = via_point_task()  # K = 10 by the primitive's linear filter: computed here
    stepwise = via_point_task(dt=0.02, n_rollouts=2 * BLOCK_PATHS + 10)  # 3 blocks, step by step
    stepwise.primitive.coupling = NoCoupling()  # same dynamics, simulated step by step
    assert filtered.primitive.why_not_filter() == "" and stepwise.primitive.why_not_filter()
    theta0 = np.zeros(stepwise.primitive.n_params)
    # a fixed step evaluates no noiseless cost: 2 updates are 2 K rollouts
    kw = {"max_rollouts": 2 * stepwise.n_rollouts, "step": FixedStep(15.0), "seed": 3}
    serial = train(FreeEnergy(), stepwise, theta0, **kw)
    assert serial.n_updates == 2 and np.linalg.norm(serial.thetas[-1]) > 0  # it learned
    for name, executor in executors(pool, client).items():
        got = within(lambda ex=executor: train(FreeEnergy(), stepwise, theta0, executor=ex, **kw))
        assert np.array_equal(got.thetas, serial.thetas), name
        assert np.array_equal(got.costs, serial.costs, equal_nan=True), name
        for field in ("rollouts", "objective", "grad_norm", "ess"):
            assert np.array_equal(got.history[field], serial.history[field]), field
    # the filter's one vectorised pass gains nothing from an executor: refused, not ignored
    with pytest.raises(ValueError, match=r"executor: the via point task's 10 rollouts are one"):
        train(FreeEnergy(), filtered, np.zeros(10), max_rollouts=10, seed=3, executor=pool)
    with pytest.raises(
        ValueError, match=r"executor: .*rollouts\(\), noiseless_cost\(\), which take no"
    ):
        train(FreeEnergy(), WithoutExecutor(filtered), np.zeros(10), max_rollouts=10, executor=pool)
    with pytest.raises(TypeError, match=r"executor must be a concurrent\.futures\.Executor"):
        train(FreeEnergy(), filtered, np.zeros(10), max_rollouts=10, executor=4)


@pytest.fixture(scope="module")
def family():
    import pathlib

    benchmarks = pathlib.Path(__file__).resolve().parents[1] / "benchmarks"
    sys.path.insert(0, str(benchmarks))
    try:
        import bench_family
    finally:
        sys.path.remove(str(benchmarks))
    return bench_family


def test_a_small_harness_sweep_gives_the_same_bits_serially_on_a_pool_and_on_dask(client, family):
    jobs = [
        ("free-energy-fixed", "via-point", 0, {"exploration": 5.0, "step_size": 15.0}, 30),
        ("pibb", "via-point", 1, {"exploration": 300.0, "covariance_update": "decay"}, 30),
        ("reps", "rhythmic", 2, {"exploration": 30.0, "epsilon": 0.5}, 20),
    ]
    serial = family.run_jobs(jobs)
    # a pool forked after the script was imported has it (as with --jobs); Dask's workers
    # cannot import it: run_jobs sends its functions by value
    with cf.ProcessPoolExecutor(2) as pool:
        runs = {"process pool": within(lambda: family.run_jobs(jobs, pool))}
    runs["dask"] = within(lambda: family.run_jobs(jobs, client.get_executor()))
    for name, got in runs.items():
        for (u1, m1, _), (u2, m2, _) in zip(serial, got, strict=True):  # wall times apart
            assert np.array_equal(u1, u2) and np.array_equal(m1, m2), name
    assert serial[0][1][-1] < serial[0][1][0]  # the metric moved
