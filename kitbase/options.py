"""Command-line options declared once, on the fields of a frozen configuration dataclass.

A field made by :func:`option` carries its :class:`Flag` in its metadata; the dataclass stays
the home of the name, type, default and check. :func:`add_options` builds the argparse
arguments (``default=argparse.SUPPRESS``, so "not given" differs from "given the default"),
:func:`given` reads back what the command line set, :func:`tagged` lists fields by tag.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

KEY = "kitbase.options"  # the metadata key of a field's Flag
_NO_SWITCH = object()


@dataclasses.dataclass(frozen=True)
class Flag:
    """How one config field appears on the command line.

    ``help``: ``{default}`` in it becomes the field's default; ``group``: argparse group title;
    ``name``: default ``--field-name``; ``read``: text -> value (default from the annotation, int,
    float, str, Path or a tuple of them: one or more values); ``switch``: a valueless flag setting
    this value; ``append``: the flag is repeated, once per element of a tuple field;
    ``tags``: names a command asks about (``"resumable"``, ...).
    """

    help: str | None  # None: listed without help
    group: str | None = None
    name: str | None = None
    read: Callable[[str], Any] | None = None
    choices: Sequence | None = None
    metavar: str | None = None
    switch: Any = _NO_SWITCH
    append: bool = False
    tags: frozenset[str] = frozenset()


def option(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING, **flag: Any) -> Any:
    """A dataclass field that is also a command-line flag (``flag``: :class:`Flag`'s attributes)."""
    flag["tags"] = frozenset(flag.get("tags", ()))
    return dataclasses.field(default=default, default_factory=default_factory, metadata={KEY: Flag(**flag)})


def flags(cls: type) -> dict[str, Flag]:
    """``{field name: Flag}`` of ``cls``'s option fields, in declaration order."""
    return {f.name: f.metadata[KEY] for f in dataclasses.fields(cls) if KEY in f.metadata}


def flag_name(cls: type, field: str) -> str:
    """The flag of ``cls.field`` (``--max-steps``)."""
    return flags(cls)[field].name or "--" + field.replace("_", "-")


def tagged(cls: type, tag: str) -> tuple[str, ...]:
    """The option fields of ``cls`` that carry ``tag``, in declaration order."""
    return tuple(name for name, f in flags(cls).items() if tag in f.tags)


def reader(cls: type, field: str) -> Callable[[str], Any]:
    """How the text of one value of ``cls.field`` is read (its ``read``, else from its annotation)."""
    return flags(cls)[field].read or _reader(typing.get_type_hints(cls)[field])[0]


def _reader(annotation: Any) -> tuple[Callable[[str], Any], str | None]:
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        (annotation,) = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is tuple:
        return _reader(typing.get_args(annotation)[0])[0], "+"
    if annotation in (int, float, str, Path):
        return annotation, None
    raise TypeError(f"options: no reader for a field of type {annotation!r}; give read=")


def add_options(
    parser: argparse.ArgumentParser,
    cls: type,
    groups: dict[str, Any] | None = None,
    skip: Iterable[str] = (),
    only: Iterable[str] | None = None,
) -> dict[str, Any]:
    """Add an argument per option field of ``cls`` (but ``skip``; of ``only`` when given) to ``parser``.

    ``groups``: argparse groups by title, reused and extended (a command may make one beforehand,
    e.g. mutually exclusive); returned.
    """
    groups = {} if groups is None else groups
    hints = typing.get_type_hints(cls)
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    no_default = {f.name for f in dataclasses.fields(cls) if f.default is f.default_factory is dataclasses.MISSING}
    only = None if only is None else set(only)
    for name, f in flags(cls).items():
        if name in skip or (only is not None and name not in only):
            continue
        where = parser
        if f.group is not None:
            where = groups.get(f.group) or groups.setdefault(f.group, parser.add_argument_group(f.group))
        text = None if f.help is None else f.help.replace("{default}", str(defaults[name]))
        kwargs: dict[str, Any] = {"dest": name, "default": argparse.SUPPRESS, "help": text}
        # A field without a default is required, except in a mutually exclusive group (required as a whole).
        if name in no_default and not isinstance(where, argparse._MutuallyExclusiveGroup):
            kwargs["required"] = True
        if f.switch is not _NO_SWITCH:
            kwargs.update(action="store_const", const=f.switch)
        else:
            read, nargs = (f.read, None) if f.read else _reader(hints[name])
            kwargs.update(type=read, choices=f.choices, metavar=f.metavar, nargs=None if f.append else nargs)
            kwargs["action"] = "append" if f.append else None
        where.add_argument(flag_name(cls, name), **{k: v for k, v in kwargs.items() if v is not None})
    return groups


def given(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """``{field: value}`` of the option fields of ``cls`` that the command line set (tuples for nargs)."""
    values = {name: getattr(args, name) for name in flags(cls) if hasattr(args, name)}
    return {name: tuple(v) if isinstance(v, list) else v for name, v in values.items()}
