"""A block's fold shared with the core the decoder leaves idle: every run once, the same sums, errors raised."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy.linalg.blas import sgemm

from scml.acquisition import open_lp
from scml.fit import _streaming
from scml.fit._blas import add_weighted_rows
from scml.fit._idle_core import run_boundaries, share_with_idle_core
from scml.fit._streaming import LinearFold, run_pass
from scml.fit.linear import hsh_plan, ptm_plan
from scml.scenes import sphere, synthrti_dome, write_acquisition

HELPER = "scml-idle-core"
WAIT = 30.0  # seconds a task waits for the other thread before the test fails (never reached when it works)


def recorder():
    ran: list = []

    def task(index):
        def run():
            ran.append((index, threading.current_thread().name))
        return run
    return ran, task


@pytest.mark.parametrize("idle", [None, lambda: False])
def test_without_an_idle_core_every_task_runs_once_in_order_on_this_thread(idle):
    ran, task = recorder()
    share_with_idle_core([task(i) for i in range(7)], idle)
    assert ran == [(i, threading.current_thread().name) for i in range(7)]


def test_a_second_thread_takes_tasks_while_the_core_is_idle():
    ran, task = recorder()
    names = set()

    def gate():  # holds whichever thread runs it until the other thread has run a task
        me = threading.current_thread().name
        for _ in range(int(WAIT / 0.01)):
            if names - {me}:
                break
            threading.Event().wait(0.01)
        task(0)()

    def named(index):
        def run():
            names.add(threading.current_thread().name)
            task(index)()
        return run
    share_with_idle_core([gate] + [named(i) for i in range(1, 12)], lambda: True)
    assert sorted(index for index, _ in ran) == list(range(12))
    assert {name for _, name in ran} == {HELPER, threading.current_thread().name}


def test_the_helper_stops_taking_tasks_once_the_core_is_busy_again():
    ran, task = recorder()
    busy = threading.Event()

    def marking(index):
        def run():
            if threading.current_thread().name == HELPER:
                busy.set()  # the decoder decodes again from now on
            else:
                assert busy.wait(WAIT), "the helper never took a task although the core was idle"
            task(index)()
        return run
    share_with_idle_core([marking(i) for i in range(10)], lambda: not busy.is_set())
    assert sorted(index for index, _ in ran) == list(range(10))
    assert [name for _, name in ran].count(HELPER) == 1


def test_an_error_on_the_helper_is_raised_here_and_stops_the_tasks():
    started = threading.Event()

    def failing(index):
        def run():
            if threading.current_thread().name == HELPER:
                started.set()
                raise ValueError(f"task {index} failed")
            if index == 0:
                assert started.wait(WAIT)
        return run
    with pytest.raises(ValueError, match="task .* failed"):
        share_with_idle_core([failing(i) for i in range(50)], lambda: True)


def test_an_error_on_this_thread_is_raised_after_the_helper_stopped():
    failed = threading.Event()

    def run(index):
        def task():
            if threading.current_thread().name != HELPER:
                failed.set()
                raise RuntimeError("this thread's task failed")
            assert failed.wait(WAIT)  # the helper's task outlasts the failure
        return task
    with pytest.raises(RuntimeError, match="this thread's task failed"):
        share_with_idle_core([run(i) for i in range(20)], lambda: True)
    assert not [t for t in threading.enumerate() if t.name == HELPER]


@pytest.mark.parametrize("length, granule, runs", [(100, 7, 4), (24, 8, 16), (5, 10, 3), (0, 4, 2), (1536 * 40 + 9, 1536, 16)])
def test_runs_cover_the_values_once_each_starting_on_a_granule(length, granule, runs):
    bounds = run_boundaries(length, granule, runs)
    assert len(bounds) <= max(1, runs)
    covered = [v for start, stop in bounds for v in range(start, stop)]
    assert covered == list(range(length))
    assert all(start % granule == 0 for start, _ in bounds)


def test_blas_calls_without_the_gil_give_scipys_bytes():
    rng = np.random.default_rng(5)
    rows = rng.standard_normal((10, 700)).astype(np.float32)
    for terms in (9, 1):
        weights = rng.standard_normal((terms, 10)).astype(np.float32)
        start = rng.standard_normal((terms, 700)).astype(np.float32)
        ours, theirs = start.copy(), start.copy()
        add_weighted_rows(weights, rows, ours)
        sgemm(1.0, rows.T, weights.T, beta=1.0, c=theirs.T, overwrite_c=1)
        assert ours.tobytes() == theirs.tobytes()
        # A part tile: the first values of the rows, added to values in the middle of the result's rows.
        ours, theirs = start.copy(), start.copy()
        add_weighted_rows(weights, rows[:, :333], ours[:, 200:533])
        part = theirs[:, 200:533].copy()
        sgemm(1.0, rows[:, :333].T, weights.T, beta=1.0, c=part.T, overwrite_c=1)
        assert ours[:, 200:533].tobytes() == part.tobytes()
        assert ours[:, :200].tobytes() == start[:, :200].tobytes()
        assert ours[:, 533:].tobytes() == start[:, 533:].tobytes()
    with pytest.raises(ValueError, match="do not chain"):
        add_weighted_rows(np.ones((9, 4), np.float32), rows, np.zeros((9, 700), np.float32))


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    # 200 x 200 x 3 texels: 16 runs of the compiled fold's tiles and two of BLAS's.
    folder = tmp_path_factory.mktemp("photos")
    write_acquisition(sphere(size=200, seed=4, specular=0.3), synthrti_dome(), folder, fmt="png")
    return folder / "dirs.lp"


def folded(photos, monkeypatch, idle) -> list:
    """Coefficients of PTM (compiled fold), HSH3 (BLAS) and a one-term mean (BLAS beside HSH3) from one pass."""
    acquisition = open_lp(photos)
    monkeypatch.setattr(_streaming, "_idle_decoder", lambda _: idle)
    ptm, hsh = ptm_plan(acquisition), hsh_plan(acquisition, 3)
    mean = LinearFold(np.full((1, len(acquisition)), 1.0 / len(acquisition)))
    run_pass(acquisition, ptm.folds + hsh.folds + [mean], block_bytes=8 << 20)
    return [ptm.finish().coefficients, hsh.finish().coefficients, mean.values()]


@pytest.mark.parametrize("kind", ["fold_arrays", "_fold_blas"])
def test_a_pass_folded_with_the_idle_core_gives_the_same_bytes(photos, monkeypatch, kind):
    with monkeypatch.context() as whole:
        whole.setattr(_streaming, "IDLE_CORE_RUNS", 1)  # each block folded in one run, as before runs existed
        alone = folded(photos, monkeypatch, None)
    helped = threading.Event()
    original = getattr(_streaming, kind)

    def waiting(*args, **kwargs):  # this thread's first run of each block waits for the helper to take one
        if threading.current_thread().name == HELPER:
            helped.set()
        else:
            helped.wait(WAIT)
        return original(*args, **kwargs)
    monkeypatch.setattr(_streaming, kind, waiting)
    shared = folded(photos, monkeypatch, lambda: True)
    assert helped.is_set(), "the helper never folded a run"
    for one, two in zip(alone, shared):
        assert one.tobytes() == two.tobytes()


def test_decoding_idle_is_false_outside_a_pass(photos):
    assert not open_lp(photos).decoding_idle()
