"""Tests of simulate.validation.executor: one map interface, serial / local processes / dask.

The truth for ``map`` is the plain list comprehension ``[f(x) for x in items]``
computed here; the backends must return exactly that, in input order, whatever
order the tasks finish in.
"""

from __future__ import annotations

import math
import os
import socket
import time

import pytest

from simulate.validation import executor
from simulate.validation.executor import DaskExecutor, Executor, LocalExecutor, make_executor


def slow_square(x: int) -> int:
    """x², the early items sleeping longest so that they finish last."""
    time.sleep(0.05 * max(0, 4 - x))
    return x * x


def fails_on_three(x: int) -> float:
    if x == 3:
        raise ValueError(f"three is bad ({x})")
    return 1.0 / (x + 1)


def worker_environment(_: object) -> dict:
    return {name: os.environ.get(name) for name in executor.THREAD_LIMITS} | {
        "pid": os.getpid()}


ITEMS = list(range(8))
EXPECTED = [x * x for x in ITEMS]


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------- same results


def test_serial_runs_in_this_process_in_order():
    with make_executor(1) as ex:
        assert isinstance(ex, LocalExecutor) and isinstance(ex, Executor)
        assert ex.backend == "serial"
        assert ex.map(slow_square, ITEMS, progress=False) == EXPECTED
        assert ex.map(worker_environment, [0], progress=False)[0]["pid"] == os.getpid()
        assert ex.map(slow_square, [], progress=False) == []


def test_two_processes_same_list_one_thread_each():
    with make_executor(2) as ex:
        assert ex.backend == "processes"
        # the early items finish last: order must come from the input, not completion
        assert ex.map(slow_square, ITEMS, progress=False) == EXPECTED
        envs = ex.map(worker_environment, range(4), progress=False)
    assert {e["pid"] for e in envs} - {os.getpid()}  # not in this process
    assert os.getpid() not in {e["pid"] for e in envs}
    for e in envs:
        assert all(e[name] == "1" for name in executor.THREAD_LIMITS)


def test_dask_local_cluster_same_list(cluster):
    with make_executor(scheduler=cluster.scheduler_address) as ex:
        assert isinstance(ex, DaskExecutor) and isinstance(ex, Executor)
        assert ex.n_workers() == 2
        assert ex.map(slow_square, ITEMS, progress=False) == EXPECTED
        # equal items stay separate tasks (no deduplication changes the list)
        assert ex.map(slow_square, [2, 2, 2], progress=False) == [4, 4, 4]


# --------------------------------------------------------------------------- failures


def test_exception_carries_item_index_serial_and_processes():
    for workers in (1, 2):
        with make_executor(workers) as ex, pytest.raises(ValueError) as info:
            ex.map(fails_on_three, range(6), desc="demo", progress=False)
        assert str(info.value) == "demo item 3: three is bad (3)"
        assert info.value.task_index == 3
        # the executor stays usable after a failed map
        with make_executor(workers) as ex:
            assert ex.map(fails_on_three, [0, 1], progress=False) == [1.0, 0.5]


def test_exception_carries_item_index_dask(cluster):
    with make_executor(scheduler=cluster.scheduler_address) as ex:
        with pytest.raises(ValueError, match=r"^item 3: three is bad \(3\)$"):
            ex.map(fails_on_three, range(6), progress=False)
        with pytest.raises(ValueError, match=r"^sqrt item 1: math domain error$"):
            ex.map(math.sqrt, [4.0, -1.0], desc="sqrt", progress=False)
        assert ex.map(math.sqrt, [4.0, 9.0], progress=False) == [2.0, 3.0]


def test_task_failed_without_string_message():
    exc = executor.task_failed(KeyError(5), 7)
    assert isinstance(exc, KeyError) and exc.args == ("item 7: 5",)


def test_bad_address_is_a_value_error_naming_it():
    address = f"tcp://127.0.0.1:{free_port()}"   # nothing listens there
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=f"--scheduler {address}: no dask scheduler"):
        make_executor(scheduler=address, connect_timeout=0.5)
    assert time.perf_counter() - t0 < 10  # a short timeout, not dask's default
    with pytest.raises(ValueError, match="--scheduler nonsense://x"):
        make_executor(scheduler="nonsense://x")


def test_bad_workers():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="--workers must be an integer >= 1"):
            make_executor(bad)
    with pytest.raises(ValueError, match="--workers 2 and --scheduler exclude each other"):
        make_executor(2, "tcp://127.0.0.1:1")


def test_missing_distributed_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ValueError) as info:
        make_executor(scheduler="tcp://127.0.0.1:8786")
    assert str(info.value) == ("--scheduler needs the optional extra: "
                               "pip install 'granular-dos[dist]'")
