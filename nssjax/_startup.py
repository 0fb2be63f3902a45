"""Ctrl-C while the ``nssjax`` command starts: importing JAX takes seconds, and a SIGINT then
either lands in a callback whose exceptions Python ignores (JAX's garbage-collector callback:
the run went on and wrote its outputs, exit 0) or ends the process with a raw traceback (both
found by ``experiments/fuzz.py``). In the command-line process only (the ``nssjax`` script or
``python -m nssjax``; never when a program imports nssjax, and never over a handler someone
else installed), a handler that only remembers the interrupt is installed before anything
heavy is imported; ``nssjax.cli.main`` then exits with 130 before any work. No imports here
beyond the standard library."""

from __future__ import annotations

import os
import signal
import sys
import threading

__all__ = ["interrupted_at_start", "remember_interrupts_if_cli"]

_INTERRUPTED = [False]


def _is_cli() -> bool:
    if sys.argv and os.path.basename(sys.argv[0]) == "nssjax":
        return True
    orig = getattr(sys, "orig_argv", [])
    return any(a == "-m" and b == "nssjax" for a, b in zip(orig, orig[1:], strict=False))


def _remember(signum, frame) -> None:
    _INTERRUPTED[0] = True


def remember_interrupts_if_cli() -> None:
    """Install the remembering handler, in the command-line process only."""
    if not _is_cli() or threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _remember)


def interrupted_at_start() -> bool:
    """Whether a Ctrl-C came while the command started (before its own guard was on)."""
    return _INTERRUPTED[0]
