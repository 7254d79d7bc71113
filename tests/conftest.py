"""Test-session hygiene: CLI entry points called in-process (``run.main``, ``sweep.main``) install a SIGTERM
handler; every test gets back the handlers it started with, so none leaks into later tests (and into the
processes they fork)."""

from __future__ import annotations

import signal

import pytest


@pytest.fixture(autouse=True)
def _restore_signal_handlers():
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    yield
    for sig, handler in saved.items():
        if signal.getsignal(sig) is not handler:
            signal.signal(sig, handler)
