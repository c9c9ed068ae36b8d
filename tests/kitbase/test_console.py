"""A command whose reader closes the pipe ends quietly (141), as a Unix tool does."""

import subprocess
import sys

import pytest

from kitbase.console import CLOSED_PIPE, error_line

PROGRAM = """
import sys
from kitbase.console import run_command
from {module} import main as _unused  # the command line imports cleanly

def main():
    for i in range(200000):
        print(f"line {{i}}")
    return 0

sys.exit(run_command(main))
"""


@pytest.mark.parametrize("module", ["kittiprep.cli", "semidepth.cli", "pipelines.__main__"])
def test_closed_pipe_exits_141_without_a_traceback(module):
    proc = subprocess.Popen(
        [sys.executable, "-c", PROGRAM.format(module=module)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout.readline() == b"line 0\n"
    proc.stdout.close()  # what `| head -1` does after its line
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == CLOSED_PIPE == 141
    assert b"Traceback" not in err and b"BrokenPipeError" not in err and err == b""


def test_error_line():
    assert (
        error_line("kittiprep cache", ValueError("a.h5: no such file")) == "kittiprep cache: error: a.h5: no such file"
    )


def test_positive_int_is_the_one_argument_type_of_both_command_lines():
    import argparse

    from kitbase.console import positive_int
    from kitbase.options import reader
    from kittiprep.cache.config import CacheConfig
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.mirror import MirrorConfig
    from semidepth.train.config import TrainConfig

    assert positive_int("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="expected a positive integer, got 0"):
        positive_int("0")
    counts = [
        (CacheConfig, "height"),
        (SynthConfig, "frames"),
        (MirrorConfig, "frames_per_drive"),
        (TrainConfig, "epochs"),
    ]
    assert all(reader(cls, field) is positive_int for cls, field in counts)


def test_a_progress_bar_into_a_log_file_writes_plain_lines(tmp_path):
    """``cmd > log 2>&1``: not one line of carriage-return updates for the whole run, but whole lines,
    at most one every PLAIN_EVERY_S seconds (here: the first and the last of 150 quick steps)."""
    from kitbase.console import progress_bar

    log = tmp_path / "log"
    with open(log, "w") as stream:
        with progress_bar(total=150, unit="step", file=stream) as bar:
            for _ in range(150):
                bar.update(1)
    text = log.read_text()
    lines = text.splitlines()
    assert "\r" not in text and 1 <= len(lines) <= 3 and all(len(line) <= 100 for line in lines), text
    assert lines[-1].startswith("100%") and "150/150" in lines[-1]
