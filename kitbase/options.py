"""Command-line options declared once, on the fields of a frozen configuration dataclass.

A field declared with :func:`option` carries its flag in its metadata: help, argparse group,
how the text is read, and tags a command may ask about (for example whether a resumed run
may change it). The dataclass stays the one home of the field's name, type, default and
check (its ``__post_init__``); :func:`add_options` builds the argparse arguments from the
fields, :func:`given` reads back the fields the command line set, and :func:`tagged` lists
the fields that carry a tag, so that a rule and its error message derive from one place.

Arguments are added with ``default=argparse.SUPPRESS``: a flag not given leaves no
attribute, so a command can tell "not given" (take the preset's or the config's value)
from "given the default".

Example::

    @dataclass(frozen=True)
    class Settings:
        steps: int = option(100, help="optimiser steps (default 100)", tags={"resumable"})
        quiet: bool = option(False, help="no progress bar", switch=True)

    add_options(parser, Settings)
    Settings(**given(parser.parse_args(), Settings))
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

    Attributes:
        help: the flag's help text; ``{default}`` in it is replaced by the field's default.
        group: title of the argparse group it is listed under (None: the parser's own).
        name: the flag, default ``--`` + the field's name with dashes.
        read: how its text becomes a value (default: from the field's annotation: int,
            float, str or Path; each element's for a tuple, which takes one or more values).
        choices, metavar: as argparse's.
        switch: a flag without a value, setting the field to this value (``True`` for a
            field that defaults to False; any value for a ``--no-...`` flag).
        tags: names a command asks about (``"resumable"``, ``"preset"``, ...).
    """

    help: str | None  # None: listed without help
    group: str | None = None
    name: str | None = None
    read: Callable[[str], Any] | None = None
    choices: Sequence | None = None
    metavar: str | None = None
    switch: Any = _NO_SWITCH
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
    """(how one value is read, argparse nargs) from a field's annotation."""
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

    Args:
        groups: argparse groups by title, reused and extended (groups are created in the
            order their first field is declared; a command may create one beforehand, with
            its description, or a mutually exclusive group under a title of its own).
        only: add just these fields (in declaration order), so that a command can place its
            own flags between them.

    Returns:
        The groups by title.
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
        # A field without a default is a required flag, unless it is one of a mutually exclusive
        # group (argparse requires the group instead: ``required=True`` on it).
        if name in no_default and not isinstance(where, argparse._MutuallyExclusiveGroup):
            kwargs["required"] = True
        if f.switch is not _NO_SWITCH:
            kwargs.update(action="store_const", const=f.switch)
        else:
            read, nargs = (f.read, None) if f.read else _reader(hints[name])
            kwargs.update(type=read, choices=f.choices, metavar=f.metavar, nargs=nargs)
        where.add_argument(flag_name(cls, name), **{k: v for k, v in kwargs.items() if v is not None})
    return groups


def given(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """``{field: value}`` of the option fields of ``cls`` that the command line set (tuples for nargs)."""
    out = {}
    for name in flags(cls):
        if hasattr(args, name):
            value = getattr(args, name)
            out[name] = tuple(value) if isinstance(value, list) else value
    return out
