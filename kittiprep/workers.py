"""Ending the worker processes an in-process run started.

joblib's default backend (loky) keeps its worker processes alive after ``Parallel``
returns, to reuse them; from a notebook or a test session they outlive the call by up
to loky's idle timeout (and longer, seen), each holding its memory. The stages call
:func:`shutdown_workers` when they finish, so no worker outlives the build that started
it. The next ``Parallel`` starts fresh workers (about a second). joblib has no public
call for this; loky's reusable executor is shut down directly. loky's resource tracker
(one small process, no data) is left running: stopping it while joblib's memory-mapped
folders are registered with it makes the next tracker print KeyError tracebacks.
"""

from __future__ import annotations


def shutdown_workers() -> None:
    """Stop loky's reusable worker processes, waiting for them to exit."""
    from joblib.externals.loky import reusable_executor

    executor = getattr(reusable_executor, "_executor", None)  # the next Parallel replaces a shut-down one
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)
