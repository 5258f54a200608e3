"""Where a study's tasks run: this process's threads, local worker processes, or Dask.

Every study that cuts its work into independent tasks (the shards of a
sweep, the sample slices of a Monte Carlo) hands them to an
:class:`Executor`, made by :func:`make_executor` from the command-line
options ``--threads N | --workers N | --dask-local N | --scheduler ADDRESS``.
A task is ``fn(*args, threads=T)`` with ``fn`` a module-level function (so
that it pickles) and ``T`` the engine threads the task may use: every core
in process, one per worker elsewhere.  :meth:`Executor.run` yields
``(index, result)`` as tasks finish, in any order; the results themselves
never depend on the executor, so studies sort them by index.

Plugins (:mod:`wmrtrack.plugins`): the laws and references this
process imported from plugins travel with the tasks.  Each task is sent as
:func:`wmrtrack.plugins.run_task`, which imports them on the worker (a module
by name, a file from its path or from the source shipped with it) before it
unpickles the task's arguments; a Dask worker that cannot import them is
refused by name before the first task, as one of other versions is.

Faults: a local worker process that dies takes its pool with it; the pool is
started again and the unfinished tasks resubmitted (a task that breaks the
pool :data:`ATTEMPTS` times is an error).  On Dask the scheduler reruns the
tasks of a lost worker elsewhere.  Ctrl-C or SIGTERM while tasks run cancels
the pending ones (on a cluster: ``client.cancel``) before the exception goes on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from typing import TYPE_CHECKING, Any, Self, cast

from wmrtrack.errors import ScenarioError

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

    from distributed import Client
    from distributed.deploy.cluster import Cluster

    from wmrtrack.plugins import Record

ATTEMPTS = 3
"""Times a task may break the local process pool before it is an error."""

CONNECT_TIMEOUT = float(os.environ.get("WMRTRACK_CONNECT_TIMEOUT", "10"))
"""Seconds to reach a Dask scheduler, and for a first worker to join it
(``$WMRTRACK_CONNECT_TIMEOUT``, default 10)."""

OPTIONS = ("threads", "workers", "dask_local", "scheduler")
"""The executor keywords of :func:`make_executor`, one of which may be given."""


class ExecutorError(ScenarioError):
    """An executor that cannot be used: a scheduler out of reach, workers whose
    versions differ from this process's (exit code 2, nothing written)."""


def _shipped(
    fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]], threads: int
) -> tuple[Callable[..., Any], list[tuple[Any, ...]]]:
    """The tasks as :func:`wmrtrack.plugins.run_task` calls, the plugins first: the
    arguments pickled here, unpickled on the worker once the plugins are imported.
    Without plugins, the tasks as they are."""
    import pickle

    from wmrtrack.plugins import records, run_task

    recorded = records()
    if not recorded:
        return partial(fn, threads=threads), list(tasks)
    return (
        partial(run_task, recorded, fn, threads=threads),
        [(pickle.dumps(tuple(args), protocol=pickle.HIGHEST_PROTOCOL),) for args in tasks],
    )


class Executor:
    """Runs tasks; subclasses say where.  Use as a context manager."""

    name: str = "executor"
    workers = 1
    """How many tasks run at once."""
    task_threads: int = 1
    """Engine threads each task uses."""

    def run(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[tuple[Any, ...]],
        progress: Callable[[int, int], None] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(i, fn(*tasks[i], threads=task_threads))`` as tasks finish;
        ``progress(done, total)`` after each."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line for logs and summaries, e.g. "dask (tcp://10.0.0.2:8786, 8 workers)"."""
        return self.name

    def close(self) -> None:
        """Release workers and connections (idempotent)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcess(Executor):
    """Tasks one after another in this process, each on ``threads`` engine threads."""

    name = "in-process"

    def __init__(self, threads: int | None = None):
        self.task_threads: int = threads or os.cpu_count() or 1

    def describe(self) -> str:
        return f"in-process ({self.task_threads} engine threads)"

    def run(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[tuple[Any, ...]],
        progress: Callable[[int, int], None] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        for i, args in enumerate(tasks):
            yield i, fn(*args, threads=self.task_threads)
            if progress:
                progress(i + 1, len(tasks))


class Processes(Executor):
    """Tasks on ``workers`` local worker processes (started with "spawn": each loads
    the compiled kernels from the disk cache), one engine thread each."""

    name = "processes"

    def __init__(self, workers: int):
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def describe(self) -> str:
        return f"{self.workers} local worker processes"

    def _start(self) -> ProcessPoolExecutor:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self._pool

    def run(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[tuple[Any, ...]],
        progress: Callable[[int, int], None] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        call, sent = _shipped(fn, tasks, threads=1)
        todo = set(range(len(tasks)))
        broke = dict.fromkeys(todo, 0)
        done = 0
        while todo:
            pool = self._pool or self._start()
            pending = {pool.submit(call, *sent[i]): i for i in sorted(todo)}
            try:
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        i = pending.pop(fut)
                        try:
                            result = fut.result()
                        except BrokenProcessPool:
                            broke[i] += 1
                            if broke[i] >= ATTEMPTS:
                                raise RuntimeError(
                                    f"worker processes died {ATTEMPTS} times while "
                                    f"task {i} was running or waiting"
                                ) from None
                            continue
                        todo.discard(i)
                        done += 1
                        yield i, result
                        if progress:
                            progress(done, len(tasks))
            except BaseException:
                for fut in pending:
                    fut.cancel()
                self.close()
                raise
            if todo:  # the pool broke: start a new one for what is left
                pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


def versions() -> dict[str, str]:
    """The versions a worker must share with the client: wmrtrack, numba, NumPy."""
    import numba
    import numpy

    from wmrtrack.provenance import __version__

    return {"wmrtrack": __version__, "numba": numba.__version__, "numpy": numpy.__version__}


def _worker_versions() -> dict[str, str]:
    """:func:`versions` as a worker sees it (run there by ``client.run``)."""
    return versions()


def _worker_plugins(recorded: tuple[Record, ...]) -> str | None:
    """On a worker (by ``client.run``): import the client's plugins; None, or
    the one-line problem."""
    from wmrtrack.plugins import check

    return check(recorded)


class Dask(Executor):
    """Tasks on a Dask cluster through a ``distributed.Client``; one engine thread
    per task (each worker thread runs one task)."""

    name = "dask"

    def __init__(self, client: Client, cluster: Cluster | None = None, own: bool = False):
        self.client: Client | None = client
        self.cluster: Cluster | None = cluster
        self.own: bool = own  # close the client (and the cluster) with the executor: we made them
        self._plugins_checked: tuple[Record, ...] = ()
        self._check_workers()

    @classmethod
    def local(cls, n: int) -> Dask:
        """A ``distributed.LocalCluster`` of ``n`` one-thread worker processes."""
        import logging

        from distributed import Client, LocalCluster

        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            # None: no dashboard (distributed leaves the keyword unannotated: its default makes it str)
            dashboard_address=None,  # pyright: ignore[reportArgumentType]  (None: no dashboard)
            silence_logs=logging.ERROR,
        )
        return cls(Client(cluster), cluster, own=True)

    @classmethod
    def connect(cls, address: str) -> Dask:
        """A client of the scheduler at ``address`` (e.g. ``tcp://host:8786``)."""
        from distributed import Client

        try:
            client = Client(address, timeout=f"{CONNECT_TIMEOUT}s")
        except ValueError as err:  # not an address
            raise ExecutorError(
                [f"--scheduler {address}: not a scheduler address ({err}); e.g. tcp://host:8786"]
            ) from None
        except (OSError, TimeoutError) as err:
            raise ExecutorError(
                [f"--scheduler {address}: cannot reach the scheduler ({type(err).__name__}: {err})"]
            ) from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError):
            client.close()
            raise ExecutorError(
                [f"--scheduler {address}: no worker joined the scheduler within {CONNECT_TIMEOUT:g} s"]
            ) from None
        return cls(client, own=True)

    @property
    def _client(self) -> Client:
        """The ``distributed.Client``; the executor is not closed."""
        assert self.client is not None, "the executor is closed"
        return self.client

    @property
    def workers(self) -> int:
        # a Client made without asynchronous=True answers at once, not with a coroutine
        return max(1, sum(cast("dict[str, int]", self._client.nthreads()).values()))

    def describe(self) -> str:
        where = cast(Any, self._client.scheduler).address if self.cluster is None else "LocalCluster"
        return f"dask ({where}, {self.workers} worker threads)"

    def _check_workers(self) -> None:
        mine = versions()
        theirs = cast("dict[str, dict[str, str]]", self._client.run(_worker_versions))
        bad = [
            f"{addr} has " + ", ".join(f"{k} {v[k]}" for k in mine if v.get(k) != mine[k])
            for addr, v in sorted(theirs.items())
            if any(v.get(k) != mine[k] for k in mine)
        ]
        if bad:
            self.close()
            here = ", ".join(f"{k} {v}" for k, v in mine.items())
            raise ExecutorError([f"dask workers differ from this process ({here}): {'; '.join(bad)}"])
        self._check_plugins()

    def _check_plugins(self) -> None:
        """Every worker imports this process's plugins now (a worker that joins
        later does so before its first task); one that cannot is refused by name."""
        from wmrtrack.plugins import records

        recorded = records()
        if not recorded or recorded == self._plugins_checked:
            return
        theirs = cast("dict[str, str | None]", self._client.run(_worker_plugins, recorded))
        bad = [f"{addr}: {problem}" for addr, problem in sorted(theirs.items()) if problem]
        if bad:
            self.close()
            raise ExecutorError([f"dask workers cannot import this process's plugins: {'; '.join(bad)}"])
        self._plugins_checked = recorded

    def run(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[tuple[Any, ...]],
        progress: Callable[[int, int], None] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        self._check_plugins()  # plugins loaded since the executor was made
        call, sent = _shipped(fn, tasks, threads=1)
        futures = self._client.map(call, *zip(*sent), pure=False) if tasks else []
        index = {f.key: i for i, f in enumerate(futures)}
        done = 0
        try:
            for fut in as_completed(futures):
                i = index[fut.key]
                result = fut.result()
                fut.release()
                done += 1
                yield i, result
                if progress:
                    progress(done, len(tasks))
        except BaseException:
            self._client.cancel(futures)
            raise

    def close(self) -> None:
        if not self.own:  # the caller's client stays open
            return
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None


def make_executor(
    threads: int | None = None,
    workers: int | None = None,
    dask_local: int | None = None,
    scheduler: str | Client | None = None,
) -> Executor:
    """The executor the options name (at most one): in-process ``threads`` (the
    default, every core), ``workers`` local processes, a LocalCluster of
    ``dask_local`` processes, or ``scheduler``: an address or a ``distributed.Client``."""
    given = [k for k, v in zip(OPTIONS, (threads, workers, dask_local, scheduler)) if v is not None]
    if len(given) > 1:
        shown = " and ".join("--" + k.replace("_", "-") for k in given)
        raise ScenarioError([f"{shown}: give one executor option, not several"])
    if workers is not None:
        return Processes(workers)
    if dask_local is not None:
        return Dask.local(dask_local)
    if scheduler is not None:
        if isinstance(scheduler, str):
            return Dask.connect(scheduler)
        return as_executor(scheduler)[0]  # a distributed.Client of the caller's
    return InProcess(threads)


def as_executor(executor: Executor | Client | None) -> tuple[Executor, bool]:
    """``executor`` as an :class:`Executor` (None: in-process; a
    ``distributed.Client``: Dask on it) and whether the caller must close it."""
    if executor is None:
        return InProcess(), True
    if isinstance(executor, Executor):
        return executor, False
    if type(executor).__name__ == "Client" and hasattr(executor, "submit"):
        return Dask(executor), False  # the caller's client: not closed by us
    raise TypeError(f"executor: expected an Executor or a distributed.Client, not {type(executor).__name__}")
