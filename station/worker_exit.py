"""Batch workers exit when the process that started them dies, instead of running on.

Two mechanisms: on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` makes the kernel kill the
worker the moment its parent exits (even inside native code); everywhere, a daemon thread
polls ``os.getppid()`` every :data:`POLL_S` seconds and exits when the parent has changed.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading

#: How often the watchdog thread checks the parent [s].
POLL_S = 0.5
_PR_SET_PDEATHSIG = 1


def _set_pdeathsig() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass  # the watchdog thread still covers it


def _watch(parent_pid: int) -> None:
    stop = threading.Event()
    while not stop.wait(POLL_S):
        if os.getppid() != parent_pid:
            os._exit(1)


def exit_with_parent(parent_pid: int) -> None:
    """Make this process exit when ``parent_pid`` (its parent) dies; if it already has,
    exit now. Call once, early, in the child (e.g. a pool's worker initializer)."""
    _set_pdeathsig()
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(
        target=_watch, args=(parent_pid,), name="exit-with-parent", daemon=True
    ).start()
