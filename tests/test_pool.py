"""The one engine for many runs (`coop_manip.runner.pool`): results kept whatever the order
they finish in, a job whose worker dies does not take the others with it, and no worker
outlives the loop that started it."""

from __future__ import annotations

import os
import time

import pytest

from coop_manip.runner import pool


def slower_first(x: int) -> tuple[int, int]:
    time.sleep(0.05 * (3 - x % 4))  # the first jobs finish last
    return x, os.getpid()


def dies_on_two(x: int) -> int:
    if x == 2:
        os._exit(3)  # the worker process dies
    return x * x


def raises_on_one(x: int) -> int:
    if x == 1:
        raise ValueError("no such cell")
    return x


def test_in_order_gives_every_result_in_the_jobs_order_from_two_workers() -> None:
    results = list(pool.in_order(slower_first, list(range(8)), workers=2))
    assert [x for x, _ in results] == list(range(8))
    assert len({pid for _, pid in results}) == 2  # two processes, neither this one
    assert os.getpid() not in {pid for _, pid in results}


def test_one_worker_runs_in_this_process() -> None:
    results = list(pool.in_order(slower_first, [0, 1], workers=1))
    assert {pid for _, pid in results} == {os.getpid()}


def test_a_job_that_raises_in_a_worker_fails_alone_and_says_why() -> None:
    found = dict(pool.each(raises_on_one, [0, 1, 2, 3], workers=2))
    assert isinstance(found[1], pool.WorkerFailed) and "no such cell" in str(found[1])
    assert {k: found[k] for k in (0, 2, 3)} == {0: 0, 2: 2, 3: 3}


def test_a_dead_worker_fails_what_was_left_and_is_named() -> None:
    found = dict(pool.each(dies_on_two, [0, 1, 2, 3], workers=2))
    assert isinstance(found[2], pool.WorkerFailed)
    assert sorted(found) == [0, 1, 2, 3]  # every job has its entry, a result or a failure
    with pytest.raises(pool.WorkerFailed):
        list(pool.in_order(dies_on_two, [2, 5], workers=2))


def test_no_worker_outlives_a_loop_that_stops() -> None:
    jobs = pool.each(slower_first, list(range(16)), workers=2)
    workers = {next(jobs)[1][1], next(jobs)[1][1]}  # the loop stops here, its workers busy
    assert workers and os.getpid() not in workers
    assert all(_alive(pid) for pid in workers)
    jobs.close()  # GeneratorExit at the yield: the engine ends its workers
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in workers)


def _alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, ended and not yet reaped, does not): Linux."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
