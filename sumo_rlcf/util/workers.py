"""What every forked worker process of this package runs first."""

from __future__ import annotations

import signal


def worker_signals() -> None:
    """SIGTERM back to the system's default action and SIGINT ignored, in a forked worker (a pool's initializer).

    A forked worker inherits its parent's Python signal handlers (``run`` and ``sweep`` install a SIGTERM handler
    that raises, and stay installed in a process that calls them, such as a test session). A Python handler runs
    only between bytecodes, so the SIGTERM of ``Pool.terminate`` arriving just before an idle worker blocked on its
    task queue's lock was lost, and the pool's join waited forever (the calibration's pool in CI). With the default action the kernel ends the worker at once; Ctrl-C reaches the parent, which then
    terminates its pool."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
