"""terminate_raises: the first SIGTERM unwinds the command as Ctrl-C does; a repeat, arriving while it
cleans up, is ignored."""

from __future__ import annotations

import os
import signal

import pytest

from kitbase.interrupts import Terminated, exit_status, interrupted_line, terminate_raises


def test_the_first_sigterm_raises_and_a_repeat_during_the_clean_up_is_ignored():
    cleaned = []
    with terminate_raises():
        with pytest.raises(Terminated):
            try:
                os.kill(os.getpid(), signal.SIGTERM)
            finally:
                os.kill(os.getpid(), signal.SIGTERM)  # the same stop, sent again (a scheduler and a launcher)
                cleaned.append(True)
    assert cleaned == [True]
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_exit_status_and_line_name_the_signal():
    assert (exit_status(signal.SIGINT), exit_status(signal.SIGTERM)) == (130, 143)
    assert (
        interrupted_line("kittiprep cache", Terminated(), "nothing written")
        == "kittiprep cache: interrupted (SIGTERM); nothing written"
    )
    assert interrupted_line("x", KeyboardInterrupt(), "y") == "x: interrupted (SIGINT); y"
