"""``python script args…`` for the tests, without paying the interpreter's start-up each time.

A script run by the tests spends about 4 s importing torch, Stable-Baselines3 and the package
before it does anything; the suite runs such scripts about a hundred times. Here one warm
interpreter per pytest worker (``tests/warm_server.py``) imports them once, and each run is a
forked child of it that executes the script as ``__main__`` (its own process, process group,
working directory, environment, stdin from /dev/null, stdout and stderr to files). What a script
does after its imports is exactly what it does in a fresh interpreter; the tests about a fresh
interpreter itself (first steps under ``-W error``, Ray hidden, the installed wheel, a module
prefix in ``gym.make``) keep ``subprocess``.

A run falls back to a real subprocess where the fork would differ from it: an environment that
differs from the server's in what an interpreter reads at start-up (``PYTHON*`` other than
``PYTHONUNBUFFERED``, the BLAS thread counts, ``MPLBACKEND``), an argv that is not a script
path or ``-m module``, or ``DG_ENV_TESTS_COLD=1`` (every run cold, to compare).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO, Any

SERVER = Path(__file__).with_name("warm_server.py")
_STARTUP_KEYS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "MPLBACKEND")
_lock = threading.Lock()
_server: subprocess.Popen[str] | None = None
_server_env: dict[str, str] = {}


def _startup_view(env: dict[str, str]) -> dict[str, str]:
    return {
        k: v
        for k, v in env.items()
        if k in _STARTUP_KEYS
        or (k.startswith("PYTHON") and k not in ("PYTHONUNBUFFERED", "PYTHONDONTWRITEBYTECODE"))
    }


def _server_for(env: dict[str, str]) -> subprocess.Popen[str] | None:
    # the worker's warm interpreter, started on first use; None where env needs a cold start
    global _server, _server_env
    if os.environ.get("DG_ENV_TESTS_COLD") == "1":
        return None
    if _server is None:
        _server_env = {**os.environ, "MPLBACKEND": "Agg"}
        for key in _STARTUP_KEYS[:3]:
            _server_env.setdefault(key, "1")
        _server = subprocess.Popen(
            [sys.executable, str(SERVER)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=_server_env,
            text=True,
        )
        assert _server.stdout is not None
        if _server.stdout.readline().strip() != "ready":
            raise RuntimeError("the warm interpreter (tests/warm_server.py) did not start")
    if _startup_view(env) != _startup_view(_server_env):
        return None
    return _server


class WarmProcess:
    """The part of ``subprocess.Popen``'s interface the tests use, for a forked child."""

    def __init__(self, pid: int, argv: list[str], status: Path) -> None:
        self.pid, self.args, self._status = pid, argv, status
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None and self._status.is_file():
            self.returncode = int(self._status.read_text())
            shutil.rmtree(self._status.parent, ignore_errors=True)  # its own temporary folder
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            time.sleep(0.02)
        assert self.returncode is not None
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)


def popen(
    argv: list[str],
    *,
    cwd: Path | str,
    env: dict[str, str],
    stdout: Path,
    stderr: Path | None = None,
    file_size_limit: int | None = None,
) -> WarmProcess | subprocess.Popen[bytes]:
    """Start ``python argv…`` (a script path and its arguments, or ``-m module …``), stdout to
    the file ``stdout`` and stderr to ``stderr`` (or the same file), in its own process group;
    ``file_size_limit``: each file it writes at most that many bytes (``ulimit -f``)."""
    stdout.write_bytes(b"")
    if stderr is not None:
        stderr.write_bytes(b"")
    scripted = bool(argv) and (str(argv[0]).endswith(".py") or (argv[0] == "-m" and len(argv) > 1))
    server = _server_for(env) if scripted else None
    if server is None:
        out: IO[Any] = stdout.open("ab")
        err: IO[Any] | int = stderr.open("ab") if stderr is not None else subprocess.STDOUT

        def limit() -> None:
            if file_size_limit is not None:
                resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

        with out:
            proc = subprocess.Popen(
                [sys.executable, *argv],
                cwd=cwd,
                env=env,
                stdout=out,
                stderr=err,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                preexec_fn=limit,
            )
        if not isinstance(err, int):
            err.close()
        return proc
    status = Path(tempfile.mkdtemp(prefix="warm-")) / "status"
    request = {
        "argv": [str(a) for a in argv],
        "cwd": str(cwd),
        "env": dict(env),
        "out": str(stdout),
        "err": str(stderr if stderr is not None else stdout),
        "status": str(status),
        "file_size_limit": file_size_limit,
    }
    with _lock:
        assert server.stdin is not None and server.stdout is not None
        server.stdin.write(json.dumps(request) + "\n")
        server.stdin.flush()
        pid = json.loads(server.stdout.readline())["pid"]
    return WarmProcess(pid, [sys.executable, *argv], status)


def run(
    argv: list[str],
    *,
    cwd: Path | str,
    env: dict[str, str],
    timeout: float,
    file_size_limit: int | None = None,
) -> subprocess.CompletedProcess[str]:
    """``subprocess.run([python, *argv], capture_output=True, text=True, timeout=…)``, warm
    (``file_size_limit``: as :func:`popen`)."""
    folder = Path(tempfile.mkdtemp(prefix="warm-run-"))
    out, err = folder / "stdout", folder / "stderr"
    proc = popen(argv, cwd=cwd, env=env, stdout=out, stderr=err, file_size_limit=file_size_limit)
    try:
        code = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise
    try:
        return subprocess.CompletedProcess(
            [sys.executable, *argv],
            code,
            out.read_text(errors="replace"),
            err.read_text(errors="replace"),
        )
    finally:
        shutil.rmtree(folder, ignore_errors=True)
