"""Readable errors for a YAML file validated by a pydantic model: every problem of the
file at once, each with its file, line and dotted key (`wind.profile.type`), in the
YAML's own terms ('required key is missing', 'unknown key (did you mean ...)', the
allowed keys and tags).

Nothing here knows a schema: the root model is always a parameter. The file itself is
read, bounded, by `treewind.yamlio`:

    text = read_yaml_file(path, error, "config file")  # treewind.yamlio: bounded, UTF-8
    instance = validate_yaml(text, Model, source="run.yaml")  # or raises one error

or step by step:

    data, marks, problems = load_yaml_with_lines(text, source)  # treewind.yamlio
    line, key, message = describe_error(err, data, marks, Model)  # one pydantic error
    print(format_problems(source, problems))  # treewind.yamlio
"""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Callable, Iterable
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ValidationError

from treewind.errors import EXCERPT_CHARS, excerpt
from treewind.yamlio import (
    MAX_LISTED_PROBLEMS,
    Marks,
    Problem,
    YamlInputError,
    dotted_key,
    format_problems,
    line_of,
    load_yaml_with_lines,
)

Model = TypeVar("Model", bound=BaseModel)


def validate_yaml(
    text: str,
    model: type[Model],
    *,
    source: str = "<string>",
    context: dict | None = None,
    error: type[Exception] = YamlInputError,
    what: str = "the file",
    top_level: str = "a mapping",
    check_data: Callable[[dict], str | None] | None = None,
    check_model: Callable[[Model], Iterable[tuple[tuple, str]]] | None = None,
) -> Model:
    """Parse YAML text and validate it against `model`; raise `error` listing every problem.

    `source` names the text in messages; `context` is pydantic's validation context. An
    empty file is an empty mapping; anything but a mapping is refused ("the top level
    must be {top_level}"). `check_data(data)` may reject the whole file before
    validation: it returns a message (prefixed with `source`) or None. `check_model(m)`
    finds problems of a valid instance (values each valid but impossible together) as
    (location, message) pairs; they are reported with the validation problems.
    """
    data, marks, problems = load_yaml_with_lines(text, source, error)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise error(f"{source}: the top level must be {top_level} (got {_kind(data)}).")
    if check_data is not None:
        message = check_data(data)
        if message is not None:
            raise error(f"{source}: {message}")
    instance, found = validation_problems(model, data, marks, context=context)
    problems = problems + found
    if instance is not None and check_model is not None:
        for loc, msg in check_model(instance):
            problems.append(check_problem(loc, msg, data, marks, model))
    if problems:
        raise error(format_problems(source, problems, what))
    return instance


# --- problems and their messages ----------------------------------------------------


def validation_problems(
    model: type[Model], data: Any, marks: Marks, *, context: dict | None = None
) -> tuple[Model | None, list[Problem]]:
    """Validate `data` against `model`: (instance, []) or (None, a problem per place:
    the errors of the alternatives of a union at one key become one problem)."""
    try:
        return model.model_validate(data, context=context), []
    except ValidationError as exc:
        errors = exc.errors()
        suggest = len(errors) <= 5 * MAX_LISTED_PROBLEMS  # 'did you mean' costs: few only
        by_place: dict[tuple, list[str]] = {}
        for err in errors:
            line, key, msg = describe_error(err, data, marks, model, suggest=suggest)
            messages = by_place.setdefault((line, key), [])
            if msg not in messages:
                messages.append(msg)
        return None, [(line, key, "; or ".join(m)) for (line, key), m in by_place.items()]


def check_problem(
    loc: tuple, msg: str, data: Any, marks: Marks, root_model: type[BaseModel]
) -> Problem:
    """A problem that a check found after validation at location `loc` (message as is)."""
    return describe_error({"loc": loc, "type": "combination", "msg": msg}, data, marks, root_model)


def describe_error(
    err: dict, data: Any, marks: Marks, root_model: type[BaseModel], *, suggest: bool = True
) -> Problem:
    """One pydantic error (an item of `ValidationError.errors()`) of validating `data`
    against `root_model` -> (line, dotted key, message) in the YAML's own terms; the
    bad value quoted by `excerpt`; an unknown key with the closest allowed one when
    `suggest`."""
    loc = tuple(err["loc"])
    yaml_loc: tuple = ()
    node = data
    tail: list = []
    for i, part in enumerate(loc):
        if isinstance(node, dict) and part in node:
            yaml_loc += (part,)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            yaml_loc += (part,)
            node = node[part]
        elif i == len(loc) - 1 and err["type"] in ("missing", "combination"):
            tail.append(part)  # a key not given: missing, or a default found impossible
        # else: a union's tag or member type that pydantic inserts; not in the YAML
    line = line_of(yaml_loc, marks)
    key = dotted_key(yaml_loc + tuple(tail))
    kind = err["type"]
    if kind == "extra_forbidden":
        msg = _unknown_key(loc, root_model, suggest)
    elif kind == "missing":
        msg = "required key is missing"
    elif kind == "invalid_key":  # yes: 1, 1: 1 (YAML reads them as true, 1)
        key = dotted_key(yaml_loc[:-1])
        msg = f"the key {excerpt(err.get('input'))} is not text; write it in quotes"
    elif kind in ("union_tag_invalid", "union_tag_not_found"):
        ctx = err.get("ctx", {})
        tag_key = ctx.get("discriminator", "").strip("'")
        key = dotted_key(yaml_loc + (tag_key,))
        line = marks.get(yaml_loc + (tag_key,), line)
        expected = ctx.get("expected_tags") or ", ".join(
            repr(t) for t in _union_tags(loc, tag_key, root_model)
        )
        if kind == "union_tag_invalid":
            msg = f"input should be one of {expected} (got {excerpt(ctx.get('tag'))})"
        else:
            msg = f"required key is missing; it selects the kind, one of {expected}"
    else:
        msg = _quoting_excerpts(err["msg"].removeprefix("Value error, "), err.get("input"))
        msg = msg[:1].lower() + msg[1:]
        echo = kind not in ("model_type", "dict_type", "value_error", "combination")
        if echo and "input" in err and not isinstance(err["input"], dict | list):
            msg += f" (got {excerpt(err['input'])})"
    return line, key, msg


def _unknown_key(loc: tuple, root_model: type[BaseModel], suggest: bool = True) -> str:
    """'unknown key (did you mean ...?); allowed here: ...' for the key at `loc`."""
    allowed = _allowed_keys(loc[:-1], root_model)
    msg = "unknown key"
    if allowed:
        given = str(loc[-1])
        close = []
        if suggest and len(given) < 100:  # a 300 kB key resembles no key
            close = difflib.get_close_matches(given, allowed, n=1)
        if close:
            msg += f" (did you mean '{close[0]}'?)"
        msg += f"; allowed here: {', '.join(allowed)}"
    return msg


def _quoting_excerpts(msg: str, value: Any) -> str:
    """`msg` with a long string `value` that a validator wrote into it (an unknown
    species of 300 kB) replaced by its excerpt."""
    if isinstance(value, str) and len(value) > EXCERPT_CHARS:
        msg = msg.replace(repr(value), excerpt(value)).replace(value, excerpt(value))
    return msg


_KINDS = {list: "a list", str: "a string", bool: "true or false", int: "a number",
          float: "a number"}  # fmt: skip


def _kind(value: Any) -> str:
    """'a list', 'a string', ... : what a YAML value is, for messages."""
    return _KINDS.get(type(value), f"a {type(value).__name__}")


# --- walking the model's annotations along a pydantic location ----------------------


def _allowed_keys(loc: tuple, root_model: type[BaseModel]) -> list[str]:
    """The field names of the model at pydantic location `loc`, for 'did you mean'."""
    annotation: Any = root_model
    for part in loc:
        annotation = _step(annotation, part)
        if annotation is None:
            return []
    model = _as_model(annotation, None)
    return list(model.model_fields) if model is not None else []


def _union_tags(loc: tuple, tag_key: str, root_model: type[BaseModel]) -> list[str]:
    """The allowed values of discriminator `tag_key` of the union at `loc`."""
    annotation: Any = root_model
    for part in loc:
        annotation = _step(annotation, part)
        if annotation is None:
            return []
    tags = []
    for alt in _unwrap(annotation):
        if isinstance(alt, type) and issubclass(alt, BaseModel) and tag_key in alt.model_fields:
            tags += list(typing.get_args(alt.model_fields[tag_key].annotation))
    return tags


def _unwrap(annotation: Any) -> list[Any]:
    """The alternatives of a union/Optional/Annotated annotation."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [a for arg in typing.get_args(annotation) for a in _unwrap(arg)]
    return [annotation]


def _as_model(annotation: Any, tag: Any) -> type[BaseModel] | None:
    """The model of `annotation`; of a union of models, the one whose discriminator (a
    Literal field that every alternative has) takes the value `tag`."""
    models = [a for a in _unwrap(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
    if tag is not None:
        shared = set.intersection(*(set(m.model_fields) for m in models)) if models else set()
        for model in models:
            for name, field in model.model_fields.items():
                if name in shared and typing.get_origin(field.annotation) is Literal:
                    if tag in typing.get_args(field.annotation):
                        return model
    return models[0] if len(models) == 1 else None


def _step(annotation: Any, part: Any) -> Any:
    """Annotation one location part further in (fields, list items, dict values, tags)."""
    for alt in _unwrap(annotation):
        origin = typing.get_origin(alt)
        if isinstance(alt, type) and issubclass(alt, BaseModel):
            if part in alt.model_fields:
                return alt.model_fields[part].annotation
        elif origin is list and isinstance(part, int):
            return typing.get_args(alt)[0]
        elif origin is dict and isinstance(part, str):
            return typing.get_args(alt)[1]
    model = _as_model(annotation, part)  # a discriminator tag
    return model if model is not None and len(_unwrap(annotation)) > 1 else None
