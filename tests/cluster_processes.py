"""A dask cluster of separate processes on loopback, started the way a user starts one
on nodes (``dask scheduler``, then ``dask worker`` per node, each its own command line),
for tests/test_cluster.py.

Every process is started in a session (process group) of its own, so that a kill of a
"node" takes the nanny and its worker process together, and :meth:`LoopbackCluster.close`
(SIGKILL to every group) leaves nothing behind whatever the test's outcome.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

#: The thread pools a worker must run with (what ``dask worker`` sets by default, and
#: the rest of the list the loky workers get): one thread each.
THREAD_ENV = {var: "1" for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                   "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now (the OS's choice)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def dask_command() -> list[str]:
    """``dask`` of this environment (the console script beside this Python)."""
    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dask"]


class LoopbackCluster:
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1 (see module)."""

    def __init__(self, workdir: Path, log_dir: Path) -> None:
        self.workdir, self.log_dir = workdir, log_dir
        workdir.mkdir(parents=True, exist_ok=True)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: list[subprocess.Popen] = []
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self.address = ""

    def _start(self, name: str, command: list[str], env: dict[str, str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "ab")  # noqa: SIM115 - kept by the child
        proc = subprocess.Popen(command, cwd=self.workdir, stdout=log, stderr=log,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                env={**os.environ, **THREAD_ENV, **env})
        log.close()
        self.processes.append(proc)
        return proc

    def start_scheduler(self) -> str:
        """``dask scheduler --host 127.0.0.1 --port P --no-dashboard``; its address."""
        port = free_port()
        self.scheduler = self._start(
            f"scheduler-{port}",
            [*dask_command(), "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], {})
        self.address = f"tcp://127.0.0.1:{port}"
        return self.address

    def start_worker(self, name: str, *extra: str, env: dict[str, str] | None = None
                     ) -> subprocess.Popen:
        """``dask worker ADDRESS --nthreads 1 --nworkers 1 --name NAME --no-dashboard``
        (with ``extra`` arguments, e.g. ``--preload``), ``env`` added."""
        proc = self._start(
            f"worker-{name}",
            [*dask_command(), "worker", self.address, "--nthreads", "1", "--nworkers", "1",
             "--name", name, "--no-dashboard", "--host", "127.0.0.1",
             "--local-directory", str(self.workdir / f"dask-{name}"), *extra],
            env or {})
        self.workers.append(proc)
        return proc

    def wait_for_workers(self, n: int, timeout: float = 90.0) -> None:
        """Until the scheduler has ``n`` workers (a client of this process asks it)."""
        from distributed import Client

        deadline = time.monotonic() + timeout
        while True:
            try:
                with Client(self.address, timeout=5, set_as_default=False) as client:
                    client.wait_for_workers(n, timeout=max(1.0, deadline - time.monotonic()))
                    return
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                self._check_alive()
                time.sleep(0.2)

    def wait_for_names(self, names: set[str], timeout: float = 90.0) -> None:
        """Until the scheduler's workers are exactly those named ``names`` (a killed one
        gone, a new one registered)."""
        from distributed import Client

        deadline = time.monotonic() + timeout
        with Client(self.address, timeout=10, set_as_default=False) as client:
            while True:
                workers = client.scheduler_info(n_workers=-1)["workers"].values()
                if {w.get("name") for w in workers} == names:
                    return
                if time.monotonic() > deadline:
                    raise TimeoutError(f"workers {sorted(names)} not there: {self.logs()}")
                time.sleep(0.1)

    def _check_alive(self) -> None:
        for proc in self.processes:
            if proc.poll() is not None and proc is self.scheduler:
                raise RuntimeError(f"the dask scheduler ended (exit {proc.returncode}): "
                                   f"{self.logs()}")

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL to the process group of ``proc`` (a node lost: nanny and worker)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=10)

    def stop(self, timeout: float = 30.0) -> float:
        """The shutdown docs/cluster.md gives: SIGTERM to the workers (each nanny closes
        its worker and leaves the scheduler), wait for them, then SIGTERM to the
        scheduler and wait; the seconds it took."""
        start = time.monotonic()
        for group in (self.workers, [self.scheduler] if self.scheduler else []):
            for proc in group:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, signal.SIGTERM)
            for proc in group:
                proc.wait(timeout=max(0.1, timeout - (time.monotonic() - start)))
        return time.monotonic() - start

    def close(self) -> None:
        for proc in self.processes:
            self.kill(proc)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-1500:]}"
                         for p in sorted(self.log_dir.glob("*.log")))
