"""A small stage runner: each stage declares its inputs and outputs and is skipped when
its outputs are complete and newer than its inputs.

A finished stage leaves ``<work>/.stages/<name>.json`` (its parameters and outputs).
It is redone when that stamp is missing, its parameters changed, an output is gone, or
an input (an upstream stage's stamp or an external path) is newer than the stamp. A
folder given as an input counts by its newest file, so touching one map in an upstream
stage's output folder redoes every stage that reads it, and those downstream of them.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from kitbase.atomic import write_text_atomic


@dataclass(frozen=True)
class Stage:
    """One step of a pipeline.

    Attributes:
        name: unique within the pipeline.
        run: does the work (takes no arguments; the closure holds its configuration).
        outputs: paths that exist when the stage is complete.
        after: names of upstream stages whose results it reads.
        inputs: paths it reads (their modification time counts; a folder's is its newest file's).
        params: what, besides inputs, determines the outputs (JSON-serialisable).
    """

    name: str
    run: Callable[[], object]
    outputs: tuple[Path, ...]
    after: tuple[str, ...] = ()
    inputs: tuple[Path, ...] = ()
    params: dict = field(default_factory=dict)


def newest_file(path: Path) -> Path:
    """``path`` itself, or for a folder the most recently modified file or folder in it."""
    if not path.is_dir():
        return path
    return max((path, *path.rglob("*")), key=lambda p: p.stat().st_mtime)


class Pipeline:
    """Stages run in the order given (each after its upstream stages)."""

    def __init__(self, work: Path, stages: Iterable[Stage]) -> None:
        self.work = Path(work)
        self.stages = list(stages)
        names = [s.name for s in self.stages]
        if len(set(names)) != len(names):
            raise ValueError(f"stage names must be unique, got {names}")
        for i, stage in enumerate(self.stages):
            unknown = [a for a in stage.after if a not in names[:i]]
            if unknown:
                raise ValueError(f"stage {stage.name!r}: upstream stages {unknown} are not defined before it")

    def stamp(self, name: str) -> Path:
        return self.work / ".stages" / f"{name}.json"

    def is_complete(self, stage: Stage) -> tuple[bool, str]:
        """Whether ``stage`` may be skipped, and why not."""
        stamp = self.stamp(stage.name)
        if not stamp.is_file():
            return False, "never run"
        recorded = json.loads(stamp.read_text())
        if recorded.get("params") != json.loads(json.dumps(stage.params, default=str)):
            return False, "parameters changed"
        missing = [str(p) for p in stage.outputs if not p.exists()]
        if missing:
            return False, f"output missing: {missing[0]}"
        t = stamp.stat().st_mtime
        for upstream in stage.after:
            up = self.stamp(upstream)
            if not up.is_file() or up.stat().st_mtime > t:
                return False, f"upstream stage {upstream!r} is newer"
        for path in stage.inputs:
            if not path.exists():
                return False, f"input missing: {path}"
            newest = newest_file(path)
            if newest.stat().st_mtime > t:
                return False, f"input newer: {newest}"
        return True, "up to date"

    def run(self, only: Iterable[str] = (), force: bool = False, log: Callable[[str], None] = print) -> dict[str, float]:
        """Run the stages that are not complete (``only``: just these; ``force``: redo them).

        Returns:
            Seconds spent per stage that ran.
        """
        only = set(only)
        unknown = only - {s.name for s in self.stages}
        if unknown:
            raise ValueError(f"unknown stages {sorted(unknown)}; the pipeline has {[s.name for s in self.stages]}")
        spent = {}
        for stage in self.stages:
            if only and stage.name not in only:
                continue
            done, why = self.is_complete(stage)
            if done and not force:
                log(f"[{stage.name}] skipped: {why}")
                continue
            log(f"[{stage.name}] running ({why})")
            t0 = time.perf_counter()
            stage.run()
            spent[stage.name] = time.perf_counter() - t0
            stamp = self.stamp(stage.name)
            stamp.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(stamp, json.dumps({"params": stage.params, "outputs": [str(p) for p in stage.outputs],
                                                 "seconds": round(spent[stage.name], 2)}, indent=1, default=str) + "\n")
            log(f"[{stage.name}] done in {spent[stage.name]:.1f} s")
        return spent
