"""The warm interpreter behind ``tests/warm_python.py``: imports what the project's scripts import,
then forks one child per request and runs the script in it as ``python script args…`` would.

Protocol (one JSON object per line): a request on stdin ``{"argv", "cwd", "env", "out", "err",
"status"}`` (``argv``: a script path and its arguments, or ``-m``, a module and its arguments),
the reply on stdout ``{"pid": …}``. When a child ends, its return code as ``subprocess.Popen``
reports it (the exit status, or −signal) is written to the ``status`` file (atomically).
The server ends when its stdin closes.

The server stays single-threaded and runs no torch operation before forking, so that each child
starts from a plain copy of the imported modules.
"""

from __future__ import annotations

import io
import json
import os
import resource
import runpy
import select
import signal
import sys
import traceback


def _preload() -> None:
    # what the scripts under train/ and eval/ import first; plus one env step, which loads the
    # numba kernels from their cache
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot
    import stable_baselines3  # noqa: F401
    import torch  # noqa: F401
    import yaml  # noqa: F401

    import dg_env
    import dg_env.agents
    import dg_env.analysis.evaluation
    import dg_env.training

    env = dg_env.make("nominal")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()


def _stdio(unbuffered: bool) -> None:
    # fresh text streams over fds 1 and 2, buffered as a new interpreter's are when they are
    # files: stdout by blocks (unless PYTHONUNBUFFERED), stderr by lines
    sys.stdout = io.TextIOWrapper(
        io.FileIO(1, "w", closefd=False) if unbuffered else io.BufferedWriter(io.FileIO(1, "w")),
        encoding="utf-8",
        write_through=unbuffered,
    )
    sys.stderr = io.TextIOWrapper(
        io.BufferedWriter(io.FileIO(2, "w")), encoding="utf-8", line_buffering=True
    )


def _child(request: dict) -> None:
    # runs in the forked child; never returns
    code = 1
    try:
        os.setsid()  # its own process group, as Popen(start_new_session=True)
        for fd, path in ((1, request["out"]), (2, request["err"])):
            target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
            os.dup2(target, fd)
            os.close(target)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        os.chdir(request["cwd"])
        if request.get("file_size_limit") is not None:  # ulimit -f, as a preexec_fn would set it
            limit = int(request["file_size_limit"])
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        os.environ.clear()
        os.environ.update(request["env"])
        _stdio(bool(request["env"].get("PYTHONUNBUFFERED")))
        argv = request["argv"]
        try:
            if argv[0] == "-m":  # python -m module args…: sys.path[0] is the working directory
                sys.argv = argv[1:]
                sys.path[0] = os.getcwd()
                runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
            else:
                sys.argv = list(argv)
                sys.path[0] = os.path.dirname(os.path.abspath(argv[0]))
                runpy.run_path(argv[0], run_name="__main__")
            code = 0
        except SystemExit as exit_:
            if exit_.code is None:
                code = 0
            elif isinstance(exit_.code, int):
                code = exit_.code
            else:
                print(exit_.code, file=sys.stderr)
                code = 1
        except KeyboardInterrupt:
            traceback.print_exc()
            sys.stdout.flush()
            sys.stderr.flush()
            # as an interpreter ends on an uncaught KeyboardInterrupt: killed by SIGINT
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGINT)
        except BaseException:
            traceback.print_exc()
            code = 1
        import atexit

        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
    finally:
        os._exit(code)


def _write_status(path: str, returncode: int) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        f.write(str(returncode))
    os.replace(tmp, path)


def main() -> None:
    _preload()
    children: dict[int, str] = {}
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    stdin = sys.stdin.buffer
    while True:
        readable, _, _ = select.select([stdin], [], [], 0.02)
        if readable:
            line = stdin.readline()
            if not line:
                return
            request = json.loads(line)
            pid = os.fork()
            if pid == 0:
                _child(request)
            children[pid] = request["status"]
            sys.stdout.write(json.dumps({"pid": pid}) + "\n")
            sys.stdout.flush()
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            path = children.pop(pid, None)
            if path is not None:
                code = os.waitstatus_to_exitcode(status)
                _write_status(path, code)


if __name__ == "__main__":
    main()
