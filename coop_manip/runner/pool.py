"""The one engine for many runs across cores: worker processes that end with their parent.

    for index, result in each(work, jobs, workers=2):   # as they finish
        ...
    results = list(in_order(work, jobs, workers=2))     # in the jobs' order

`work(job)` runs in a worker (or in this process with one worker, or one job): a module-level
function, pickled by name. The sweep (`runner.sweep`), `tools/envelope.py` and the reports'
`tools/_report.py` run their jobs here, each with its own `work` (what to keep of each run);
within a job, `runner.lockstep` and `runner.batch` step many simulations in one process.

Workers are forked where this process has no other thread (cheap, and a script without a
`__main__` guard works), else started by a fork server that has MuJoCo loaded. A worker
ignores Ctrl-C (the parent's to handle), ends at once on SIGTERM, and on Linux is killed when
its parent dies; whatever ends the parent's loop (an error, Ctrl-C) ends every worker first.
A job that failed in a worker gives a `WorkerFailed` in its result's place (`each`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from coop_manip.common import DEFERRED, describe, signals_deferred, signals_held

J = TypeVar("J")
R = TypeVar("R")

PR_SET_PDEATHSIG = 1  # prctl(2): the signal a process gets when its parent dies
# How long a stopped worker gets to exit before it is killed (`stop_workers`).
WORKER_EXIT_TIMEOUT = 5.0  # s
PRELOAD = "coop_manip.runner.lockstep"  # what the workers have loaded before they start


class WorkerFailed(RuntimeError):
    """A job's worker process died, or `work` raised in it."""


def each(
    work: Callable[[J], R], jobs: Sequence[J], *, workers: int
) -> Iterator[tuple[int, R | WorkerFailed]]:
    """(index, work(jobs[index])) for every job as it finishes, on up to `workers`
    processes (in this process, in order, with one worker or one job). Where `work` raised in
    a worker, that job's result is a WorkerFailed saying why and the others go on; where a
    worker process died, so does the pool: every job not yet finished gets a WorkerFailed (in
    this process an exception ends the loop)."""
    if workers <= 1 or len(jobs) <= 1:
        for index, job in enumerate(jobs):
            yield index, work(job)
        return
    from concurrent.futures import FIRST_COMPLETED, wait

    pool = process_pool(min(workers, len(jobs)))
    try:
        # the first submit forks the workers: a Ctrl-C's KeyboardInterrupt raised inside the
        # fork's own hooks (logging's lock) would be "ignored" with a traceback on stderr, so
        # the signals wait until the workers are forked (they unblock them: `worker_signals`)
        with signals_deferred():
            pending = {pool.submit(work, job): index for index, job in enumerate(jobs)}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                index = pending.pop(future)
                try:
                    result: Any = future.result()
                except Exception as error:  # the worker died, or `work` raised there
                    result = WorkerFailed(describe(error))
                yield index, result
    except BaseException:
        # the runs in flight end with the loop: no worker outlives it
        stop_workers(pool)
        raise
    pool.shutdown()


def in_order(work: Callable[[J], R], jobs: Sequence[J], *, workers: int) -> Iterator[R]:
    """work(job) for every job, in the jobs' order (as `map`), each as soon as it and those
    before it have finished; a job whose worker died raises its WorkerFailed."""
    done: dict[int, Any] = {}
    following = 0
    with contextlib.closing(each(work, jobs, workers=workers)) as finished:  # its workers end
        for index, result in finished:
            done[index] = result
            while following in done:
                result = done.pop(following)
                if isinstance(result, WorkerFailed):
                    raise result
                yield result
                following += 1


def process_pool(workers: int):
    """A ProcessPoolExecutor of `workers` processes started as the module docstring says."""
    import multiprocessing
    import threading
    from concurrent.futures import ProcessPoolExecutor

    import coop_manip.runner.lockstep  # noqa: F401 - loaded once, before the workers fork

    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        method = "fork"
    else:
        method = "forkserver" if "forkserver" in methods else "spawn"
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload([PRELOAD])
    return ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=worker_signals)


def worker_signals() -> None:
    """A worker ends only as its parent ends it: Ctrl-C (which a terminal sends to the whole
    process group) is the parent's to handle, and SIGTERM (`stop_workers`) ends it at once,
    without the handler a forked worker inherits from its parent (a traceback). On Linux it
    is also killed when its parent dies, however (kill -9 included): an orphan would run on,
    and hold the parent's output pipes open."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):  # forked while its parent held them back
        signal.pthread_sigmask(signal.SIG_UNBLOCK, DEFERRED)
    if sys.platform.startswith("linux"):
        import ctypes

        parent = os.getppid()
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:  # the parent died before the request took hold
            os._exit(1)


def stop_workers(pool) -> None:
    """End every worker of `pool` (terminate, then kill what outlives WORKER_EXIT_TIMEOUT)
    and the pool itself, with Ctrl-C and SIGTERM held off meanwhile: a second signal must
    not leave this half done (the interpreter's exit would then wait on the workers for
    ever)."""
    with signals_held():
        processes = list((getattr(pool, "_processes", None) or {}).values())
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(WORKER_EXIT_TIMEOUT)
            if process.is_alive():
                process.kill()
                process.join(WORKER_EXIT_TIMEOUT)
        pool.shutdown(wait=False, cancel_futures=True)
