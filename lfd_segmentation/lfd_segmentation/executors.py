"""Where the segmentation's independent MCMC chains run (thesis Ch. 4.5: 10 chains x 1000 sweeps per
arm; Ch. 6: a skill library over many tasks means many such segmentations).

Two executors, chosen by :attr:`SegmentationConfig.executor`:

- ``"local"`` (default): worker processes of this machine (``core._run_pool``, one chain each);
- ``"dask"``: a Dask distributed cluster. ``SegmentationConfig.cluster`` is a scheduler address
  (``tcp://host:8786``; start one with ``dask scheduler`` and ``dask worker tcp://host:8786`` on the
  machines, each with lfd set up), or empty: a LocalCluster of ``jobs`` worker processes on this
  machine, started for the run and closed after it.

Dask distributed rather than Ray: pure-Python wheels (dask + distributed + their dependencies, ~40 MB
installed, against Ray's ~70 MB binary wheel per platform with its own GCS / raylet processes), a
LocalCluster starts in a few seconds inside the caller's process, and a cluster is named by one address.

A chain is a pure function of its data, its settings and its seed (derived from the master seed, see
``core.chain_seeds``), so every executor gives the same result for the same seed; a chain whose worker
died is rerun from its seed by Dask on another worker (``distributed.scheduler.allowed-failures``
times, then the run stops with an error naming the chain). Before any chain is sent, the cluster is
checked: reachable within ``CONNECT_TIMEOUT_S``, at least one worker within ``WORKER_TIMEOUT_S``, and
every worker runs the same sampler code as this process (a hash of the lfd_segmentation sources that
a chain's result depends on).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import queue as queue_mod
import re
import sys
import threading
import time
import uuid

from lfd_data import DataError

EXECUTORS = ("local", "dask")
CONNECT_TIMEOUT_S = 10.0     # reaching the scheduler
WORKER_TIMEOUT_S = 10.0      # a scheduler without workers: how long to wait for the first one
STOP_POLL_S = 1.0            # how often a chain on a Dask worker looks whether the run was cancelled

_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss|inproc)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+)(?::(\d{1,5}))?$")

# the modules a chain's result depends on (compared between this process and the workers)
_CHAIN_MODULES = ("sampler", "kernels", "mniw", "config", "preprocess")


def check_executor(executor: str, cluster: str) -> None:
    """Syntax of the executor settings (no network): DataError with a one-line reason."""
    if executor not in EXECUTORS:
        raise DataError(f"executor must be one of {', '.join(EXECUTORS)} (got {executor!r})")
    if cluster and executor != "dask":
        raise DataError(f"a cluster address ({cluster!r}) needs executor 'dask' (got {executor!r})")
    if cluster:
        m = _ADDRESS.match(cluster.strip())
        if m is None or (m.group(1) is not None and not 0 < int(m.group(1)) < 65536):
            raise DataError(f"cluster {cluster!r} is not a Dask scheduler address such as tcp://host:8786")


def code_fingerprint() -> str:
    """A hash of the lfd_segmentation sources that a chain's result depends on."""
    import importlib

    h = hashlib.sha256()
    for name in _CHAIN_MODULES:
        mod = importlib.import_module(f"lfd_segmentation.{name}")
        with open(mod.__file__, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


def result_fingerprint(seg) -> str:
    """A segmentation result as JSON without what the executor may change (wall time, and the
    executor / cluster / jobs settings): equal strings = the same segmentation (model, every
    chain's seed and log-likelihood trace, labels, the kept chain), whichever executor ran it."""
    import json

    model = dict(seg.model)
    model.pop("wall_time_s")
    model["config"] = {k: v for k, v in model["config"].items() if k not in ("executor", "cluster", "jobs")}
    chains = [(c.seed, c.log_likelihood, list(c.log_likelihood_trace)) for c in seg.chains]
    labels = [(d.demo_id, d.arm, d.labels.tolist()) for d in seg.demos]
    return json.dumps([model, chains, labels, seg.log_likelihood, seg.best_chain], sort_keys=True)


def _probe() -> dict:
    """Run on every worker before the chains: can it import the sampler, and which code is it."""
    import lfd_segmentation

    return {"fingerprint": code_fingerprint(), "path": os.path.dirname(lfd_segmentation.__file__),
            "python": sys.version.split()[0]}


@contextlib.contextmanager
def spawn_environment():
    """While worker processes start: one BLAS / numba thread each, SIGINT ignored (a Ctrl-C is the
    parent's business: it stops them), and the caller's ``__main__`` hidden so that the 'spawn'
    start method does not re-run the caller's script (callers need no ``__main__`` guard)."""
    import signal

    saved = {k: os.environ.get(k) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                            "MKL_NUM_THREADS")}
    for k in saved:
        os.environ[k] = "1"
    main = sys.modules.get("__main__")
    hidden = {a: main.__dict__.pop(a) for a in ("__file__",) if main is not None and a in main.__dict__}
    spec = getattr(main, "__spec__", None) if main is not None else None
    if main is not None:
        main.__spec__ = None
    in_main = threading.current_thread() is threading.main_thread()
    old_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None
    try:
        yield
    finally:
        if in_main:
            signal.signal(signal.SIGINT, old_sigint)
        if main is not None:
            main.__dict__.update(hidden)
            main.__spec__ = spec
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# ---------------------------------------------------------------------------------------------
# Dask distributed
# ---------------------------------------------------------------------------------------------

def _problem_data(blob: bytes) -> bytes:
    """One segmentation problem's pickled data, as a task result (see run_tasks_dask)."""
    return blob


def _dask_chain(task_id, data, cfg_dict, seed, topic, stop_name):
    """One chain on a Dask worker: progress as worker events on ``topic``; stops when the run's
    Event ``stop_name`` is set (looked at every ``STOP_POLL_S``)."""
    from distributed import Event, get_worker

    from lfd_segmentation.config import SegmentationConfig
    from lfd_segmentation.sampler import run_chain

    # the problem's data as pickled bytes: Dask would hand over its NumPy arrays read-only, for which
    # numba compiles (and does not cache) other versions of the kernels: ~20 s and slower sweeps, measured
    seqs, d, S0_diag, frozen = pickle.loads(data)
    cfg = SegmentationConfig.from_dict(cfg_dict)
    worker = get_worker()
    stop = Event(stop_name)
    last = [time.monotonic()]

    def report(it, ll, k):
        worker.log_event(topic, [int(task_id[0]), int(task_id[1]), int(it), float(ll), int(k)])

    def should_stop() -> bool:
        now = time.monotonic()
        if now - last[0] < STOP_POLL_S:
            return False
        last[0] = now
        return bool(stop.is_set())

    return tuple(task_id), run_chain(seqs, d, cfg, seed, S0_diag, frozen, report=report, should_stop=should_stop)


def _where(cluster: str) -> str:
    return f"the Dask scheduler at {cluster}" if cluster else "the local Dask cluster"


def connect(cluster: str, jobs: int, connect_timeout: float | None = None, worker_timeout: float | None = None):
    """A checked ``(client, local_cluster_or_None)``: reachable, with workers that run our sampler code.
    DataError (one line) otherwise, before any chain is sent."""
    import logging

    connect_timeout = CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout
    worker_timeout = WORKER_TIMEOUT_S if worker_timeout is None else worker_timeout

    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:   # pragma: no cover - a broken set-up
        raise DataError(f"executor 'dask' needs the dask and distributed packages ({exc}); run tools/setup.sh") from exc
    local = None
    try:
        if cluster:
            try:
                client = Client(cluster, timeout=connect_timeout, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise DataError(f"cannot reach the Dask scheduler at {cluster} within {connect_timeout:g} s ({exc}); "
                                f"start it with `dask scheduler` and workers with `dask worker {cluster}`, or give no "
                                f"cluster address for a local one") from None
        else:
            import dask

            # no statistical profiler sampling the chains' stacks every 10 ms (it costs CPU time in their threads)
            with spawn_environment(), dask.config.set({"distributed.worker.profile.enabled": False}):
                local = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True,
                                     dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(local, set_as_default=False)
    except DataError:
        raise
    except Exception as exc:
        if local is not None:
            local.close()
        raise DataError(f"cannot start a client of {_where(cluster)}: {type(exc).__name__}: {exc}") from exc
    try:
        try:
            client.wait_for_workers(1, timeout=worker_timeout)
        except (TimeoutError, OSError):
            raise DataError(f"{_where(cluster)} has no workers (none joined within {worker_timeout:g} s); start "
                            f"some with `dask worker {cluster or 'ADDRESS'}`") from None
        mine = code_fingerprint()
        try:
            probes = client.run(_probe)
        except Exception as exc:
            raise DataError(f"the workers of {_where(cluster)} cannot run lfd's chains ({type(exc).__name__}: {exc}); "
                            f"every worker needs lfd set up (tools/setup.sh) and started from it, e.g. "
                            f"`tools/with-overlay .venv/bin/dask worker {cluster or 'ADDRESS'}`") from None
        other = sorted(w for w, p in probes.items() if p["fingerprint"] != mine)
        if other:
            p = probes[other[0]]
            raise DataError(f"{len(other)} worker(s) of {_where(cluster)} run other lfd_segmentation code than this "
                            f"process (e.g. {other[0]}: {p['path']}); the same seed would not give the same result")
    except BaseException:
        client.close()
        if local is not None:
            local.close()
        raise
    return client, local


def run_tasks_dask(tasks, cluster: str, jobs: int, emit, done_count, cancel) -> dict:
    """Run core.run_problems' chain tasks ``((problem, chain), seqs, d, config_dict, seed, S0_diag,
    frozen)`` on Dask; ``emit(task_id, it, ll, k)`` gets the chains' progress in this thread. Returns
    ``{task_id: ChainResult}``. A worker's exception is re-raised here (a DataError as it is)."""
    from distributed.scheduler import KilledWorker

    from lfd_segmentation.sampler import SegmentationCancelled

    client, local = connect(cluster, jobs if jobs > 0 else len(tasks))
    run_id = uuid.uuid4().hex[:12]
    topic, stop_name = f"lfd-segmentation-{run_id}", f"lfd-segmentation-stop-{run_id}"
    events: queue_mod.Queue = queue_mod.Queue()
    results, futures = {}, []
    try:
        client.subscribe_topic(topic, lambda event: events.put(event[1]))
        # each problem's data travels once, not once per chain. It is a task's result, not
        # scattered data: the scheduler holds the task, so when the worker that keeps the data
        # dies it is recomputed there, where scattered data would be lost with its chains.
        data, task_of = {}, {}
        for task_id, seqs, d, cfg_dict, seed, S0_diag, frozen in tasks:
            pi = task_id[0]
            if pi not in data:
                data[pi] = client.submit(_problem_data, pickle.dumps((seqs, d, S0_diag, frozen), protocol=pickle.HIGHEST_PROTOCOL),
                                         key=f"lfd-data-{run_id}-{pi}", pure=False)
            futures.append(client.submit(_dask_chain, task_id, data[pi], cfg_dict, seed, topic, stop_name,
                                         key=f"lfd-chain-{run_id}-{pi}-{task_id[1]}", pure=False))
            task_of[futures[-1].key] = task_id
        pending = set(futures)

        def drain(timeout: float = 0.0) -> None:
            try:
                item = events.get(timeout=timeout) if timeout > 0 else events.get_nowait()
                while True:
                    pi, c, it, ll, k = item
                    emit((pi, c), it, ll, k)
                    item = events.get_nowait()
            except queue_mod.Empty:
                pass

        while pending:
            if cancel is not None and cancel.is_set():
                raise SegmentationCancelled("segmentation cancelled")
            drain(0.05)     # progress for at most 50 ms, then look at cancel and results again
            for f in [f for f in pending if f.done()]:
                pending.discard(f)
                try:
                    tid, res = f.result()
                except DataError:
                    raise
                except KilledWorker as exc:
                    pi, c = task_of[f.key]
                    raise DataError(f"chain {c} of segmentation problem {pi} (one arm) was lost: {exc}") from None
                except Exception as exc:
                    if f.status == "cancelled" or type(exc).__name__ in ("CancelledError", "FutureCancelledError"):
                        raise DataError(f"{_where(cluster)} dropped the chains ({type(exc).__name__}: {exc}); "
                                        f"was it stopped or restarted?") from None
                    raise
                results[tid] = res
                done_count[0] += 1
        time.sleep(0.05)   # the last chains' final progress events
        drain()
    except BaseException:
        # tell running chains to stop, drop the queued ones, and close in the background so that a
        # cancel returns at once
        def _stop():
            from distributed import Event

            with contextlib.suppress(Exception):
                Event(stop_name, client=client).set()
                client.cancel(futures, force=True)
            with contextlib.suppress(Exception):
                client.close()
            if local is not None:
                with contextlib.suppress(Exception):
                    local.close()
        threading.Thread(target=_stop, name="lfd-segmentation-dask-stop", daemon=True).start()
        raise
    with contextlib.suppress(Exception):
        client.unsubscribe_topic(topic)
    client.close()
    if local is not None:
        local.close()
    return results
