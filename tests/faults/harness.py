"""Helpers of the fault-injection suite (fixtures in conftest.py): a tiny network, CLI subprocesses.

The training runs here go through the real ``semidepth train`` command with a network
made small (``decoder_channels=4``, ResNet18, 64 x 128, batch 2) so that a step takes a
fraction of a second; a new run's config is shrunk by wrapping ``config_from_args`` (in
process: the ``tiny_net`` fixture; in a subprocess: :data:`TRAIN_MAIN`), and a resumed
run reads it back from its ``config.json`` like any other.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TRAIN_OPTIONS = ("--batch-size", "2", "--encoder", "resnet18", "--no-augment", "--quiet", "--threads", "1")

TRAIN_MAIN = textwrap.dedent("""
    import sys
    import semidepth.commands.train as command
    from tests.faults.harness import shrink

    command.config_from_args = shrink(command.config_from_args)
    from semidepth.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def shrink(config_from_args):
    """``config_from_args`` whose new runs have the tiny network."""
    def tiny(args):
        config, resume = config_from_args(args)
        return (config if resume else replace(config, decoder_channels=4)), resume
    return tiny


def env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def start_train(tmp_path: Path, *args: str) -> subprocess.Popen:
    """``semidepth train ARGS`` (tiny network) as a subprocess in its own session."""
    script = tmp_path / "train_main.py"
    script.write_text(TRAIN_MAIN)
    return subprocess.Popen([sys.executable, str(script), "train", *args], cwd=REPO, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def wait_for(condition, proc: subprocess.Popen, what: str, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended before {what}: {proc.communicate()}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def steps_logged(metrics: Path) -> int:
    from semidepth.train.logging import read_metrics

    return len([r for r in read_metrics(metrics) if "total" in r]) if metrics.exists() else 0
