"""Fan-out of independent plans: in this process (one worker, or threads), or on Ray (a
cluster, or a local Ray instance).

`Workers(n, address)` is the one object the trainer and the evaluation hand their plans to;
`map(fn, items, shared=...)` returns `[fn(item, shared) for item in items]` in input order,
whichever worker finished first. `n > 1` without an address runs the plans on `n` threads of
this process: the search kernel releases the GIL (`planners.search.kernels.improve`, compiled
`nogil`), each thread keeps its own search memory, and the cost snapshot and the heuristic
tables built from it are shared in memory, so nothing is started, imported or copied
(docs/scale-out.md, "Workers on one machine"). With `address`, Ray: `shared` (the cost
snapshot: routing arrays of megabytes once trained) goes into the object store once per call,
not once per task, and each task carries only its own small item (a start, a goal, a time);
`address="local"` starts a Ray instance of `n` CPUs here.

Results do not depend on the backend or the number of workers: a plan is a pure function of its
inputs when the expansion budget binds (`planners.search.config.PlannerConfig`), and every
update that uses the results is applied by the caller, in order, in this process.

`waves(deps)` orders plans that need earlier plans (stage two, the evaluation's separation
sequences): each wave holds the plans whose inputs are all in earlier waves, so a wave can fan
out and the results equal the serial order's.

`share(obj)` puts an object into the store once for several `map` calls (the waves of one
sequence share one snapshot); `together(*calls)` runs independent parts of a command side by
side on the workers (the evaluation's comparison and its two separation sequences), so one
part's serial waves do not leave the other workers idle.
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Any, Callable, Sequence

from atc_env.errors import InputError

RAY_HINT = "pip install -e '.[ray]'"


def require_ray():
    """The `ray` module, or an InputError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise InputError(f"--ray-address needs Ray, which is not installed: {RAY_HINT}") from None
    return ray


class Shared:
    """An object put into the store once (`Workers.share`); `map(..., shared=handle)` hands every
    task the same copy. Without Ray it is the object itself."""

    def __init__(self, value: Any, ref: Any = None) -> None:
        self.value = value
        self.ref = ref


def _value_of(shared: Any) -> Any:
    """What a task is handed: the object itself, or the one a `Shared` handle holds."""
    return shared.value if isinstance(shared, Shared) else shared


LOCAL_RAY = "local"  # the address that starts a Ray instance of `n` CPUs in this process


class Workers:
    """Where plans run. Without an address: in this process, `n` at once on threads (`n=1`: in
    the calling thread). With `address`, Ray: the cluster there (`ray start --head`, then
    `--ray-address HOST:6379`; its CPUs set the fan-out), or with "local" an instance of `n` CPUs
    started on first use (and stopped by `close`)."""

    def __init__(self, n: int = 1, address: str | None = None) -> None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InputError(f"--workers must be a whole number >= 1, got {n!r}")
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise InputError(
                f"--ray-address must name a cluster (HOST:PORT or 'auto'), got {address!r}"
            )
        self.n = n
        self.address = address
        self._ray = None  # the ray module once started
        self._owned = False  # True when this object started the instance (and so stops it)
        self._remote: dict[Callable, Any] = {}
        self._threads: ThreadPoolExecutor | None = None  # the in-process workers, once started
        self._lock = threading.Lock()  # `together` calls `map` from several threads
        self._running = 0  # tasks of this object's `map` calls on the workers now
        if self.uses_ray:
            require_ray()  # fail before any work, not at the first batch

    @property
    def uses_ray(self) -> bool:
        return self.address is not None

    @property
    def parallel(self) -> bool:
        """Whether plans run anywhere but in the calling thread, one after the other."""
        return self.n > 1 or self.uses_ray

    def __enter__(self) -> "Workers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self):
        with self._lock:
            return self._start_locked()

    def _start_locked(self):
        if self._ray is not None:
            return self._ray
        ray = require_ray()
        if not ray.is_initialized():
            # A local instance's workers inherit this process's environment (PYTHONPATH, a source
            # checkout); a cluster's machines need the package installed (docs/scale-out.md,
            # "On a cluster").
            if self.address != LOCAL_RAY:
                ray.init(address=self.address, log_to_driver=False)
            else:
                # Ray runs workers at nice 15; plans are this job's main work, and on a shared
                # machine nice 15 made them yield the cores to everything else.
                os.environ.setdefault("RAY_worker_niceness", "0")
                ray.init(num_cpus=self.n, include_dashboard=False, log_to_driver=False)
            self._owned = True
        self._ray = ray
        return ray

    def map(
        self,
        fn: Callable[[Any, Any], Any],
        items: Sequence[Any],
        shared: Any = None,
        background: bool = False,
        each: Callable[[], Any] | None = None,
    ) -> list:
        """[fn(item, shared) for item in items], in input order. On Ray `fn` must be a
        module-level function (Ray ships it by reference). `background`: these tasks only go to
        workers the other calls running `together` with this one leave free (they go first).
        `each`: called here once per finished task (a progress bar)."""
        items = list(items)
        each = each or (lambda: None)
        if not self.parallel or len(items) == 0:
            value = _value_of(shared)
            results = []
            for item in items:
                results.append(fn(item, value))
                each()
            return results
        return self._gather(
            self._submitter(fn, shared), items, self.slots if background else None, each
        )

    def _submitter(self, fn: Callable, shared: Any) -> Callable[[Any], Any]:
        """item -> a `concurrent.futures.Future` of fn(item, shared) on a worker."""
        if not self.uses_ray:
            with self._lock:
                if self._threads is None:
                    self._threads = ThreadPoolExecutor(self.n, thread_name_prefix="workers")
                threads = self._threads
            value = _value_of(shared)
            return lambda item: threads.submit(fn, item, value)
        ray = self._start()
        with self._lock:
            remote = self._remote.get(fn)
            if remote is None:
                remote = self._remote[fn] = ray.remote(num_cpus=1)(fn)
        ref = self.share(
            shared
        ).ref  # once per call (or once per `share`): every task reads the same object
        return lambda item: remote.remote(item, ref).future()

    def _gather(
        self, submit: Callable, items: list, slots: int | None, each: Callable[[], Any]
    ) -> list:
        """Submit the tasks (all at once, or while fewer than `slots` of this object's tasks
        run) and collect their results in input order."""
        results: list = [None] * len(items)
        running: dict = {}  # future -> its index
        waiting = list(enumerate(items))[::-1]  # popped from the end: input order
        try:
            while waiting or running:
                with self._lock:
                    free = len(waiting) if slots is None else slots - self._running
                    for _ in range(min(free, len(waiting))):
                        k, item = waiting.pop()
                        running[submit(item)] = k
                        self._running += 1
                if not running:
                    time.sleep(0.05)  # every worker busy with the other calls' tasks
                    continue
                finished, _ = wait(
                    list(running),
                    timeout=None if slots is None else 0.1,
                    return_when=FIRST_COMPLETED,
                )
                for task in finished:
                    k = running.pop(task)
                    with self._lock:
                        self._running -= 1
                    results[k] = task.result()
                    each()
        finally:  # on an error, what still runs no longer counts against the other calls
            with self._lock:
                self._running -= len(running)
        return results

    @property
    def slots(self) -> int:
        """How many plans can run at once: `n`, or the cluster's CPUs when joined to one."""
        if self.address in (None, LOCAL_RAY):
            return self.n
        return max(1, int(self._start().cluster_resources().get("CPU", 1)))

    def share(self, value: Any) -> Shared:
        """`value` in the store once, for several `map` calls (a handle passes through as it is)."""
        if isinstance(value, Shared):
            if value.ref is not None or not self.uses_ray:
                return value
            value = value.value  # made without Ray: put it now
        if not self.uses_ray:
            return Shared(value)
        return Shared(value, self._start().put(value))

    def together(self, *calls: Callable[[], Any]) -> list:
        """[call() for call in calls], side by side when the plans run in parallel (each in a
        thread of this process whose `map` calls share the workers), one after the other
        otherwise. Each call must be independent of the others; results come back in the given
        order, and the first error is raised."""
        if not self.parallel or len(calls) < 2:
            return [call() for call in calls]
        if self.uses_ray:
            self._start()
        with ThreadPoolExecutor(max_workers=len(calls)) as threads:
            futures = [threads.submit(call) for call in calls]
            return [f.result() for f in futures]

    def ready(self) -> int:
        """Start the workers now (Ray starts them on first use, a few seconds each) -> how many
        answered (threads: `n`, started on first use in no time)."""
        if not self.uses_ray:
            return self.n
        return len(set(self.map(_worker_pid, [0.5] * self.n)))

    def close(self) -> None:
        with self._lock:
            threads, self._threads = self._threads, None
        if threads is not None:  # after an error or Ctrl-C: the queued plans are dropped,
            threads.shutdown(wait=True, cancel_futures=True)  # the running ones end
        if self._ray is not None and self._owned:
            self._ray.shutdown()
        self._ray = None
        self._owned = False
        self._remote.clear()


def _worker_pid(seconds: float, _shared=None) -> int:
    import time

    time.sleep(seconds)  # long enough that each task gets its own worker
    return os.getpid()


def waves(deps: Sequence[Sequence[int]]) -> list[list[int]]:
    """Group items by dependency depth: item k goes one wave after the latest of `deps[k]`
    (indices of earlier items). Items within a wave keep their order. -> [[k, ...], ...]"""
    depth: list[int] = []
    for k, ds in enumerate(deps):
        if any(d >= k or d < 0 for d in ds):
            raise ValueError(f"item {k} depends on {list(ds)}: only earlier items can be inputs")
        depth.append(1 + max((depth[d] for d in ds), default=-1))
    out: list[list[int]] = [[] for _ in range(max(depth, default=-1) + 1)]
    for k, level in enumerate(depth):
        out[level].append(k)
    return out


def plan_task(item: tuple, cost) -> Any:
    """One plan on a worker: item = (start (4,), goal (4,), t0, planner config, cylinders or None).

    `cost` is the shared snapshot; an item's own separation cylinders (its other aircraft, a
    few hundred kilobytes) replace the snapshot's separation part."""
    import dataclasses

    from planners import plan  # on a Ray worker: imported once per process

    start, goal, t0, config, cylinders = item
    if cylinders is not None:
        cost = dataclasses.replace(cost, separation=cylinders)
    return plan(start, goal, cost, config, t0=t0)


def plan_item(flight, config, cylinders=None) -> tuple:
    """The item `plan_task` takes for planning `flight` from its first to its last recorded
    state."""
    return (flight.states[0], flight.states[-1], float(flight.t0), config, cylinders)
