"""Python ``LeafSystem`` subclasses that a deleted diagram takes with it.

With pydrake 1.51 on CPython 3.11 a diagram that holds a Python ``LeafSystem`` is never
freed: ``del`` and ``gc.collect()`` leave the diagram, its builder, the plants, the scene
graph and every render engine alive (measured: the whole station, 6.6-26 MB per station).
pydrake ties a system to its builder and ports by garbage-collectable reference cycles, so
two things break the collection:

1. A Python subclass of a pybind11 class with a managed ``__dict__`` gets a second ``__dict__``
   slot pointing at the same dict, so the collector visits that dict twice, miscounts its
   references and takes it (and all it reaches) for externally referenced. A subclass that
   declares ``__slots__ = ()`` adds no slot; its attributes still live in the managed dict.
2. Output-port calc callbacks (``DeclareVectorOutputPort``, ``DeclareAbstractOutputPort``) are
   held by C++, out of the collector's sight; a bound method there holds its system forever.
   :func:`weak_callback` passes the method without a strong reference to the system (event
   callbacks are held where the collector sees them, and need nothing).

So every LeafSystem of ours declares ``__slots__ = ()`` and passes output calcs through
:func:`weak_callback`. ``tests/station/test_station_lifetime.py`` checks that a station is
freed.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Any


def weak_callback(method: Callable[..., Any]) -> Callable[..., Any]:
    """``method`` (a bound method of a system) as a callable that holds its system weakly.

    The system must outlive the callback's calls, which the diagram ensures: pydrake keeps
    an added system alive as long as its diagram (or builder) is.
    """
    ref = weakref.WeakMethod(method)
    name = getattr(method, "__qualname__", repr(method))

    def call(*args: Any) -> Any:
        bound = ref()
        if bound is None:
            raise RuntimeError(f"{name} was called after its system was freed")
        return bound(*args)

    return call
