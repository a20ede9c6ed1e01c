"""The project's size limits: no module over 400 lines, no function over 80 lines of code.

Walks every ``.py`` file under ``dg_env/``, ``agents/``, ``train/``, ``eval/`` and ``tools/``
(each real file once: ``dg_env/agents`` and ``dg_env/configs`` are links to the top-level
``agents/`` and ``configs/``, and a file is named by its real path) and prints each module of
more than :data:`MAX_MODULE_LINES` lines and each function or method of more than
:data:`MAX_FUNCTION_LINES` lines of code: its lines from ``def`` to its last, blank lines and
comments included, its docstring's lines not (a nested function counts in its own right and in
the function around it). Exits 1 if it printed any, else 0.

Usage::

    python tools/check_size.py           # one line per oversized module or function
    python tools/check_size.py --json    # the same as a JSON list
"""

from __future__ import annotations

import ast
import json
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from dg_env.cli import parse_args, run_script

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("dg_env", "agents", "train", "eval", "tools")
"""The folders walked, from the repository root."""
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
EXCEPTIONS = {
    ("dg_env/filter/covariance_loop.py", "covariance_step"): (
        "a numba kernel whose unrolled loop is the job: split into four compiled helpers it "
        "gave the same bits but ran 1.37x slower (docs/model.md, 'The per-env covariance loop')"
    ),
}
"""(file, function) allowed past the function limit, with why; printed, never counted."""


@dataclass
class Args:
    """Print the modules over 400 lines and the functions over 80 lines of code."""

    json: bool = False
    """print the findings as a JSON list (path, line, kind, name, lines, limit)"""


@dataclass(frozen=True)
class Finding:
    """One module or function over its limit."""

    path: str
    """the file, relative to the repository root"""
    line: int
    """where it starts (1 for a module)"""
    kind: str
    """``module`` or ``function``"""
    name: str
    """the module's dotted path, or the function's qualified name"""
    lines: int
    limit: int

    def __str__(self) -> str:
        what = "lines" if self.kind == "module" else "lines of code"
        return (
            f"{self.path}:{self.line}: {self.kind} {self.name} has {self.lines} {what} "
            f"(limit {self.limit})"
        )


def python_files(root: Path = ROOT) -> list[Path]:
    """Every ``.py`` file under :data:`FOLDERS`, each real file once (links resolved), sorted
    by its real path."""
    found = {
        p.resolve()
        for folder in FOLDERS
        for p in (root / folder).rglob("*.py")
        if "__pycache__" not in p.parts and p.is_file()
    }
    return sorted(found)


def _docstring_lines(node: ast.AST) -> int:
    # the lines of the docstring opening this function's body (0 without one)
    body = getattr(node, "body", [])
    first = body[0] if body else None
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
        and first.end_lineno is not None
    ):
        return first.end_lineno - first.lineno + 1
    return 0


def function_sizes(tree: ast.Module) -> Iterator[tuple[str, int, int]]:
    """``(qualified name, first line, lines of code)`` of every function and method in
    ``tree``, nested ones included."""

    def visit(node: ast.AST, prefix: str) -> Iterator[tuple[str, int, int]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                end = child.end_lineno or child.lineno
                yield name, child.lineno, end - child.lineno + 1 - _docstring_lines(child)
                yield from visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                yield from visit(child, f"{prefix}{child.name}.")
            else:
                yield from visit(child, prefix)

    yield from visit(tree, "")


def check_file(path: Path, root: Path = ROOT) -> list[Finding]:
    """The findings of one file."""
    text = path.read_text(encoding="utf-8")
    rel = str(path.relative_to(root)) if path.is_relative_to(root) else str(path)
    module = rel.removesuffix(".py").replace("/", ".")
    out = []
    n_lines = len(text.splitlines())
    if n_lines > MAX_MODULE_LINES:
        out.append(Finding(rel, 1, "module", module, n_lines, MAX_MODULE_LINES))
    for name, line, size in function_sizes(ast.parse(text, filename=str(path))):
        if size > MAX_FUNCTION_LINES and (rel, name) not in EXCEPTIONS:
            out.append(Finding(rel, line, "function", name, size, MAX_FUNCTION_LINES))
    return out


def check(root: Path = ROOT) -> list[Finding]:
    """The findings of every file walked."""
    return [f for path in python_files(root) for f in check_file(path, root.resolve())]


def main(argv: list[str] | None = None) -> int:
    """Print the findings; 1 if any, else 0."""
    args = parse_args(Args, sys.argv[1:] if argv is None else argv)
    findings = check()
    if args.json:
        print(json.dumps([asdict(f) for f in findings], indent=1))
    else:
        for finding in findings:
            print(finding)
        for (path, name), why in EXCEPTIONS.items():
            print(f"{path}: function {name} allowed past {MAX_FUNCTION_LINES} lines: {why}")
    return 1 if findings else 0


if __name__ == "__main__":
    run_script(lambda: sys.exit(main()))
