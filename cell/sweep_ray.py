"""The sweep's engine: every configuration is one Ray task, on an embedded local Ray or on a
Ray cluster the user names.

* **Embedded** (``--workers N``, default all cores): ``ray.init(address="local")`` with N
  CPUs, no dashboard, no usage statistics, and every Ray server bound to 127.0.0.1. Ray turns a
  loopback ``_node_ip_address`` into the machine's routable address and then listens on all
  interfaces; ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (read when ray is imported) is Ray's own
  single-machine mode, the one it uses on macOS and Windows, in which the node address stays
  loopback and the servers bind to it. The workers import the checkout the driver imported
  (its root goes first on their ``PYTHONPATH``): same files, and numba's on-disk cache is shared.
* **Cluster** (``--address HOST:PORT``): the nodes have no checkout, so the job's runtime
  environment ships the five project packages (``py_modules``; Ray zips them by content hash
  into its object store and puts them on each worker's ``sys.path``). The nodes' Python
  environment must match the driver's: every task reports its versions and a mismatch stops the
  sweep (the results would not be reproducible).

Isolation: a worker process runs one configuration and exits (``max_calls=1``), so no module
state, cache or leftover Drake object of one configuration can reach the next. The driver keeps
at most N tasks in flight, so ``--workers`` also caps what a sweep takes from a shared cluster.
"""
from __future__ import annotations

import os
import platform
import socket
import sys
from pathlib import Path

from models.errors import InputError

PACKAGES = ("cell", "models", "planning", "perception", "quality")
PROJECT_ROOT = Path(__file__).resolve().parent.parent


def parse_address(text: str | None) -> str | None:
    if text is None:
        return None
    t = str(text).strip()
    hostport = t[len("ray://"):] if t.startswith("ray://") else t
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not (0 < int(port) < 65536):
        raise InputError("--address", t, "expected HOST:PORT of a running Ray cluster's head (e.g. 10.0.0.5:6379)")
    return t


def _host_port(address: str) -> tuple[str, int]:
    hostport = address[len("ray://"):] if address.startswith("ray://") else address
    host, _, port = hostport.rpartition(":")
    return host.strip("[]"), int(port)


def is_loopback(address: str | None) -> bool:
    return address is None or _host_port(address)[0] in ("127.0.0.1", "localhost", "::1")


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connect to the head first: ``ray.init`` retries an unreachable address for ever."""
    host, port = _host_port(address)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as e:
        raise InputError("--address", address, f"no Ray head answers there ({e.strerror or type(e).__name__})") from None


def _quiet_env(local: bool) -> None:
    """Environment Ray reads at import: no usage statistics; loopback only when embedded."""
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    if local:
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"


def _runtime_env(local: bool) -> dict:
    env_vars = {k: os.environ[k] for k in ("DRAKE_ALLOW_NETWORK",) if k in os.environ}
    env_vars["RAY_USAGE_STATS_ENABLED"] = "0"
    # one CPU per task: Ray sets OMP_NUM_THREADS=1; Mesa's llvmpipe (the headless EGL renderer)
    # would otherwise start one render thread per core in every worker
    env_vars["LP_NUM_THREADS"] = os.environ.get("LP_NUM_THREADS", "1")
    if local:
        tail = os.environ.get("PYTHONPATH")
        env_vars["PYTHONPATH"] = str(PROJECT_ROOT) + (os.pathsep + tail if tail else "")
        return {"env_vars": env_vars}
    return {"env_vars": env_vars, "py_modules": [str(PROJECT_ROOT / p) for p in PACKAGES],
            "excludes": ["__pycache__", "*.pyc"]}


class Engine:
    """A started (or joined) Ray and the record of it for ``sweep.json``."""

    def __init__(self, workers: int | None = None, address: str | None = None):
        self.address = parse_address(address)
        local = self.address is None
        # a head on this machine's loopback: the driver must stay on loopback too, or Ray turns
        # 127.0.0.1 into the routable address, where such a head does not listen
        _quiet_env(is_loopback(self.address))
        if self.address:
            check_reachable(self.address)
        import ray

        self.ray = ray
        self.owned = False
        if ray.is_initialized():       # e.g. a test module's shared Ray: use it, leave it running
            cpus = int(ray.cluster_resources().get("CPU", 1))
        else:
            kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False,
                      runtime_env=_runtime_env(local))
            try:
                if local:
                    cpus = workers or available_cores()
                    ray.init(address="local", num_cpus=cpus, _node_ip_address="127.0.0.1", **kw)
                else:
                    ray.init(address=self.address, **kw)
                    cpus = int(ray.cluster_resources().get("CPU", 1))
            except (ConnectionError, RuntimeError, ValueError) as e:
                raise InputError("--address" if self.address else "ray", self.address,
                                 f"cannot start or join Ray: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
            self.owned = True
        self.workers = workers or cpus
        self.node_ip = ray.util.get_node_ip_address()
        self.task = ray.remote(num_cpus=1, max_calls=1, max_retries=1)(_task)

    def record(self) -> dict:
        rec = {"name": "ray", "version": self.ray.__version__, "workers": self.workers}
        if self.address:
            rec["address"] = self.address
        else:
            rec["bind"] = self.node_ip
        return rec

    def describe(self) -> str:
        where = f"cluster {self.address}" if self.address else f"local, bound to {self.node_ip}"
        return f"ray {self.ray.__version__}, {self.workers} worker(s), {where}"

    def submit(self, *args):
        return self.task.remote(*args)

    def wait(self, refs, timeout):
        ready, _ = self.ray.wait(list(refs), num_returns=1, timeout=timeout)
        return ready

    def get(self, ref):
        """The task's value; an engine failure (a worker killed, out of memory) comes back as
        ``{"engine_error": ...}``: it says nothing about the configuration, so it is not a result."""
        from ray.exceptions import RayError

        try:
            return self.ray.get(ref)
        except RayError as e:
            return {"engine_error": f"{type(e).__name__}: {str(e).strip().splitlines()[-1] if str(e).strip() else ''}"}

    def cancel(self, refs) -> None:
        for ref in refs:
            try:
                self.ray.cancel(ref, force=True)
            except Exception:   # already finished, or Ray is going down with the Ctrl-C
                pass

    def shutdown(self) -> None:
        if self.owned and self.ray.is_initialized():
            self.ray.shutdown()


def available_cores() -> int:
    """The cores this process may use (a container's or taskset's share, not the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def worker_versions() -> dict:
    """What must agree between the driver and every worker for the results to be the same."""
    import numpy
    import pydrake

    import ray

    return {"python": platform.python_version(), "drake": getattr(pydrake, "__version__", "?"),
            "numpy": numpy.__version__, "ray": ray.__version__}


def _task(*args) -> dict:
    """Body of one Ray task (module-level so Ray pickles it by reference to this module)."""
    from .sweep import config_task

    out = config_task(*args)
    out["worker"] = worker_versions() | {"node": socket.gethostname(), "pid": os.getpid(), "argv0": sys.argv[0]}
    return out
