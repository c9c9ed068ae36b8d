import argparse
from dataclasses import dataclass
from pathlib import Path

import pytest

from kitbase.options import add_options, flag_name, flags, given, option, reader, tagged


@dataclass(frozen=True)
class Settings:
    out: Path  # not an option: the command passes it
    steps: int = option(100, help="optimiser steps", tags={"resumable"})
    lr: float = option(1e-4, help="learning rate", group="recipe")
    cache: Path | None = option(None, help="a cache", metavar="FILE", tags={"resumable"})
    mode: str = option("semi", help="loss terms", choices=("semi", "supervised"), group="recipe")
    sizes: tuple[int, ...] = option((1, 2), help="sizes")
    quiet: bool = option(False, help="no progress bar", switch=True)
    augment: bool = option(True, help="no augmentation", name="--no-augment", switch=False)
    workers: int | None = option(None, help="workers", read=lambda t: None if t == "auto" else int(t))


def _parse(argv):
    parser = argparse.ArgumentParser()
    groups = add_options(parser, Settings)
    return parser, groups, parser.parse_args(argv)


def test_flags_are_the_option_fields_in_order():
    assert list(flags(Settings)) == ["steps", "lr", "cache", "mode", "sizes", "quiet", "augment", "workers"]
    assert flag_name(Settings, "augment") == "--no-augment" and flag_name(Settings, "steps") == "--steps"
    assert tagged(Settings, "resumable") == ("steps", "cache")


def test_only_what_was_given_comes_back_read_by_its_type():
    _, groups, args = _parse([])
    assert given(args, Settings) == {} and list(groups) == ["recipe"]
    _, _, args = _parse(
        [
            "--steps",
            "7",
            "--lr",
            "0.5",
            "--cache",
            "a.h5",
            "--sizes",
            "3",
            "4",
            "--quiet",
            "--no-augment",
            "--workers",
            "auto",
            "--mode",
            "supervised",
        ]
    )
    assert given(args, Settings) == {
        "steps": 7,
        "lr": 0.5,
        "cache": Path("a.h5"),
        "sizes": (3, 4),
        "quiet": True,
        "augment": False,
        "workers": None,
        "mode": "supervised",
    }
    assert Settings(out=Path("o"), **given(args, Settings)).steps == 7


def test_bad_values_are_refused_by_argparse(capsys):
    with pytest.raises(SystemExit):
        _parse(["--mode", "other"])
    assert "invalid choice: 'other'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _parse(["--steps", "x"])
    assert "invalid int value: 'x'" in capsys.readouterr().err


def test_help_lists_each_flag_once_in_its_group():
    parser, _, _ = _parse([])
    text = parser.format_help()
    assert text.count("--steps") == 2  # usage line and its entry
    assert "recipe:\n  --lr LR" in text and "--cache FILE" in text


def test_a_field_of_an_unreadable_type_needs_a_reader():
    @dataclass(frozen=True)
    class Odd:
        pair: dict = option(None, help="?")

    with pytest.raises(TypeError, match="no reader for a field of type <class 'dict'>; give read="):
        add_options(argparse.ArgumentParser(), Odd)


def test_only_places_some_fields_and_help_names_the_default():
    parser = argparse.ArgumentParser()
    add_options(parser, Settings, only=["steps", "mode"])
    assert [a.dest for a in parser._actions[1:]] == ["steps", "mode"]
    assert reader(Settings, "workers")("auto") is None and reader(Settings, "sizes")("3") == 3

    @dataclass(frozen=True)
    class Shown:
        steps: int = option(100, help="optimiser steps (default {default})")

    parser = argparse.ArgumentParser()
    add_options(parser, Shown)
    assert "optimiser steps (default 100)" in parser.format_help()


def test_a_field_without_default_is_a_required_flag_unless_an_exclusive_group_holds_it(capsys):
    @dataclass(frozen=True)
    class Needs:
        raw: Path = option(help="root")
        out: Path = option(help="where", group="target")
        resume: Path | None = option(None, help="continue", group="target")

    parser = argparse.ArgumentParser(prog="p")
    target = parser.add_mutually_exclusive_group(required=True)
    add_options(parser, Needs, {"target": target})
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "o"])
    assert "the following arguments are required: --raw" in capsys.readouterr().err
    assert given(parser.parse_args(["--raw", "r", "--resume", "x"]), Needs) == {"raw": Path("r"), "resume": Path("x")}
