"""Plan every point of a reproduction, in parallel, with a resumable on-disk cache.

A point is one configuration (flat ``{dotted_key: value}``) and one planner scheme.  Its
result summary is stored as ``<cache_dir>/<key>.json`` where the key hashes the complete
configuration, the scheme and the source of :mod:`uavbc_ros.core` (so editing the planner
or the model invalidates the cache, and an interrupted run resumes where it stopped).
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import ctypes.util
import dataclasses
import hashlib
import json
import multiprocessing
import os
from pathlib import Path
import signal
import time
from typing import Any, Callable, Iterable

from .progress import progress_bar
from ..core.config import Config

#: Bumped when the content of a point summary changes.
SUMMARY_VERSION = 1
#: prctl option: signal sent to this process when its parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1


def code_version() -> str:
    """Hash of the planner's source: every file of :mod:`uavbc_ros.core`, and this module.

    Editing any of them invalidates the cached points; the commands, nodes and analysis code
    do not.  The set of files is fixed (not the modules a process happens to have imported),
    so every process, a test run or a dask worker, computes the same key.
    """
    package = Path(__file__).resolve().parents[1]
    paths = {Path(__file__).resolve()}
    paths.update(p.resolve() for p in (package / 'core').rglob('*')     # and its subpackages
                 if p.is_file() and p.suffix in ('.py', '.c', '.h'))
    digest = hashlib.sha256(str(SUMMARY_VERSION).encode())
    for path in sorted(paths):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class PointTask:
    """One plan to compute: a complete flat configuration and a planner scheme."""

    flat: tuple[tuple[str, Any], ...]
    scheme: str

    @classmethod
    def make(cls, cfg: Config, scheme: str) -> 'PointTask':
        """Task of ``plan_mission(cfg, scheme)``."""
        flat = cfg.flat()
        return cls(tuple(sorted((k, _hashable(v)) for k, v in flat.items())), scheme)

    def config(self) -> Config:
        """Build the task's configuration."""
        return Config.from_flat({k: (list(v) if isinstance(v, tuple) else v)
                                 for k, v in self.flat})

    def key(self, version: str) -> str:
        """Cache key: hash of configuration, scheme and code version."""
        text = json.dumps({'flat': [[k, v] for k, v in self.flat], 'scheme': self.scheme,
                           'code': version}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    @property
    def cost(self) -> float:
        """Rough relative cost, to start the longest plans first."""
        flat = dict(self.flat)
        slots = flat['scenario.duration_s'] / flat['scenario.slot_s']
        return slots * (2.0 if flat['harvest.model'] == 'nonlinear' else 1.0)


def _hashable(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def served_bits(cfg: Config, scheme: str, delivered_bits: float) -> float:
    """Return the paper's plotted 'total throughput' (docs/model.md D2): delivered + cached.

    The no-caching benchmarks (LNC/NLNC) have sigma = 0, so nothing is added for them.
    """
    cached = 0.0 if scheme == 'no-cache' else cfg.cache.sigma * cfg.cache.demand_bits
    return float(delivered_bits) + cached


def compute_point(task: PointTask) -> dict[str, Any]:
    """Plan one point and summarise it (runs in a worker process)."""
    from ..core.planning.planner import plan_mission  # imported here: the planner is heavy

    cfg = task.config()
    start_s = time.monotonic()
    result = plan_mission(cfg, task.scheme)
    wall_s = time.monotonic() - start_s
    delivered = float(result.objective_bits)
    constraints = result.evaluation.constraints
    return {
        'scheme': task.scheme,
        'harvest_model': cfg.harvest.model,
        'status': result.status.value,
        'feasible': bool(result.feasible),
        'failed_constraints': [k for k, c in constraints.items() if not c.holds],
        'delivered_bits': delivered,
        'served_bits': served_bits(cfg, task.scheme, delivered),
        'planner_served_bits': float(result.served_bits),
        'iterations': int(result.iterations),
        'solve_time_s': float(result.solve_time_s),
        'wall_time_s': wall_s,
        'message': result.message,
        'q_xy_m': [[float(x), float(y)] for x, y in result.q_xy_m],
        'tau': [float(v) for v in result.tau],
        'eta': [float(v) for v in result.eta],
    }


class PointCache:
    """One JSON file per finished point under ``directory``."""

    def __init__(self, directory: Path, version: str):
        self.directory = Path(directory)
        self.version = version

    def path(self, task: PointTask) -> Path:
        """File of a task's summary."""
        return self.directory / (task.key(self.version) + '.json')

    def load(self, task: PointTask) -> dict[str, Any] | None:
        """Return the cached summary, or None (a damaged file counts as missing)."""
        path = self.path(task)
        try:
            return json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
            return None

    def store(self, task: PointTask, summary: dict[str, Any]) -> None:
        """Write a summary atomically (a killed run never leaves half a file)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.path(task)
        tmp = path.with_suffix('.tmp{}'.format(os.getpid()))
        tmp.write_text(json.dumps(summary))
        os.replace(tmp, path)


def run_points(tasks: Iterable[PointTask], cache: PointCache | None, jobs: int,
               progress: bool = True, label: str = 'plans',
               compute: Callable[[PointTask], dict[str, Any]] = compute_point,
               executor: concurrent.futures.Executor | None = None
               ) -> dict[PointTask, dict[str, Any]]:
    """Summaries of every task: from the cache, else computed on ``jobs`` processes.

    Finished points are stored as soon as they arrive, so an interrupted run resumes.
    ``executor``: run the plans there instead (any concurrent.futures executor, e.g. a
    dask.distributed client's ``get_executor()``); ``jobs`` is then not used.
    """
    unique = list(dict.fromkeys(tasks))
    results: dict[PointTask, dict[str, Any]] = {}
    todo = []
    for task in unique:
        hit = cache.load(task) if cache is not None else None
        if hit is not None:
            results[task] = hit
        else:
            todo.append(task)
    todo.sort(key=lambda t: -t.cost)
    bar = progress_bar(len(todo), label='{} ({} cached)'.format(label, len(results)),
                       enabled=progress and bool(todo))

    def finish(task: PointTask, summary: dict[str, Any]) -> None:
        results[task] = summary
        if cache is not None:
            cache.store(task, summary)
        bar.set_postfix_str('{} {}'.format(summary['harvest_model'], summary['scheme']),
                            refresh=False)
        bar.update()
        if bar.n >= bar.total:
            bar.close()

    if executor is not None:
        futures = {executor.submit(compute, task): task for task in todo}
        try:
            for future in concurrent.futures.as_completed(futures):
                finish(futures[future], future.result())
        except BaseException:
            for future in futures:       # a failed plan or Ctrl-C: drop the queued ones
                future.cancel()
            raise
        return results
    if jobs <= 1 or len(todo) <= 1:
        for task in todo:
            finish(task, compute(task))
        return results
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs,
                                                initializer=_init_worker,
                                                initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(compute, task): task for task in todo}
        try:
            for future in concurrent.futures.as_completed(futures):
                finish(futures[future], future.result())
        except BaseException:
            # Ctrl-C or a failed plan: drop the queued points and stop the running ones
            # (their finished neighbours are already in the cache).
            pool.shutdown(wait=False, cancel_futures=True)
            for child in multiprocessing.active_children():
                child.terminate()
            raise
    return results


def _init_worker(parent_pid: int) -> None:
    """Worker set-up: only the parent handles Ctrl-C, and a worker dies with its parent.

    Without the parent-death signal (Linux ``prctl(PR_SET_PDEATHSIG)``) a worker whose
    parent was killed waits forever on the task queue.  A parent that died before the signal
    was armed is caught by comparing the parent pid afterwards.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


def default_jobs() -> int:
    """Worker processes to use: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
