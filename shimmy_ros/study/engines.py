# Copyright 2026 The shimmy_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Engines that run a study's batches: worker processes here, or a Dask cluster.

Each gives the same results (a batch is a pure function of the study and its index):

- :class:`LocalEngine` (default): a process pool over every core, no dependency;
- :class:`DaskEngine`: ``dask.distributed``, a LocalCluster of N worker processes
  (``--workers N``) or an existing scheduler (``--scheduler tcp://HOST:8786``), the batches
  as its tasks. A worker that dies has its batches rerun by the scheduler; results are keyed
  by batch index, so none is counted twice.

``results(fn, args)`` yields (position, result) as each call finishes; on Ctrl-C it cancels
what has not started and re-raises, so what finished is kept by the caller.
"""
from __future__ import annotations

from concurrent.futures import as_completed, ProcessPoolExecutor
import multiprocessing
import os
import signal
from typing import Any, Callable, Iterable, Iterator, Optional, Protocol

from shimmy_ros.study.spec import StudyError


def ignore_sigint() -> None:
    """Leave Ctrl-C to the process that hands out the batches (a worker's initializer)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class Engine(Protocol):
    """Where a study's batches run: each engine below is one."""

    name: str
    workers: int

    def results(self, fn: Callable[..., Any], args: Iterable[tuple]) -> Iterator[Any]:
        """Yield (index, fn(*args[index])) for every argument tuple, in any order."""

    def close(self) -> None:
        """Let the workers go."""


class InProcessEngine:
    """Every call here, one after another (a single batch, or a debugger)."""

    name = 'in-process'
    workers = 1

    def results(self, fn: Callable[..., Any], args: Iterable[tuple]) -> Iterator[Any]:
        for i, a in enumerate(args):
            yield i, fn(*a)

    def close(self) -> None:
        pass


class LocalEngine:
    """Worker processes on this machine (every core by default)."""

    name = 'local'

    def __init__(self, workers: Optional[int] = None):
        self.workers = workers or os.cpu_count() or 1
        # fork: the workers start at once with the package imported (no ROS in a study)
        # (Ctrl-C reaches the whole process group: the workers leave it to this process,
        # which stops handing out batches and lets the running ones end)
        self.pool = ProcessPoolExecutor(self.workers,
                                        mp_context=multiprocessing.get_context('fork'),
                                        initializer=ignore_sigint)

    def results(self, fn: Callable[..., Any], args: Iterable[tuple]) -> Iterator[Any]:
        futures = {self.pool.submit(fn, *a): i for i, a in enumerate(args)}
        try:
            for f in as_completed(futures):
                yield futures[f], f.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine:
    """A Dask cluster: a LocalCluster of ``workers`` processes, or the one at ``scheduler``."""

    name = 'dask'

    def __init__(self, workers: Optional[int] = None, scheduler: Optional[str] = None,
                 timeout: float = 5.0):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise StudyError("--workers/--scheduler need dask: pip install -e '.[study]'") \
                from None
        self.cluster = None
        try:
            if scheduler:
                self.client = Client(scheduler, timeout=f'{timeout}s')
            else:
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                            processes=True, dashboard_address=None)
                self.client = Client(self.cluster)
        except (OSError, TimeoutError, ValueError) as exc:
            where = scheduler or 'a local cluster'
            raise StudyError(f'cannot reach the Dask scheduler at {where}: '
                             f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}'
                             ) from None
        self.workers = len(self.client.scheduler_info().get('workers', {})) or workers or 1
        self.dashboard = getattr(self.client, 'dashboard_link', None)

    def results(self, fn: Callable[..., Any], args: Iterable[tuple]) -> Iterator[Any]:
        from dask.distributed import as_completed as dask_completed
        futures = {}
        for i, a in enumerate(args):
            key = f'shimmy-{getattr(fn, "__name__", "task")}-{os.getpid()}-{id(self)}-{i}'
            futures[self.client.submit(fn, *a, key=key, pure=False)] = i
        try:
            for f in dask_completed(list(futures)):
                yield futures[f], f.result()
        except BaseException:
            self.client.cancel(list(futures))
            raise

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_engine(workers: Optional[int] = None, scheduler: Optional[str] = None,
                processes: Optional[int] = None) -> Engine:
    """Return the engine the options ask for: Dask for --workers or --scheduler, else local."""
    if workers is not None and workers < 1:
        raise StudyError(f'--workers: must be >= 1, got {workers}')
    if workers is not None or scheduler:
        return DaskEngine(workers, scheduler)
    if processes == 1:
        return InProcessEngine()
    return LocalEngine(processes)
