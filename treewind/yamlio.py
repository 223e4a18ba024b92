"""Reading YAML files as hostile input, bounded: configs, sweeps, tree parameter files
and run folders all read through here (`read_yaml_file`, `load_yaml_file`,
`load_yaml_with_lines`), and problems found in them are listed by `format_problems`.

This module sits below `treewind.config` and `treewind.trees` (it imports only
`treewind.errors`), so both read YAML the same way without importing each other;
`treewind.config.yaml_errors` adds the messages of a pydantic schema on top.

A YAML file is hostile input until read: its size, its nesting and what its aliases
expand to are bounded (`MAX_YAML_BYTES`, `MAX_YAML_DEPTH`, `MAX_YAML_NODES`) and
checked on the parser's events, before any node or value is built; a 400-byte "billion
laughs" alias bomb is refused in milliseconds. Messages quote values through
`treewind.errors.excerpt` and list at most `MAX_LISTED_PROBLEMS` problems; integers
have at most `MAX_YAML_INT_BITS`.

A location is a tuple of keys and list indices, `('trees', 1, 'position')`, written
`trees[1].position` by `dotted_key`; `marks` maps every location of the YAML to its
1-based line. A problem is `(line or None, dotted key, message)`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from treewind.errors import TreewindInputError, short

#: Largest YAML file read, bytes: a config is a few kB; bulk data (tracks, trees) has
#: files of its own. Checked before reading further, so /dev/zero is refused at once.
MAX_YAML_BYTES = 1_000_000
#: Deepest nesting of lists and mappings, aliases followed (a run config nests 5).
MAX_YAML_DEPTH = 50
#: Most values (mappings, lists, keys and scalars) a YAML file may expand to with its
#: aliases followed: 10,000 wind.event keys (5 values each), far from a "billion
#: laughs" bomb, and read, validated and refused in a few seconds at most.
MAX_YAML_NODES = 50_000
#: Largest integer of a YAML file, bits: a 128-bit seed fits; an integer of thousands
#: of digits (0xfff...) could not even be printed back.
MAX_YAML_INT_BITS = 128
#: Most problems one message lists, and most characters their lines take; the number
#: of the others follows (5000 unknown keys are not 5000 lines).
MAX_LISTED_PROBLEMS, MAX_LISTED_CHARS = 20, 1500
#: Longest message of one problem; longer ones are cut (a safety net: values are
#: quoted by `excerpt` already).
MAX_PROBLEM_CHARS = 500

#: location -> 1-based line of the key (mapping entry) or of the item (list entry)
Marks = dict[tuple, int]
#: (line or None, dotted key, message)
Problem = tuple[int | None, str, str]
_SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's, when built with it


class YamlInputError(TreewindInputError):
    """A YAML file that does not parse or validate; the message lists every problem."""


class _Loader(_SafeLoader):
    """yaml.safe_load's loader, whose constructors' own errors (the date 2020-13-01, a
    tag on the wrong kind of node: `!!int {}`, `!!timestamp x`) are YAML errors at the
    value's line, and whose integers have at most MAX_YAML_INT_BITS."""

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep=deep)
        except yaml.YAMLError:
            raise
        except Exception as exc:  # PyYAML's safe constructors fail only on their input
            kind = str(node.tag).rsplit(":", 1)[-1]
            why = str(exc).split(";")[0]  # not Python's advice on its own limits
            reason = f" ({short(why, 120)})" if isinstance(exc, ValueError) else ""
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read this value as {kind}{reason}", node.start_mark
            ) from None

    def construct_bounded_int(self, node: yaml.Node) -> int:
        """An integer of at most MAX_YAML_INT_BITS, its text's length checked first
        (0b..., a sign and underscores aside)."""
        text = node.value if isinstance(node.value, str) else ""
        if len(text.replace("_", "")) <= MAX_YAML_INT_BITS + 3:
            value = self.construct_yaml_int(node)
            if value.bit_length() <= MAX_YAML_INT_BITS:
                return value
        raise yaml.constructor.ConstructorError(
            None,
            None,
            f"the integer {short(text)} is larger than a config takes (at most"
            f" {MAX_YAML_INT_BITS} bits: {2**MAX_YAML_INT_BITS - 1:,})",
            node.start_mark,
        )


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_bounded_int)


# --- reading YAML, bounded ----------------------------------------------------------


def read_yaml_file(
    path: str | Path, error: type[Exception] = YamlInputError, noun: str = "file"
) -> str:
    """The text of the YAML file at `path`; `error` naming it (as the `noun`, e.g.
    'config file') when it is missing or unreadable, larger than MAX_YAML_BYTES (read
    no further than that) or not UTF-8 text (the line of the first bad byte named)."""
    try:
        with open(path, "rb") as stream:
            raw = stream.read(MAX_YAML_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{path}: {noun} not found.") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {noun} ({exc.strerror or exc}).") from None
    if len(raw) > MAX_YAML_BYTES:
        raise error(
            f"{path}: the {noun} is larger than {MAX_YAML_BYTES:,} bytes, the most a YAML"
            " file may have (a config describes a run; bulk data such as tracks or trees"
            " has files of its own)."
        )
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error(
            f"{path}:{line}: the {noun} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at"
            f" offset {exc.start:,}); is it the right file? YAML files are saved as UTF-8."
        ) from None


def load_yaml_file(
    path: str | Path, error: type[Exception] = YamlInputError, noun: str = "file"
) -> Any:
    """The data of the YAML file at `path`, read and parsed within the bounds of
    `read_yaml_file` and `load_yaml_with_lines` (for YAML files that are not run
    configs: Weber-Penn parameter files, a run's config.resolved.yaml)."""
    data, _, _ = load_yaml_with_lines(read_yaml_file(path, error, noun), str(path), error)
    return data


def load_yaml_with_lines(
    text: str, source: str, error: type[Exception] = YamlInputError
) -> tuple[Any, Marks, list[Problem]]:
    """Parse YAML; return (data, marks, problems).

    data is what yaml.safe_load gives; marks maps a location tuple (keys and list
    indices) to its 1-based line: of the key for a mapping entry, of the item for a
    list entry. problems lists duplicate keys. A syntax error raises `error`, naming
    `source`, line and column; so does text beyond the bounds (MAX_YAML_BYTES,
    MAX_YAML_DEPTH, MAX_YAML_NODES), checked on the parser's events before anything is
    built (`check_yaml_bounds`).
    """
    if len(text) > MAX_YAML_BYTES:
        raise error(
            f"{source}: {len(text):,} characters of YAML, more than the {MAX_YAML_BYTES:,}"
            " a config may have."
        )
    loader = None
    try:
        check_yaml_bounds(text, source, error)
        loader = _Loader(text)
        root = loader.get_single_node()
        marks, problems = _lines_of(root, loader)
        data = loader.construct_document(root) if root is not None else None
    except yaml.YAMLError as exc:
        raise error(_syntax_error(exc, text, source)) from None
    finally:
        if loader is not None:
            loader.dispose()
    return data, marks, problems


def check_yaml_bounds(text: str, source: str, error: type[Exception] = YamlInputError) -> None:
    """Raise `error` if the YAML nests lists and mappings deeper than MAX_YAML_DEPTH or
    expands, its aliases (*name) followed, to more than MAX_YAML_NODES values, or if an
    alias sits inside its own anchor (a structure holding itself).

    Only the parser's events are read, with the size and height of every anchor's
    expansion kept as it closes: nothing is built, so a "billion laughs" bomb (each
    line nine aliases of the line before) costs what its few hundred bytes do. A syntax
    error raises yaml.YAMLError.
    """
    anchors: dict[str, tuple[int, int]] = {}  # anchor -> (values, height) of its expansion
    open_anchors: set[str] = set()
    stack: list[list] = []  # per open collection: [anchor, values before it, height]
    values = 0
    aliases = 0

    def refuse(event, what: str) -> None:
        raise error(f"{source}:{event.start_mark.line + 1}: {what}.")

    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in open_anchors:
                refuse(
                    event,
                    f"the alias *{event.anchor} is inside its own anchor &{event.anchor}"
                    " (a structure holding itself); a config cannot be recursive",
                )
            size, height = anchors.get(event.anchor, (0, 0))  # undefined: the loader says
            values += size
            aliases += 1
            if len(stack) + height > MAX_YAML_DEPTH:
                refuse(event, _too_deep(f"the alias *{event.anchor} makes the YAML"))
            if stack:
                stack[-1][2] = max(stack[-1][2], height)
        elif isinstance(event, yaml.ScalarEvent):
            values += 1
            if event.anchor is not None:
                anchors[event.anchor] = (1, 0)
        elif isinstance(event, yaml.CollectionStartEvent):
            values += 1
            if len(stack) >= MAX_YAML_DEPTH:
                refuse(event, _too_deep("the YAML is"))
            stack.append([event.anchor, values - 1, 0])
            if event.anchor is not None:
                open_anchors.add(event.anchor)
        elif isinstance(event, yaml.CollectionEndEvent):
            anchor, before, children_height = stack.pop()
            if anchor is not None:
                anchors[anchor] = (values - before, children_height + 1)
                open_anchors.discard(anchor)
            if stack:
                stack[-1][2] = max(stack[-1][2], children_height + 1)
        if values > MAX_YAML_NODES:
            how = (
                "expands to more than {:,} values here (each alias *name repeats what its"
                " anchor &name holds)"
                if aliases
                else "holds more than {:,} values (keys, items and numbers) by here"
            )
            refuse(event, f"the YAML {how.format(MAX_YAML_NODES)}; a config needs far fewer")


def _too_deep(subject: str) -> str:
    return (
        f"{subject} nested more than {MAX_YAML_DEPTH} levels of lists and mappings deep;"
        " a config needs a handful"
    )


def _lines_of(root: yaml.Node | None, loader: _Loader) -> tuple[Marks, list[Problem]]:
    """(marks, duplicate-key problems) of the composed YAML `root`. Each node is walked
    once: an alias is not followed again, and the locations inside it take the line of
    the nearest enclosing location (`line_of`): the alias's key in a mapping, the
    anchor in a list (an alias's node is its anchor's and knows only that line)."""
    marks: Marks = {}
    problems: list[Problem] = []
    walked: set[int] = set()

    def walk(node: yaml.Node, loc: tuple) -> None:
        if id(node) in walked:
            return
        walked.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first_line: dict = {}
            for key_node, value_node in node.value:
                key = _scalar_key(key_node, loader)
                here = loc + (key,)
                line = key_node.start_mark.line + 1
                if key in first_line:
                    duplicate = f"duplicate key (first given on line {first_line[key]})"
                    problems.append((line, dotted_key(here), duplicate))
                first_line.setdefault(key, line)
                marks[here] = line
                walk(value_node, here)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                marks[loc + (i,)] = item.start_mark.line + 1
                walk(item, loc + (i,))

    if root is not None:
        marks[()] = root.start_mark.line + 1
        walk(root, ())
    return marks, problems


def _syntax_error(exc: yaml.YAMLError, text: str, source: str) -> str:
    """'source:line:column: YAML syntax error: what.' for an error of the YAML loader."""
    if isinstance(exc, yaml.reader.ReaderError):  # a character YAML does not allow
        line = text.count("\n", 0, exc.position) + 1
        return (
            f"{source}:{line}: YAML syntax error: the character #x{exc.character:04x} is"
            " not allowed in YAML (a control character: is it the right file?)."
        )
    syntax = isinstance(exc, yaml.scanner.ScannerError | yaml.parser.ParserError)
    label = "YAML syntax error" if syntax else "YAML error"  # else: a value, an alias
    mark = getattr(exc, "problem_mark", None)
    where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
    problem = getattr(exc, "problem", None) or str(exc)
    context, context_mark = getattr(exc, "context", None), getattr(exc, "context_mark", None)
    if context and context_mark is not None:
        problem += f" ({context} on line {context_mark.line + 1})"
    if mark is not None and "\t" in (text.splitlines()[mark.line : mark.line + 1] or [""])[0]:
        problem += "; YAML cannot indent with tabs, use spaces"
    return f"{where}: {label}: {short(problem, MAX_PROBLEM_CHARS)}."


def format_problems(source: str, problems: Iterable[Problem], what: str = "the file") -> str:
    """One message listing the problems by line: a header, then `source:line: key: msg`
    for the first ones (at most MAX_LISTED_PROBLEMS, in MAX_LISTED_CHARS, the first one
    always), then how many more there are."""
    problems = sorted(problems, key=lambda e: (e[0] or 0, e[1]))
    noun = "error" if len(problems) == 1 else "errors"
    lines = [f"{source}: {len(problems)} {noun} in {what}:"]
    listed_chars = 0
    for line, key, msg in problems[:MAX_LISTED_PROBLEMS]:
        row = f"  {source}:{line or 1}: {key or '(top level)'}: {short(msg, MAX_PROBLEM_CHARS)}"
        listed_chars += len(row)
        if listed_chars > MAX_LISTED_CHARS and len(lines) > 1:
            break
        lines.append(row)
    if len(lines) - 1 < len(problems):
        lines.append(f"  ... and {len(problems) - (len(lines) - 1)} more")
    return "\n".join(lines)


def dotted_key(loc: tuple) -> str:
    """('trees', 1, 'position') -> 'trees[1].position' (a very long key shortened)."""
    out = ""
    for part in loc:
        name = short(str(part))
        out += f"[{part}]" if isinstance(part, int) else (f".{name}" if out else name)
    return out


def line_of(loc: tuple, marks: Marks) -> int | None:
    """The line of location `loc`, else of the nearest enclosing one that has a line
    (a location inside an alias's second use, or one pydantic makes up)."""
    for end in range(len(loc), -1, -1):
        if loc[:end] in marks:
            return marks[loc[:end]]
    return None


def _scalar_key(node: yaml.Node, loader: _Loader) -> Any:
    """The Python value of a mapping key node, as yaml.safe_load builds it; a key of a
    tag the loader does not build (the merge key <<) as written; a list or mapping as
    a placeholder (building the document refuses it: a key must be hashable)."""
    if not isinstance(node, yaml.ScalarNode):
        return f"({node.id} key)"
    if node.tag not in loader.yaml_constructors:
        return node.value
    return loader.construct_object(node, deep=True)
