"""``python -m pipelines {demo,kitti,ablation} [options]``: the stages chained."""

from __future__ import annotations

import importlib
import sys

from kitbase.console import BAD_INPUT, USER_ERRORS, error_line, run_command
from kitbase.interrupts import exit_status, interrupted_line, signal_of, terminate_raises

PIPELINES = {
    "demo": "synthetic world -> project -> audit -> cache -> train -> evaluate, with a report",
    "kitti": "a KITTI download: project -> audit -> cache -> train -> evaluate, with a report",
    "ablation": "the paper's claims as rows x seeds on the synthetic world, with Welch's tests",
}
USAGE = "usage: python -m pipelines {" + ",".join(PIPELINES) + "} [options]"


def _main(argv: list[str]) -> int:
    if argv[:1] in (["-h"], ["--help"]):
        rows = "\n".join(f"  {name:<10}{what}" for name, what in PIPELINES.items())
        print(f"{USAGE}\n\npipelines:\n{rows}\n\n'python -m pipelines NAME --help' lists a pipeline's options.")
        return 0
    if not argv or argv[0] not in PIPELINES:
        got = f"unknown pipeline {argv[0]!r}" if argv else "no pipeline named"
        print(f"{USAGE}\npython -m pipelines: error: {got} (choose from {', '.join(PIPELINES)})", file=sys.stderr)
        return BAD_INPUT
    prog = f"python -m pipelines {argv[0]}"
    try:
        with terminate_raises():
            return importlib.import_module(f"pipelines.{argv[0]}").main(argv[1:])
    except USER_ERRORS as exc:
        print(error_line(prog, exc), file=sys.stderr)
        return BAD_INPUT
    except KeyboardInterrupt as exc:  # what it keeps, and how to go on (pipelines.stages.RERUN_RULE)
        from semidepth.train.runtime import TrainingInterrupted

        kept = "finished stages are complete"
        if isinstance(exc, TrainingInterrupted):
            kept = f"training checkpointed at step {exc.step}/{exc.total_steps} ({exc.checkpoint})"
        print(interrupted_line(prog, exc, f"{kept}; rerun the same command to continue"), file=sys.stderr)
        return exit_status(signal_of(exc))


def main(argv: list[str] | None = None) -> int:
    return run_command(lambda: _main(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
