"""One BLAS thread while a detector runs.

numpy's OpenBLAS spins its worker threads for about 0.1 s after each multithreaded call
(``(N, 3) @ (3, 3)`` frame transforms are enough to start them). On a 2-core machine those
spinning threads then take a core from torch's next convolution: measured on the ``ngs``
detector's grasp heatmap model, 48-62 ms per frame after the cloud preparation against
21-24 ms with one BLAS thread. Detections only do small matrix products in numpy, so one
thread loses nothing there.

``single_blas_thread()`` (and the ``one_blas_thread`` decorator of ``detect`` methods) limits
the BLAS libraries loaded by its first use (numpy's, SciPy's and OpenCV's OpenBLAS) to one
thread inside a ``with`` block and restores them after; torch's own thread pool is left as
it is.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import TypeVar

F = TypeVar("F", bound=Callable)

_controller = None


def single_blas_thread() -> AbstractContextManager:
    """A context manager: one BLAS thread inside (module docstring)."""
    global _controller
    if _controller is None:  # on first use, not at import: the libraries must be loaded
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


def one_blas_thread(method: F) -> F:
    """Decorator: ``method`` runs inside :func:`single_blas_thread`."""

    @functools.wraps(method)
    def wrapped(*args, **kwargs):
        with single_blas_thread():
            return method(*args, **kwargs)

    return wrapped  # type: ignore[return-value]
