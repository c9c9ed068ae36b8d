"""Per-step time split of the training loop, without stalling a GPU.

The loop marks the end of each phase of a step: ``data`` (waiting for the loader),
``prep`` (the copy to the device, uint8 -> float, masks, augmentation), ``forward``,
``loss``, ``backward`` and ``optimizer``. On the CPU every phase is host wall time. On
CUDA, work is asynchronous: the host's clock would charge a kernel to whichever phase
happens to wait for it. So each mark also records a CUDA event, and the device phases are
the times between events on the GPU's own timeline; ``data`` stays the host's wait for
the loader (what tells a user the GPU is starved). The events of a step are read only
when its last one has completed, which the loop arranges at its next synchronisation
point, so timing adds no synchronisation of its own.
"""

from __future__ import annotations

import time

import torch

PHASES = ("data", "prep", "forward", "loss", "backward", "optimizer")


class StepTimer:
    """The marks of one step.

    Args:
        device: the training device (events are recorded on CUDA).
    """

    def __init__(self, device: torch.device) -> None:
        self._cuda = device.type == "cuda"
        self._host = [time.perf_counter()]
        self._events: list[torch.cuda.Event] = []
        self._names: list[str] = []
        if self._cuda:
            self._events.append(self._event())

    def _event(self) -> torch.cuda.Event:
        event = torch.cuda.Event(enable_timing=True)
        event.record()
        return event

    def mark(self, phase: str) -> None:
        """End ``phase`` (the next name of :data:`PHASES`)."""
        expected = PHASES[len(self._names)] if len(self._names) < len(PHASES) else None
        if phase != expected:
            raise ValueError(f"StepTimer.mark: expected phase {expected!r}, got {phase!r}")
        self._names.append(phase)
        self._host.append(time.perf_counter())
        if self._cuda:
            self._events.append(self._event())

    @property
    def host_seconds(self) -> float:
        """Host wall time from the start to the last mark."""
        return self._host[-1] - self._host[0]

    def split(self) -> dict[str, float]:
        """``{"<phase>_s": seconds}`` for every marked phase (waits for the step's last event on CUDA)."""
        out = {}
        if self._cuda:
            self._events[-1].synchronize()
        for k, name in enumerate(self._names):
            if self._cuda and name != "data":
                seconds = self._events[k].elapsed_time(self._events[k + 1]) / 1000.0
            else:
                seconds = self._host[k + 1] - self._host[k]
            out[f"{name}_s"] = seconds
        return out
