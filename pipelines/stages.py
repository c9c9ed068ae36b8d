"""A small stage runner. Each stage leaves ``<work>/.stages/<name>.json`` (state ``started`` or ``done``,
parameters, outputs); a rerun skips a stage done with the same parameters, its outputs present and no input
newer; continues one interrupted (or missing an output); and redoes one whose parameters or inputs changed,
which replaces an earlier run's outputs and is refused unless asked (``--restart``, ``--force``)."""

from __future__ import annotations

import argparse
import json
import shutil
import time
from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kitbase.atomic import write_text_atomic
from kitbase.options import add_options, flag_name, flags, given, option, reader
from kitbase.run_lock import run_lock

RERUN_RULE = (
    "A rerun continues what was interrupted (training from its checkpoint); a stage whose settings or inputs "
    "changed is refused, naming the change, until --restart asks to redo it."
)
LOCK_NAME = ".pipeline.lock"  # held by the pipeline writing the work folder (kitbase.run_lock)
SKIP, RUN, CONTINUE, REDO = "skip", "run", "continue", "redo"
ANY = "any"  # the tag of an option taking zero or more values (nargs="*")


class StageRefused(ValueError):
    """Running a stage would replace what an earlier run made, and no one asked for it."""


@dataclass(frozen=True)
class Stage:
    """One step of a pipeline: ``run()`` does the work (continuing its own unfinished work), ``outputs``
    exist once it is complete, ``after`` names the upstream stages it reads, ``inputs`` the paths it
    reads (a folder counts by its newest file), ``params`` (JSON) the rest that determines the outputs;
    ``clear`` is what it writes besides them, removed with them before a redo that was asked for."""

    name: str
    run: Callable[[], object]
    outputs: tuple[Path, ...]
    after: tuple[str, ...] = ()
    inputs: tuple[Path, ...] = ()
    params: dict = field(default_factory=dict)
    clear: tuple[Path, ...] = ()


def changed_settings(recorded: dict, given: dict) -> str:
    """``"lr 0.0001 -> 0.001, seed 0 -> 1"``: the parameters that differ, as recorded and as given."""
    given = json.loads(json.dumps(given, default=str))
    keys = [k for k in {**recorded, **given} if recorded.get(k) != given.get(k)]
    return ", ".join(f"{k} {json.dumps(recorded.get(k))} -> {json.dumps(given.get(k))}" for k in keys)


def pipeline_lock(work: Path) -> AbstractContextManager[Path]:
    """Hold ``work``'s lock (creating ``work``) while a pipeline writes it."""
    work.mkdir(parents=True, exist_ok=True)
    return run_lock(work / LOCK_NAME, work)


@dataclass(frozen=True, kw_only=True)
class RunFlags:
    """The base of each pipeline's options (:meth:`Pipeline.run`)."""

    only: tuple[str, ...] = option((), help="run just these stages", tags={ANY})
    force: bool = option(False, help="redo the stages run from scratch, even when up to date", switch=True)
    restart: bool = option(
        False,
        help="redo the stages whose settings or inputs changed from scratch (their earlier outputs are "
        "replaced); without it such a stage is refused, and an interrupted one is continued",
        switch=True,
    )


def command(cls: type, prog: str, about: str, exclusive: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``cls``: a flag per option field (its own, then :class:`RunFlags`'; one tagged :data:`ANY`
    takes zero or more values); the fields of the group titled ``exclusive`` are mutually exclusive."""
    p = argparse.ArgumentParser(prog=prog, description=about, formatter_class=argparse.RawDescriptionHelpFormatter)
    groups = {exclusive: p.add_mutually_exclusive_group()} if exclusive else None
    run = flags(RunFlags)
    for name, f in [*((n, f) for n, f in flags(cls).items() if n not in run), *run.items()]:
        if ANY in f.tags:
            kw = dict(type=reader(cls, name), choices=f.choices, help=f.help, default=argparse.SUPPRESS)
            p.add_argument(flag_name(cls, name), dest=name, nargs="*", **kw)
        else:
            add_options(p, cls, groups, only=[name])
    return p


def parse(p: argparse.ArgumentParser, cls: type, argv: list[str] | None) -> Any:
    """``cls`` from ``argv``; a ValueError of its checks is the parser's error."""
    args = p.parse_args(argv)
    try:
        return cls(**given(args, cls))
    except ValueError as exc:
        p.error(str(exc))


class Pipeline:
    """Stages run in the order given (each after its upstream stages)."""

    def __init__(self, work: Path, stages: Iterable[Stage]) -> None:
        self.work = Path(work)
        self.stages = list(stages)
        names = [s.name for s in self.stages]
        if len(set(names)) != len(names):
            raise ValueError(f"stage names must be unique, got {names}")
        for i, stage in enumerate(self.stages):
            if unknown := [a for a in stage.after if a not in names[:i]]:
                raise ValueError(f"stage {stage.name!r}: upstream stages {unknown} are not defined before it")

    def stamp(self, name: str) -> Path:
        return self.work / ".stages" / f"{name}.json"

    def _stale(self, stage: Stage, since: float) -> str | None:
        for upstream in stage.after:
            up = self.stamp(upstream)
            if not up.is_file() or up.stat().st_mtime > since:
                return f"upstream stage {upstream!r} is newer"
        for path in stage.inputs:
            if not path.exists():
                return f"input missing: {path}"
            newest = max((path, *path.rglob("*")), key=lambda p: p.stat().st_mtime) if path.is_dir() else path
            if newest.stat().st_mtime > since:
                return f"input newer: {newest}"
        return None

    def plan(self, stage: Stage) -> tuple[str, str]:
        """``(action, why)``: :data:`SKIP`, :data:`RUN`, :data:`CONTINUE` or :data:`REDO` (replacing earlier outputs)."""
        stamp = self.stamp(stage.name)
        made = any(p.exists() for p in (*stage.outputs, *stage.clear))
        if not stamp.is_file():
            return (REDO, "its outputs exist without a record of how they were made") if made else (RUN, "never run")
        recorded = json.loads(stamp.read_text())
        changed = changed_settings(recorded.get("params", {}), stage.params)
        if recorded.get("state", "done") == "started":
            if changed:
                return (REDO, f"interrupted with other settings ({changed})") if made else (RUN, "never finished")
            return CONTINUE, "interrupted: continuing it"
        if changed:
            return (REDO, f"settings changed ({changed})") if made else (RUN, "settings changed, no output left")
        if (missing := next((p for p in stage.outputs if not p.exists()), None)) is not None:
            return CONTINUE, f"output missing: {missing}"
        stale = self._stale(stage, stamp.stat().st_mtime)
        return (REDO, stale) if stale else (SKIP, "up to date")

    def is_complete(self, stage: Stage) -> tuple[bool, str]:
        """Whether ``stage`` may be skipped, and why not."""
        action, why = self.plan(stage)
        return action == SKIP, why

    def _write_stamp(self, stage: Stage, state: str, seconds: float | None = None) -> None:
        stamp = self.stamp(stage.name)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        record = {"state": state, "params": stage.params, "outputs": [str(p) for p in stage.outputs]}
        if seconds is not None:
            record["seconds"] = round(seconds, 2)
        write_text_atomic(stamp, json.dumps(record, indent=1, default=str) + "\n")

    def run(self, only: Iterable[str] = (), force=False, log: Callable[[str], None] = print, restart=False) -> dict:
        """Run the stages not complete (``only``: just these; ``force``: redo them; ``restart``: redo the
        changed ones rather than raise StageRefused); returns the seconds per stage that ran."""
        only = set(only)
        if unknown := only - {s.name for s in self.stages}:
            raise ValueError(f"unknown stages {sorted(unknown)}; the pipeline has {[s.name for s in self.stages]}")
        spent = {}
        for stage in (s for s in self.stages if not only or s.name in only):
            action, why = self.plan(stage)
            if action == SKIP and not force:
                log(f"[{stage.name}] skipped: {why}")
                continue
            if force or action == REDO:
                made = (p for p in (*stage.clear, *stage.outputs) if p.exists())  # lazily: clear holds outputs
                if not (force or restart):
                    raise StageRefused(
                        f"{next(made)}: stage {stage.name!r}: {why}; redoing it replaces what an earlier run made: "
                        "rerun with --restart to redo it, or choose another --out"
                    )
                for path in made:
                    shutil.rmtree(path) if path.is_dir() else path.unlink()
                why = f"{why}; redone from scratch" if action != SKIP else "forced: redone from scratch"
            log(f"[{stage.name}] running ({why})")
            self._write_stamp(stage, "started")
            t0 = time.perf_counter()
            stage.run()
            spent[stage.name] = time.perf_counter() - t0
            self._write_stamp(stage, "done", spent[stage.name])
            log(f"[{stage.name}] done in {spent[stage.name]:.1f} s")
        return spent
