"""Reading the project's YAML files (scenarios, hyperparameters, agent settings): one mapping.

Every such file is data only, read by a ``yaml.SafeLoader`` subclass before its own strict
loader checks the keys' meaning. The file is at most :data:`MAX_YAML_BYTES` and UTF-8; a key
given twice in one mapping, nesting deeper than :data:`MAX_YAML_DEPTH` and more than
:data:`MAX_YAML_NODES` nodes are errors (:class:`SettingsLoader`, YAML 1.1 scalars as PyYAML
reads them: hyperparameters, agent settings). With ``strict=True`` (:class:`StrictLoader`:
scenarios) scalars follow the YAML 1.2 core schema with decimal numbers only (``010`` is 10;
``1:30``, ``0x10``, ``0o10``, ``yes``/``on`` and dates stay strings; ``1e-5`` is a float), only
the core tags (str, int, float, bool, null, seq, map) are constructed, and an alias (``*name``)
is an error (a chain of them expands exponentially: a billion laughs). Each error names the
file, and the line where there is one, and quotes at most 80 characters of the parser's
problem, never the file's lines.
"""

from __future__ import annotations

import re
from collections.abc import Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import AliasEvent
from yaml.nodes import MappingNode, ScalarNode

MAX_YAML_BYTES = 64 * 1024
"""Largest YAML file read [bytes]. The largest bundled file is under 2 KB; PyYAML's pure-Python
scanner takes up to about 3 µs a byte (a file of blank lines), so 64 KiB parses in 0.2 s."""
MAX_YAML_NODES = 10_000
"""Most nodes (scalars, lists, mappings) in a file: about 35 µs each to parse, 0.35 s in all."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of lists and mappings (a scenario needs 5)."""
MAX_LOAD_BYTES = 2 * MAX_YAML_BYTES
"""Largest total of the files of one load (a scenario and its ``extends`` chain)."""
MAX_LOAD_NODES = 2 * MAX_YAML_NODES
"""Most nodes in the files of one load together."""
MAX_INT_DIGITS = 1000
"""Longest integer literal; longer ones are errors (Python refuses to convert past 4300)."""

_INT = re.compile(r"^[-+]?[0-9]+$")
_FLOAT = re.compile(
    r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)
_BOOL = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_NULL = re.compile(r"^(?:~|null|Null|NULL|)$")
_TAG = "tag:yaml.org,2002:"


@dataclass
class YamlBudget:
    """Bytes and nodes still allowed to the files of one load (an ``extends`` chain)."""

    bytes_left: int = MAX_LOAD_BYTES
    nodes_left: int = MAX_LOAD_NODES


class SettingsLoader(yaml.SafeLoader):
    """A SafeLoader without duplicate keys, with a depth and a node budget (module docstring)."""

    allow_aliases: ClassVar[bool] = True

    def __init__(self, stream: str, max_nodes: int = MAX_YAML_NODES) -> None:
        super().__init__(stream)
        self.keys: list[str | None] = []
        self.nodes_left = max_nodes

    def _refuse(self, problem: str, mark: Any) -> ComposerError:
        # the problem, under the nearest key of a mapping that holds it
        key = next((k for k in reversed(self.keys) if k is not None), None)
        where = f" (under key {short_repr(key, 40)})" if key is not None else ""
        return ComposerError(None, None, problem + where, mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        # a mapping's value is composed with its key node as ``index``
        self.keys.append(index.value if isinstance(index, ScalarNode) else None)
        try:
            if self.check_event(AliasEvent) and not self.allow_aliases:
                raise self._refuse("aliases (*name) are not allowed", event.start_mark)
            self.nodes_left -= 1
            if self.nodes_left < 0:
                raise self._refuse("too many nodes", event.start_mark)
            if len(self.keys) > MAX_YAML_DEPTH:
                raise self._refuse(f"nested deeper than {MAX_YAML_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self.keys.pop()

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        if not isinstance(node, MappingNode):
            raise ConstructorError(
                None, None, f"expected a mapping node, got {node.id}", node.start_mark
            )
        # the keys written in this mapping, each once (a YAML 1.1 merge "<<" may then supply
        # others, which the written ones override, as PyYAML does)
        written: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == _TAG + "merge":
                continue
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, Hashable):
                raise ConstructorError(None, None, "found an unhashable key", key_node.start_mark)
            if key in written:
                raise ConstructorError(
                    None, None, f"duplicate key {short_repr(key, 60)}", key_node.start_mark
                )
            written.add(key)
        self.flatten_mapping(node)
        mapping: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, Hashable):
                raise ConstructorError(None, None, "found an unhashable key", key_node.start_mark)
            try:
                mapping[key] = self.construct_object(value_node, deep=deep)
            except ConstructorError as exc:
                # name the key whose value could not be read (an integer of 5000 digits, …)
                if exc.context is None:
                    exc.context = f"the value of key {short_repr(key, 40)}"
                raise
        return mapping


class StrictLoader(SettingsLoader):
    """A :class:`SettingsLoader` with the YAML 1.2 core schema's scalars and tags, and no
    aliases (module docstring)."""

    allow_aliases: ClassVar[bool] = False
    yaml_implicit_resolvers: dict[Any, Any] = {}
    yaml_constructors: ClassVar[dict[Any, Any]] = {}


def _scalar(loader: StrictLoader, node: Any) -> str:
    return str(loader.construct_scalar(node))


def _construct_int(loader: StrictLoader, node: Any) -> int:
    value = _scalar(loader, node)
    if not _INT.match(value):
        raise ConstructorError(None, None, "not a decimal integer", node.start_mark)
    if len(value) > MAX_INT_DIGITS:
        raise ConstructorError(
            None, None, f"an integer of more than {MAX_INT_DIGITS} digits", node.start_mark
        )
    return int(value)


def _construct_float(loader: StrictLoader, node: Any) -> float:
    value = _scalar(loader, node)
    if not _FLOAT.match(value):
        raise ConstructorError(None, None, "not a decimal number", node.start_mark)
    if len(value) > MAX_INT_DIGITS:
        raise ConstructorError(
            None, None, f"a number of more than {MAX_INT_DIGITS} characters", node.start_mark
        )
    text = value.lower()
    if text.endswith(".inf"):
        return float("-inf") if text.startswith("-") else float("inf")
    if text == ".nan":
        return float("nan")
    return float(value)


def _construct_bool(loader: StrictLoader, node: Any) -> bool:
    value = _scalar(loader, node)
    if not _BOOL.match(value):
        raise ConstructorError(None, None, "not true or false", node.start_mark)
    return value.lower() == "true"


for _tag, _regexp, _first in (
    ("bool", _BOOL, list("tTfF")),
    ("null", _NULL, ["~", "n", "N", ""]),
    ("int", _INT, list("-+0123456789")),
    ("float", _FLOAT, list("-+.0123456789")),
):
    StrictLoader.add_implicit_resolver(_TAG + _tag, _regexp, _first)
_CONSTRUCTORS: dict[str | None, Any] = {
    _TAG + "null": SafeConstructor.construct_yaml_null,
    _TAG + "bool": _construct_bool,
    _TAG + "int": _construct_int,
    _TAG + "float": _construct_float,
    _TAG + "str": SafeConstructor.construct_yaml_str,
    _TAG + "seq": SafeConstructor.construct_yaml_seq,
    _TAG + "map": SafeConstructor.construct_yaml_map,
    None: SafeConstructor.construct_undefined,  # any other tag: an error
}
for _name, _constructor in _CONSTRUCTORS.items():
    StrictLoader.add_constructor(_name, _constructor)


def short_repr(value: Any, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters; a container is described by its type and
    length, a huge integer by its digit count.

    Examples
    --------
    >>> short_repr("x" * 100, 10)
    "'xxxxxx..."
    >>> short_repr(list(range(10**6)))
    'a list of 1000000 items'
    """
    if isinstance(value, (list, tuple, dict, set)):
        kind = {list: "list", tuple: "list", dict: "mapping", set: "set"}[type(value)]
        return f"a {kind} of {len(value)} items"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        # exact below Python's 4300-digit limit on int → str
        digits = len(str(abs(value))) if value.bit_length() < 14_000 else None
        if digits is None:
            return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
        return f"an integer of {digits} digits"
    text = repr(value[: limit + 1]) if isinstance(value, str) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _yaml_problem(exc: yaml.YAMLError, text: str) -> str:
    # "line L, column C: problem", the problem cut to 80 characters; no snippet of the file
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, max(exc.position, 0)) + 1
        return f"line {line}: a character that YAML does not allow (#x{exc.character:04x})"
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        problem = (exc.problem or exc.context or "malformed")[:80]
        if exc.problem and exc.context and exc.context.startswith("the value of key"):
            problem = f"{problem}, in {exc.context}"
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        return f"{where}{problem}"
    return "malformed"


def read_yaml_mapping(
    path: Path,
    error: type[Exception],
    what: str,
    budget: YamlBudget | None = None,
    quote: bool = True,
    strict: bool = False,
) -> dict[str, Any]:
    """The mapping of ``what`` (e.g. "hyperparameters") in the YAML file ``path`` ({} if empty),
    read with :class:`StrictLoader` if ``strict`` else :class:`SettingsLoader`; ``budget``,
    shared by the files of one load, is decremented.

    Raises ``error`` naming the file for a missing, unreadable, oversized or non-UTF-8 file,
    malformed YAML (line and column, and unless ``quote`` is False the parser's problem, cut to
    80 characters), a duplicate key, an alias, too deep a nesting, too many nodes, or a top
    level that is not a mapping.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
    ...     _ = f.write("- a list")
    >>> read_yaml_mapping(Path(f.name), ValueError, "settings")
    Traceback (most recent call last):
    ...
    ValueError: ...: expected a mapping of settings at the top level, got list
    >>> with open(f.name, "w") as g:
    ...     _ = g.write("a: 010\\nb: 1:30\\nc: 1e-5\\nd: yes\\n")
    >>> read_yaml_mapping(Path(f.name), ValueError, "settings", strict=True)
    {'a': 10, 'b': '1:30', 'c': 1e-05, 'd': 'yes'}
    >>> read_yaml_mapping(Path(f.name), ValueError, "settings")  # YAML 1.1, as PyYAML reads it
    {'a': 8, 'b': 90, 'c': '1e-5', 'd': True}
    >>> with open(f.name, "w") as g:
    ...     _ = g.write("a: 1\\nb:\\n  c: 2\\n  c: 3\\n")
    >>> read_yaml_mapping(Path(f.name), ValueError, "settings")
    Traceback (most recent call last):
    ...
    ValueError: ...: malformed YAML: line 4, column 3: duplicate key 'c'
    """
    budget = budget if budget is not None else YamlBudget()
    max_bytes = min(MAX_YAML_BYTES, budget.bytes_left)
    try:
        if not path.is_file():
            raise error(f"{what} file {path} does not exist")
        with path.open("rb") as fh:
            raw = fh.read(max_bytes + 1)
    except (OSError, ValueError) as exc:
        if isinstance(exc, error):
            raise
        raise error(f"{what} file {path} cannot be read ({type(exc).__name__})") from None
    if len(raw) > max_bytes:
        if max_bytes == MAX_YAML_BYTES:
            raise error(f"{path}: larger than {MAX_YAML_BYTES} bytes")
        raise error(
            f"{path}: larger than the {max_bytes} bytes left of the {MAX_LOAD_BYTES} that the "
            "files of one load may have together"
        )
    budget.bytes_left -= len(raw)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    loader = None
    max_nodes = min(MAX_YAML_NODES, budget.nodes_left)
    try:
        loader = (StrictLoader if strict else SettingsLoader)(text, max_nodes=max_nodes)
        data = loader.get_single_data()
    except yaml.YAMLError as exc:
        problem = _yaml_problem(exc, text)
        if not quote:
            problem = problem.split(":")[0] if problem.startswith("line ") else "malformed"
        raise error(f"{path}: malformed YAML: {problem}") from None
    except RecursionError:  # not reached within MAX_YAML_DEPTH; kept as a last guard
        raise error(f"{path}: malformed YAML: nested too deeply") from None
    except (ValueError, TypeError, KeyError, AttributeError, OverflowError) as exc:
        # PyYAML's YAML 1.1 constructors on a value they cannot convert (an integer of 5000
        # digits, a "!!timestamp" that is no date)
        raise error(
            f"{path}: malformed YAML: a value cannot be read ({type(exc).__name__})"
        ) from None
    finally:
        if loader is not None:
            budget.nodes_left -= max_nodes - max(loader.nodes_left, 0)
            loader.dispose()
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(
            f"{path}: expected a mapping of {what} at the top level, got {type(data).__name__}"
        )
    return data
