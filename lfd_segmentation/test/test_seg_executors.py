"""The segmentation's chains on a Dask cluster (lfd_segmentation.executors; issue 15): the same seed
gives the same segmentation as the local executor, also when a worker dies in the middle of a chain
(Dask reruns the chain from its seed on another worker), a chain lost for good is an error naming it,
and bad settings or an unreachable scheduler are one-line errors before any chain runs."""
from __future__ import annotations

import argparse
import os
import signal
import socket
import time

import numpy as np
import pytest

from lfd_data import DataError
from lfd_segmentation import SegmentationConfig, fit, segment_demonstrations
from lfd_segmentation import executors
from seg_helpers import pick_and_place_demos

# 2 chains of a small two-demonstration problem: each runs for about 0.4 s (4 ms a sweep on an idle
# machine), long enough to kill its worker in the middle
CFG = SegmentationConfig(chains=2, iterations=100, seed=7, progress_every=5)


@pytest.fixture(scope="module")
def demos():
    return pick_and_place_demos(2, seed=3)[0]


@pytest.fixture(scope="module")
def local_result(demos):
    return segment_demonstrations(demos, CFG.replace(jobs=1))


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 worker processes started here, through the executor's own connect()."""
    client, local = executors.connect("", 2)
    pids = client.run(os.getpid)
    assert len(pids) == 2
    yield client, local
    client.close()
    local.close()


def test_executor_settings_are_checked_without_the_network(capsys):
    for bad, match in ((dict(executor="ray"), "executor must be one of local, dask"),
                       (dict(cluster="tcp://10.0.0.1:8786"), "needs executor 'dask'"),
                       (dict(executor="dask", cluster="tcp://host:99999"), "not a Dask scheduler address"),
                       (dict(executor="dask", cluster="http://host:8786"), "not a Dask scheduler address"),
                       (dict(executor="dask", cluster="two words"), "not a Dask scheduler address")):
        with pytest.raises(DataError, match=match):
            SegmentationConfig(**bad).check()
    for good in ("", "tcp://127.0.0.1:8786", "scheduler-host:8786", "tls://[::1]:8786", "tcp://node-3"):
        SegmentationConfig(executor="dask", cluster=good).check()
    # the command line: --cluster implies the dask executor; a bad address stops it before any input is read
    from lfd_segmentation import cli

    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    args = p.parse_args(["no-such-input.npz", "--out", "x.json", "--cluster", "tcp://host:0x1f"])
    assert cli.executor_fields(args) == {"executor": "dask", "cluster": "tcp://host:0x1f"}
    assert cli.run(args) == 2
    err = capsys.readouterr().err
    assert "is not a Dask scheduler address" in err and "no-such-input" not in err
    args = p.parse_args(["x.npz", "--out", "x.json", "--executor", "local", "--cluster", "tcp://h:8786"])
    assert cli.run(args) == 2 and "needs executor 'dask'" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_a_clear_error_before_any_chain(monkeypatch):
    with socket.socket() as s:          # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    seen = []
    t0 = time.monotonic()
    with pytest.raises(DataError, match=rf"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 1 s"):
        fit([np.random.default_rng(0).normal(size=(50, 2))], CFG.replace(executor="dask", cluster=f"tcp://127.0.0.1:{port}"),
            progress=seen.append)
    assert time.monotonic() - t0 < 8.0 and not seen


def _killer(client, killed):
    """A progress callback that kills the process of the worker running the reporting chain, once."""
    pids = client.run(os.getpid)

    def progress(p):
        if not killed:   # the chain's task key ends in -<problem>-<chain> (executors.run_tasks_dask)
            busy = [w for w, keys in client.processing().items() if any(k.endswith(f"-0-{p.chain}") for k in keys)]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append((p.chain, p.iteration, busy[0]))
    return progress


def test_same_seed_same_segmentation_on_dask_even_when_a_worker_dies(demos, local_result, cluster):
    client, local = cluster
    seen, killed = [], []
    kill = _killer(client, killed)

    def progress(p):
        seen.append((p.chain, p.iteration))
        kill(p)

    res = segment_demonstrations(demos, CFG.replace(executor="dask", cluster=local.scheduler_address), progress=progress)
    assert killed, "no chain's worker was found busy at any progress report"
    assert executors.result_fingerprint(res) == executors.result_fingerprint(local_result)
    assert res.model["config"]["executor"] == "dask"
    # the killed worker's chain ran again from its start (its progress went back or repeated), to the end
    rerun = [c for c in range(CFG.chains) if any(b <= a for a, b in zip([i for ch, i in seen if ch == c],
                                                                         [i for ch, i in seen if ch == c][1:]))]
    assert len(rerun) == 1, (killed, seen)
    assert {c for c, it in seen if it == CFG.iterations} == set(range(CFG.chains)), seen


def test_a_chain_lost_for_good_is_an_error_naming_it_and_the_other_chains_stop(demos, cluster):
    client, local = cluster
    client.wait_for_workers(2, timeout=60)      # the worker killed above is back (its nanny restarts it)
    killed = []
    saved = local.scheduler.allowed_failures
    local.scheduler.allowed_failures = 0        # no rerun: the first death loses the chain
    try:
        with pytest.raises(DataError, match=r"chain [01] of segmentation problem 0 \(one arm\) was lost"):
            segment_demonstrations(demos, CFG.replace(executor="dask", cluster=local.scheduler_address,
                                                      iterations=50 * CFG.iterations), progress=_killer(client, killed))
    finally:
        local.scheduler.allowed_failures = saved
    assert killed
    # the surviving chain (50 x longer than above) was told to stop: its worker is free within seconds
    t0 = time.monotonic()
    while any(client.processing().values()) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not any(client.processing().values()), client.processing()


def test_workers_running_other_sampler_code_are_refused(cluster, monkeypatch):
    client, local = cluster
    monkeypatch.setattr(executors, "code_fingerprint", lambda: "0123456789abcdef")   # as if this process had other code
    with pytest.raises(DataError, match=r"[12] worker\(s\) of the Dask scheduler at .* run other lfd_segmentation code"):
        executors.connect(local.scheduler_address, 2)


def test_segmentation_node_takes_the_executor_and_cluster_parameters():
    """segmentation_node's `executor` / `cluster` parameters reach the config its jobs run with, and a
    bad pair refuses the request (in this process, no job)."""
    import rclpy
    from rclpy.parameter import Parameter

    from lfd_msgs.srv import SegmentDemonstrations
    from lfd_segmentation.node import SegmentationNode

    started = not rclpy.ok()
    if started:
        rclpy.init()
    node = SegmentationNode()
    try:
        req = SegmentDemonstrations.Request(seed=-1)
        cfg = node._config(req)
        assert (cfg.executor, cfg.cluster) == ("local", "")
        node.set_parameters([Parameter("executor", value="dask"), Parameter("cluster", value="tcp://scheduler:8786")])
        cfg = node._config(req)
        assert (cfg.executor, cfg.cluster) == ("dask", "tcp://scheduler:8786")
        node.set_parameters([Parameter("executor", value="local")])
        with pytest.raises(DataError, match="needs executor 'dask'"):
            node._config(req)
    finally:
        node.destroy_node()
        if started:
            rclpy.shutdown()
