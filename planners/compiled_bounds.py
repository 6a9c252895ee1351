"""Compiled bounds: a contributor's numba kernel and its named parameter pack, composed into the shield.

A bound contributor that offers a compiled path (``contributors.CompiledBounds``) hands over a kernel,
registered with ``@bounds_kernel``::

    @bounds_kernel("step")
    @njit(cache=True)
    def accel_kernel(pack, q, last, has_last, lb, ub):  # narrow [lb, ub] in place
        ...  # pack[j].step: joint j's value of the field "step"

and a pack, ``bounds_pack(accel_kernel, n, step=...)``: a record array with one record per joint, each field
named. ``last`` is the shield's last command (``has_last``: whether it has one; the first call after a reset
starts from the measured velocity). ``narrow_all(packs, ...)`` runs the kernels of a tuple of packs in
order, in one compiled call: the single env's fast path and the batched shield's filter both call it
(projection.project_box), and the contributors' Python path calls it with their own pack alone.

Why records: numba's parallel loops pass a tuple of arrays but no tuple of tuples, and an array of records
types the same for every joint count, so one compilation serves every robot. The kernel is found from the
pack's type at compile time: its first field is the kernel's tag (module, name and a hash of its source), so
a kernel whose source changes gets a new type and numba's cache never returns the code of the old one
(numba cannot see a change in a function the kernel calls from another module: clear its cache then).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import re
import sys

import numpy as np
from numba import literal_unroll, njit
from numba.extending import overload

from planners.problem import BOUNDS, Contributor

_KERNELS: dict[str, tuple] = {}  # tag -> (kernel, field names)


def bounds_kernel(*fields: str):
    """Register a compiled bounds kernel ``kernel(pack, q, last, has_last, lb, ub)`` whose pack has these
    per-joint ``fields`` (module docstring)."""
    if not fields or not all(isinstance(f, str) and f.isidentifier() and not f.startswith("kernel_") for f in fields):
        raise ValueError(f"fields must be identifiers (not starting with 'kernel_'), got {fields!r}")

    def register(kernel):
        function = getattr(kernel, "py_func", None)
        if function is None:
            raise TypeError(f"bounds_kernel registers a numba njit function, got {kernel!r}")
        module = sys.modules.get(function.__module__)
        if getattr(module, "__file__", None) is None:  # numba caches the shield's kernels with it, by module
            raise ValueError(f"a bounds kernel must be defined in a module file (a .py numba can import again), "
                             f"got {function.__qualname__} of module {function.__module__!r}")
        tag = _tag(function)
        _KERNELS[tag] = (kernel, fields)
        kernel.bounds_tag = tag
        return kernel

    return register


def _tag(function) -> str:
    source = f"{function.__module__}.{function.__qualname__}\n{inspect.getsource(function)}"
    name = re.sub(r"\W", "_", function.__qualname__)
    return f"kernel_{name}_{hashlib.sha1(source.encode()).hexdigest()[:12]}"


def bounds_pack(kernel, n: int, **values) -> np.ndarray:
    """The pack of a registered ``kernel`` for n joints: one record per joint; each of the kernel's fields
    given once, as one number or one per joint."""
    tag = getattr(kernel, "bounds_tag", None)
    if tag not in _KERNELS:
        raise ValueError(f"kernel must be registered with @bounds_kernel, got {kernel!r}")
    fields = _KERNELS[tag][1]
    if set(values) != set(fields):
        raise ValueError(f"{kernel.py_func.__qualname__}'s pack takes the fields {fields}, got {tuple(values)}")
    dtype = _dtype(tag, fields)
    pack = np.zeros(n, dtype=dtype)
    for name in fields:
        value = np.asarray(values[name], dtype=float)
        if value.shape not in ((), (n,)):
            raise ValueError(f"{name} must be one number or {n} (one per joint), got shape {value.shape}")
        pack[name] = value
    return pack


@functools.cache
def _dtype(tag: str, fields: tuple) -> np.dtype:
    return np.dtype([(tag, np.uint8)] + [(name, np.float64) for name in fields], align=True)


def narrow_bounds(pack, q, last, has_last, lb, ub):
    """One pack's kernel (compiled only: the kernel is chosen by the pack's type)."""
    raise NotImplementedError("narrow_bounds runs inside compiled code: call narrow_all((pack,), ...)")


@overload(narrow_bounds)
def _narrow_bounds(pack, q, last, has_last, lb, ub):
    tag = next(iter(pack.dtype.fields))
    if tag not in _KERNELS:
        raise TypeError(f"no bounds kernel registered for the pack field {tag!r}")
    kernel = _KERNELS[tag][0]

    def narrow(pack, q, last, has_last, lb, ub):
        kernel(pack, q, last, has_last, lb, ub)

    return narrow


@njit(cache=True)
def narrow_all(packs, q, last, has_last, lb, ub):
    """Each pack's kernel in order on [lb, ub] at joint angles q and last command ``last``."""
    for pack in literal_unroll(packs):
        narrow_bounds(pack, q, last, has_last, lb, ub)


class CompiledBounds(Contributor):
    """Bounds with a compiled kernel (compiled_bounds.py): the shield composes its fast path and its
    batched filter from each part's ``kernel`` and ``pack(dt)``, so a new one is one class and its kernel.
    The shield hands every part its last command (``set_last``; None: it has none) before each build; the
    Python paths (``apply``, ``narrow_box``) run the same kernel on the part's own pack."""

    phase = BOUNDS
    kernel = None  # a @bounds_kernel
    uses_last = True  # False: the kernel ignores the last command (the shield need not hand it over)

    def __init__(self, n: int):
        self.last = np.zeros(n)
        self.has_last = False

    def set_last(self, qdot) -> None:
        """The last command the shield sent (None: none since the reset)."""
        self.has_last = qdot is not None
        if self.has_last:
            self.last[:] = qdot

    def pack(self, dt: float) -> np.ndarray:
        """The kernel's parameters at step dt (``compiled_bounds.bounds_pack``)."""
        raise NotImplementedError

    def apply(self, builder, state, dt):
        self.narrow_box(state, dt, builder.lb, builder.ub)

    def narrow_box(self, state, dt, lb, ub):
        narrow_all((self.pack(dt),), state.q, self.last, self.has_last, lb, ub)
        return True
