"""Dataclass → argparse for the flat scripts under eval/ and train/ (CleanRL's ``tyro`` style).

Each field of an ``Args`` dataclass becomes ``--field-name`` with its type, its default, and the
one-line docstring written under it as the help text; a number may carry inclusive bounds,
checked at parse time (every entry of a tuple) with an error naming the flag::

    @dataclass
    class Args:
        runs: int = field(default=1000, metadata={"lo": 2, "hi": 100_000})
        \"\"\"number of Monte Carlo runs\"\"\"

    args = parse_args(Args)

Field types: ``int``, ``float`` (never ``nan`` or ``inf``), ``str``, ``pathlib.Path``, ``bool``
(``--flag/--no-flag``) and ``tuple[int | float | str, ...]`` (several values).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import datetime
import inspect
import math
import os
import shlex
import signal
import sys
import textwrap
import time
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from dg_env.files.atomic import atomic_write_text, is_disk_full
from dg_env.files.folder_lock import FolderInUseError, FolderLock
from dg_env.params import Scenario
from dg_env.sim.memory import MemoryBudgetError, check_memory

T = TypeVar("T")


def field_docstrings(cls: type) -> dict[str, str]:
    """The string literal written right under each annotated field, base classes included
    (a subclass's docstring wins)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__[:-1]):
        docs.update(_own_field_docstrings(klass))
    return docs


def _own_field_docstrings(cls: type) -> dict[str, str]:
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    body = ast.parse(source).body[0]
    if not isinstance(body, ast.ClassDef):
        return {}
    docs: dict[str, str] = {}
    for node, nxt in zip(body.body, body.body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def build_parser(cls: type, description: str | None = None) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` with one option per field of the dataclass ``cls``.

    Raises
    ------
    TypeError
        If ``cls`` is not a dataclass, or a field has no default or an unsupported type.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    doc = description if description is not None else _description(cls)
    parser = argparse.ArgumentParser(
        description=doc, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    hints = typing.get_type_hints(cls)
    helps = field_docstrings(cls)
    for fld in dataclasses.fields(cls):
        if fld.default is not dataclasses.MISSING:
            default: Any = fld.default
        elif fld.default_factory is not dataclasses.MISSING:
            default = fld.default_factory()
        else:
            raise TypeError(f"{cls.__name__}.{fld.name}: every Args field needs a default")
        flag = "--" + fld.name.replace("_", "-")
        kind = hints[fld.name]
        # argparse %-formats help strings: a literal "10 %" must reach it as "10 %%"
        text = helps.get(fld.name, " ").replace("%", "%%")
        kwargs: dict[str, Any] = {"default": default, "help": text}
        if kind is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif kind in (int, float, str, Path):
            kwargs["type"] = kind
        elif typing.get_origin(kind) is tuple:
            item = typing.get_args(kind)[0]
            if item not in (int, float, str):
                raise TypeError(f"{cls.__name__}.{fld.name}: unsupported tuple type {kind}")
            kwargs.update(type=item, nargs="+")
        else:
            raise TypeError(f"{cls.__name__}.{fld.name}: unsupported field type {kind}")
        parser.add_argument(flag, dest=fld.name, **kwargs)
    return parser


def _description(cls: type) -> str | None:
    # a dataclass without a docstring gets its signature as __doc__: use the script's instead
    doc = inspect.getdoc(cls)
    if doc is None or doc.startswith(f"{cls.__name__}("):
        module = inspect.getmodule(cls)
        doc = inspect.getdoc(module) if module is not None else None
        return doc.split("\n\n")[0] if doc else None
    return doc


TIME_FIELD = "{time}"
"""Placeholder of an output path: replaced by the UTC time of the run (``20261216-163000``)."""


COMPLETE_MARKER = ".complete"
"""The file a script writes last into its output folder: the folder is whole where it exists, and
visibly partial (being written, or interrupted) where it does not."""
_HELD: list[FolderLock] = []  # the output folders this process holds, until it ends


def output_folder(path: Path, argument: str = "--out-dir", own: bool = True) -> Path:
    """The output folder ``path`` with ``{time}`` filled in, created and checked writable before
    any work (``SystemExit`` naming ``argument`` if it is not, or if it is empty: ``""`` and
    ``.`` would write into the current directory). Scripts default to ``runs/<script>/{time}``,
    outside the tracked files.

    ``own``: the folder is this run's alone (a script's ``--out-dir``): it is locked for the
    process's life (:class:`~dg_env.files.folder_lock.FolderLock`: a second run into it exits
    at once, naming the holder), and its :data:`COMPLETE_MARKER` is removed until
    :func:`mark_complete` writes it again. A folder shared by several runs (``--runs-dir``, a
    table's folder) is only created and checked.

    Examples
    --------
    >>> import tempfile
    >>> out = output_folder(Path(tempfile.mkdtemp()) / "eval" / "{time}")
    >>> out.is_dir(), "{time}" in str(out)
    (True, False)
    """
    if str(path).strip() in ("", "."):
        raise SystemExit(
            f"{argument}: give a folder (an empty path or '.' would write into the current "
            "directory; ./<name> names a folder there)"
        )
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%d-%H%M%S")
    folder = Path(str(path).replace(TIME_FIELD, stamp))
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SystemExit(f"{argument}: cannot write to {folder}: {exc.strerror or exc}") from exc
    if own:
        try:
            _HELD.append(FolderLock(folder, "one run at a time writes into an output folder"))
        except FolderInUseError as exc:
            raise SystemExit(f"{argument}: {exc}") from exc
        (folder / COMPLETE_MARKER).unlink(missing_ok=True)
    return folder


def mark_complete(folder: Path, command: Sequence[str] | None = None) -> None:
    """Write ``folder``'s :data:`COMPLETE_MARKER` (the command that wrote it, the time), last,
    atomically: every output before it is whole."""
    argv = list(sys.argv if command is None else command)
    text = f"{shlex.join(argv)}\ncompleted {time.strftime('%Y-%m-%dT%H:%M:%S')}\n"
    atomic_write_text(folder / COMPLETE_MARKER, text)


class _TerminatedError(Exception):
    """SIGTERM, raised where the process is, so that the same clean-up runs as for Ctrl-C."""


def run_script(main: Callable[[], Any], what: str = "") -> None:
    """Run a script's ``main()``: Ctrl-C (SIGINT) ends it with one line on stderr and exit status
    130, SIGTERM with one line and 143, a full disk (:data:`~dg_env.files.atomic.DISK_FULL`)
    with one line and 1, instead of a traceback; an output folder it was writing stays without
    its :data:`COMPLETE_MARKER` (visibly partial), every file in it whole (atomic writes)."""

    def terminate(signum: int, frame: Any) -> None:
        raise _TerminatedError

    signal.signal(signal.SIGTERM, terminate)
    name = what or Path(sys.argv[0]).name

    def partial() -> str:
        held = ", ".join(str(Path(lock.path).parent) for lock in _HELD)
        return f"; {held} is partial (no {COMPLETE_MARKER})" if held else ""

    try:
        main()
    except (KeyboardInterrupt, _TerminatedError) as exc:
        how = "interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt) else "terminated"
        print(f"{name}: {how}{partial()}", file=sys.stderr)
        raise SystemExit(130 if isinstance(exc, KeyboardInterrupt) else 143) from None
    except OSError as exc:
        if not is_disk_full(exc):
            raise
        print(
            f"{name}: no room to write {exc.filename or 'a file'} ({exc.strerror}){partial()}",
            file=sys.stderr,
        )
        raise SystemExit(1) from None


def given_path(path: Path) -> Path | None:
    """An optional path argument: None where it was left empty (a ``Path("")`` default).

    >>> given_path(Path("")), given_path(Path("a.yaml"))
    (None, PosixPath('a.yaml'))
    """
    return None if str(path) in ("", ".") else path


def require(condition: bool, argument: str, message: str) -> None:
    """Exit with ``<argument>: <message>`` unless ``condition`` (a command-line check).

    >>> require(True, "--seed", "must be >= 0")
    >>> require(False, "--seed", "must be >= 0, got -1")
    Traceback (most recent call last):
    ...
    SystemExit: --seed: must be >= 0, got -1
    """
    if not condition:
        raise SystemExit(f"{argument}: {message}")


def scenario_arguments(text: str, argument: str = "--scenarios") -> list[Scenario]:
    """The scenarios of a comma-separated argument (empty: every bundled one), loaded; one that
    does not load exits naming ``argument``."""
    from dg_env.scenarios import bundled_scenarios

    names = [n.strip() for n in text.split(",") if n.strip()] or sorted(bundled_scenarios())
    return [scenario_argument(n, argument) for n in names]


def scenario_argument(text: str, argument: str = "--scenario") -> Scenario:
    """The scenario named by an argument (a bundled name or a YAML path), loaded; one that does
    not load exits naming ``argument``."""
    from dg_env.scenarios import ScenarioError, load_scenario

    try:
        return load_scenario(text)
    except ScenarioError as exc:
        raise SystemExit(f"{argument}: {exc}") from None


def require_memory(n_bytes: float, argument: str, what: str) -> None:
    """Exit naming ``argument`` if ``what`` would not fit in the memory budget
    (:func:`dg_env.sim.memory.check_memory`; an estimate, made before allocating)."""
    try:
        check_memory(n_bytes, what)
    except MemoryBudgetError as exc:
        raise SystemExit(f"{argument}: {exc}") from None


def python_command(script: str | Path, *args: str) -> str:
    """The shell command that runs ``script`` with this interpreter (not a bare ``python``),
    paths relative to the current directory where they are inside it.

    >>> python_command("eval/evaluate.py", "--agents", "lqg").split()[1:]
    ['eval/evaluate.py', '--agents', 'lqg']
    """
    return shlex.join([_relative(Path(sys.executable)), _relative(Path(script)), *args])


def _relative(path: Path) -> str:
    try:
        return str(path.absolute().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def parse_args(cls: type[T], argv: Sequence[str] | None = None) -> T:
    """Parse ``argv`` (default: ``sys.argv[1:]``) into an instance of the dataclass ``cls``."""
    parser = build_parser(cls)
    namespace = parser.parse_args(argv)
    values = vars(namespace)
    hints = typing.get_type_hints(cls)
    for name, kind in hints.items():
        if typing.get_origin(kind) is tuple and name in values:
            values[name] = tuple(values[name])
    args = cls(**values)
    check_bounds(args)
    return args


def check_bounds(args: Any) -> None:
    """Exit naming the flag of the first field of ``args`` (an ``Args`` built in code) outside its
    metadata's bounds or a non-finite float, as :func:`parse_args` does."""
    for fld in dataclasses.fields(args):
        _check_field(fld, getattr(args, fld.name))


def _check_field(fld: dataclasses.Field[Any], value: Any) -> None:
    flag = "--" + fld.name.replace("_", "-")
    lo, hi = fld.metadata.get("lo"), fld.metadata.get("hi")
    for v in value if isinstance(value, tuple) else (value,):
        if isinstance(v, float) and not math.isfinite(v):
            raise SystemExit(f"{flag}: must be a finite number, got {v}")
        if not isinstance(v, int | float) or isinstance(v, bool):
            continue
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            where = (
                f"in [{lo}, {hi}]"
                if lo is not None and hi is not None
                else (f">= {lo}" if lo is not None else f"<= {hi}")
            )
            raise SystemExit(f"{flag}: must be {where}, got {v}")
