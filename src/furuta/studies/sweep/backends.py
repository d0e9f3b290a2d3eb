"""Where the chunks of a sweep run: in this process, or on a Dask distributed cluster.

A backend takes the sweep definition (canonical JSON) and a list of chunk numbers and yields
``(chunk, metrics)`` as chunks finish, in any order.  Both backends call the same
:func:`furuta.studies.sweep.prepare.compute_chunk`, so the results do not depend on the
backend; the caller (:func:`furuta.studies.sweep.run.run_sweep`) stores each chunk as soon as it
arrives, so the client's disk is the only one written (workers need no shared file system, only
``furuta`` installed).  Anything with the same four methods is a backend (the tests wrap
:class:`LocalBackend` to interrupt or slow a sweep).  :meth:`~LocalBackend.map` runs any other
function the same way (``furuta tune`` evaluates its candidates with it).
"""

from __future__ import annotations

import logging
import os
import queue
import re
import time
from collections.abc import Callable, Iterator

import numpy as np

from furuta.sim.batch import kernel_ready_s
from furuta.sim.threads import num_threads
from furuta.studies.sweep.definition import SweepDefinition
from furuta.studies.sweep.prepare import compute_chunk

CONNECT_TIMEOUT_S = 5.0
WORKER_WAIT_S = 60.0
#: a bound on the workers' first compilation of the batch kernel (about 10-20 s on 2 cores)
KERNEL_READY_TIMEOUT_S = 600.0
#: a sweep stops with an error when the scheduler has had no worker (or could not be asked)
#: for this long while chunks were pending
WORKER_LOST_S = 60.0
#: how often the client looks at the cluster while it waits for a chunk
POLL_S = 2.0


class BackendError(RuntimeError):
    """The cluster cannot be reached or a chunk failed on it."""


class LocalBackend:
    """Chunks one after another in this process; the batch kernel itself uses all cores."""

    def run(self, defn_json: str, chunks: list[int]) -> Iterator[tuple[int, np.ndarray]]:
        for k in chunks:
            yield k, compute_chunk(defn_json, k)

    def map(self, fn: Callable, tasks: list[tuple], **_) -> Iterator[tuple[int, object]]:
        """``(i, fn(*tasks[i]))`` for every task, in order."""
        for i, args in enumerate(tasks):
            yield i, fn(*args)

    def tasks(self) -> int:
        """How many tasks are worth running at once (the batch kernel uses every core)."""
        return 1

    def kernel_ready(self) -> dict[str, float]:
        """Seconds this process spent compiling (or loading) the batch kernel, once."""
        return {"this machine": round(kernel_ready_s(), 3)}

    def speed_factor(self) -> float:
        return 1.0

    def describe(self) -> str:
        return f"this machine ({num_threads()} threads)"

    def close(self) -> None:
        pass


_ADDRESS = re.compile(r"^(tcp|tls|ws|wss)://[^\s/:]+:\d{1,5}$")


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (or tls, ws, wss), a port in 1..65535; else :class:`BackendError`."""
    if not _ADDRESS.match(address) or not 0 < int(address.rsplit(":", 1)[1]) < 65536:
        raise BackendError(f"--scheduler must look like tcp://HOST:PORT, got {address!r}")
    return address


class DaskBackend:
    """Chunks as tasks on a running ``dask.distributed`` scheduler (``tcp://HOST:PORT``)."""

    def __init__(self, address: str, timeout: float | None = None):
        timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
        check_address(address)
        try:
            from distributed import Client  # lazy: optional, and slow to import
        except ImportError:
            raise BackendError("--scheduler needs dask.distributed (pip install "
                               "'dask[distributed]')") from None
        self.address = address
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)
        try:
            self.client = Client(address, timeout=f"{timeout}s", set_as_default=False)
        except Exception as exc:  # OSError, TimeoutError, CommClosedError ...
            raise BackendError(f"cannot reach the Dask scheduler at {address} within "
                               f"{timeout:g} s ({type(exc).__name__})") from None
        finally:
            quiet.setLevel(level)
        try:
            self.client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except Exception:
            self.close()
            raise BackendError(f"no Dask worker joined the scheduler at {address} within "
                               f"{WORKER_WAIT_S:g} s") from None

    def threads(self) -> int:
        return int(sum(self.client.nthreads().values()))

    def speed_factor(self) -> float:
        """Rough: each worker thread is taken to be worth one core of this machine."""
        return max(1.0, self.threads() / (os.cpu_count() or 1))

    def describe(self) -> str:
        n = len(self.client.nthreads())
        return f"Dask at {self.address} ({n} workers, {self.threads()} threads)"

    def workers(self) -> int | None:
        """Workers connected to the scheduler now, or None if the scheduler does not answer
        within :data:`POLL_S` (or the client lost it)."""
        if self.client.status not in ("running", "connecting"):
            return None
        try:
            return len(self.client.nthreads(callback_timeout=POLL_S))
        except Exception:  # TimeoutError, OSError, CommClosedError ...
            return None

    def tasks(self) -> int:
        """How many tasks are worth running at once: one per worker thread."""
        return max(1, self.threads())

    def kernel_ready(self) -> dict[str, float]:
        """Seconds each worker process spent compiling (or loading) the batch kernel: asked of
        every worker once, before the chunks, so that a worker compiles once per process and
        the summary reports what it cost (a worker that joins later compiles on its first
        chunk, once too)."""
        try:
            ready = self.client.run(kernel_ready_s, callback_timeout=KERNEL_READY_TIMEOUT_S)
        except Exception as exc:  # the cluster's own error, whatever its type
            raise BackendError(f"the workers could not get the batch kernel ready: {exc}"
                               ) from None
        return {str(addr): round(float(s), 3) for addr, s in sorted(ready.items())}

    def run(self, defn_json: str, chunks: list[int]) -> Iterator[tuple[int, np.ndarray]]:
        """Submit every chunk, then yield them as they finish.  While it waits, the client
        looks at the cluster every :data:`POLL_S`: when no worker has been connected (or the
        scheduler has not answered) for :data:`WORKER_LOST_S`, it stops with a
        :class:`BackendError`; the chunks stored so far stay for ``--resume``."""
        h = SweepDefinition.from_json(defn_json).hash
        done = self.map(compute_chunk, [(defn_json, k) for k in chunks],
                        keys=[f"furuta-sweep-{h}-{k}" for k in chunks], labels=chunks)
        for i, met in done:
            yield chunks[i], met

    def map(self, fn: Callable, tasks: list[tuple], *, keys: list[str] | None = None,
            labels: list | None = None, what: str = "chunk",
            kept: str = "the chunks finished so far are stored"
            ) -> Iterator[tuple[int, object]]:
        """Submit ``fn(*tasks[i])`` for every task, then yield ``(i, result)`` as they finish
        (in any order), watching the cluster as :meth:`run` describes.  ``keys`` are the
        tasks' Dask keys; the error messages call task ``i`` "``what`` ``labels[i]``" and say
        what survives a lost cluster (``kept``)."""
        futures = {self.client.submit(fn, *args, retries=1,
                                      **({"key": keys[i]} if keys else {})): i
                   for i, args in enumerate(tasks)}
        finished: queue.Queue = queue.Queue()  # the client's thread puts each finished future
        for fut in futures:
            fut.add_done_callback(finished.put)
        remaining = len(futures)
        lost_since = None
        try:
            while remaining:
                try:
                    fut = finished.get(timeout=POLL_S)
                except queue.Empty:
                    n = self.workers()
                    if n:
                        lost_since = None
                        continue
                    lost_since = lost_since or time.monotonic()
                    if time.monotonic() - lost_since >= WORKER_LOST_S:
                        state = ("the scheduler does not answer" if n is None
                                 else "no worker is connected")
                        raise BackendError(
                            f"the Dask cluster at {self.address} stopped computing: {state} "
                            f"(for {WORKER_LOST_S:g} s, {remaining} {what}s pending); {kept}: "
                            "add --resume once the cluster is back") from None
                    continue
                remaining -= 1
                lost_since = None
                i = futures[fut]
                label = i if labels is None else labels[i]
                if fut.status == "cancelled":
                    raise BackendError(f"{what} {label} was cancelled on the cluster (the "
                                       "scheduler or the connection to it went away); "
                                       f"{kept}: add --resume to go on")
                try:
                    result = fut.result()
                except Exception as exc:
                    raise BackendError(f"{what} {label} failed on the cluster: "
                                       f"{type(exc).__name__}: {exc}") from None
                yield i, result
                fut.release()
        finally:
            for fut in futures:
                if not fut.done():
                    fut.cancel()

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            try:
                client.close(timeout=5)
            except Exception:
                pass
            self.client = None
