"""The Ray layer of ``tv sweep`` (thin): start or join a Ray runtime, one task per run.

`ray_runtime` starts a private local runtime (``ray.init(address="local", num_cpus=N,
include_dashboard=False)``, object store capped at `OBJECT_STORE_BYTES`) or joins an existing
cluster (``address="auto"`` or ``"HOST:PORT"`` of a ``ray start --head``), and shuts it down
(leaves the cluster) on exit. Every task runs with one BLAS/OpenMP/numba thread (`THREAD_ENV`)
and ``torch.set_num_threads(spec.cpus)``.

`run_on_ray` submits one task per `RunSpec` (at most ``capacity`` CPUs' worth in flight, so the
runs in flight are the runs running), yields each result as it finishes, and on Ctrl-C (or when
the caller closes the generator) cancels the tasks still in flight: finished runs keep their
folders and result.json, the cancelled ones have none and run again on resume. A task that dies
(worker crash, out of memory) gives a "failed" result with Ray's error; tasks are not retried.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tv_rl_tuner.training.sweep import (
    RESULT_FILE,
    RunSpec,
    TrainCommand,
    error_text,
    make_result,
    run_one,
    write_json_atomic,
)

#: Object store of a local runtime, bytes (results are small dicts; Ray's floor is 75 MiB).
OBJECT_STORE_BYTES = 128 * 2**20
#: One thread per task for every numeric library a run touches.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}
#: Seconds a driver keeps retrying to reach the GCS of ``--address HOST:PORT`` (Ray: ~20).
CONNECT_WAIT_S = 10


class RayConnectError(RuntimeError):
    """The Ray cluster of ``--address`` cannot be reached or joined."""


def local_cpus() -> int:
    """CPUs this process may use (affinity mask), ≥ 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """Raise `RayConnectError` unless a TCP connection to ``HOST:PORT`` opens (fails fast where
    Ray would retry for minutes); ``auto`` is left to Ray."""
    if address == "auto":
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise RayConnectError(f"{address!r} is not auto or HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise RayConnectError(
            f"nothing answers at {address} ({exc.strerror or exc}); start a head there with "
            f"'ray start --head --port {port}'") from None


@contextmanager
def ray_runtime(address: str | None = None, cpus: int | None = None) -> Iterator[int]:
    """A Ray runtime for the sweep; yields the CPUs it may use at once.

    ``address`` None: a new local runtime with ``cpus`` CPUs (default `local_cpus`), no dashboard,
    object store `OBJECT_STORE_BYTES`. ``"auto"`` / ``"HOST:PORT"``: join that cluster (a cluster
    with token authentication needs ``RAY_AUTH_MODE=token`` and its token, see the README);
    yields ``cpus`` if given, else the cluster's CPUs. Raises `RayConnectError`. Ray's log
    lines below WARNING and the workers' output are not shown (each run has its train.log).
    If this process already runs Ray (``ray.init`` by the caller), that runtime is used and
    left running.
    """
    import ray

    if address is not None:
        check_reachable(address)
    if ray.is_initialized():  # a caller (a notebook, a test session) runs Ray: use it, keep it
        if address is not None:
            raise RayConnectError("this process already runs Ray; call without an address")
        yield cpus or max(1, int(ray.cluster_resources().get("CPU", 1)))
        return
    common: dict[str, Any] = {"runtime_env": {"env_vars": dict(THREAD_ENV)},
                              "log_to_driver": False, "logging_level": logging.WARNING}
    if address is None:
        n = cpus or local_cpus()
        # A new local runtime enables token authentication (Ray's default) and says so at
        # WARNING level on every start: not news for a private runtime, so not shown.
        auth_log = logging.getLogger("ray._private.authentication.authentication_token_setup")
        level = auth_log.level
        auth_log.setLevel(logging.ERROR)
        try:
            ray.init(address="local", num_cpus=n, include_dashboard=False,
                     object_store_memory=OBJECT_STORE_BYTES, **common)
        finally:
            auth_log.setLevel(level)
    else:
        os.environ.setdefault("RAY_gcs_server_port_wait_time_s", str(CONNECT_WAIT_S))
        try:
            ray.init(address=address, **common)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise RayConnectError(
                f"cannot join the Ray cluster at {address}: {error_text(exc)} (a cluster with "
                f"token authentication needs RAY_AUTH_MODE=token and its token in "
                f"~/.ray/auth_token or RAY_AUTH_TOKEN_PATH)") from None
        n = cpus or max(1, int(ray.cluster_resources().get("CPU", 1)))
    try:
        yield n
    finally:
        ray.shutdown()


def _task(spec: RunSpec, train_command: TrainCommand, cwd: str | None) -> dict[str, Any]:
    """Body of one Ray task: this worker's threads, the driver's folder, `run_one`."""
    os.environ.update(THREAD_ENV)
    import torch

    torch.set_num_threads(spec.cpus)
    if cwd is not None and os.path.isdir(cwd):
        os.chdir(cwd)  # relative paths in the options mean the same as on the driver
    return run_one(spec, train_command)


def run_on_ray(specs: Sequence[RunSpec], train_command: TrainCommand, capacity: int, *,
               poll: Callable[[list[RunSpec]], None] | None = None, poll_interval_s: float = 0.5,
               cwd: str | None = None) -> Iterator[dict[str, Any]]:
    """Run every spec as a Ray task inside a `ray_runtime`; yield each result when it finishes.

    At most ``capacity`` CPUs (sum of ``spec.cpus``) are in flight; ``poll(in_flight_specs)``
    is called about every ``poll_interval_s`` seconds (progress display). ``cwd`` is the folder
    the tasks run in (default: this process's). Closing the generator or a KeyboardInterrupt
    cancels the tasks in flight (force: their workers are killed).
    """
    import ray

    remote = ray.remote(num_cpus=1, max_retries=0)(_task)
    cwd = cwd if cwd is not None else os.getcwd()
    queue = list(specs)
    in_flight: dict[Any, RunSpec] = {}
    try:
        while queue or in_flight:
            used = sum(s.cpus for s in in_flight.values())
            while queue and (not in_flight or used + queue[0].cpus <= capacity):
                spec = queue.pop(0)
                ref = remote.options(num_cpus=spec.cpus).remote(spec, train_command, cwd)
                in_flight[ref] = spec
                used += spec.cpus
            done, _ = ray.wait(list(in_flight), num_returns=1, timeout=poll_interval_s)
            if poll is not None:
                poll(list(in_flight.values()))
            for ref in done:
                spec = in_flight.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    result = _crashed(spec, exc)
                yield result
    finally:
        for ref in in_flight:
            ray.cancel(ref, force=True)


def _crashed(spec: RunSpec, exc: Exception) -> dict[str, Any]:
    """The result of a task that died; written to its folder when this machine reaches it."""
    result = make_result(spec, "failed", f"ray: {error_text(exc)}")
    try:
        write_json_atomic(Path(spec.dir) / RESULT_FILE, result)
    except OSError:
        pass
    return result
