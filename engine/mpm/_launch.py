"""A kernel launch with its argument block kept between calls (the per-step fast path).

Taichi's ``kernel(*args)`` re-checks and re-packs every argument, looks the compiled kernel up in
its cache and builds a fresh launch context on each call: about 0.3-0.5 ms for a kernel with 30
ndarray arguments, far more than the work of a step at a few thousand particles.
:class:`CachedLaunch` does that once: it compiles the kernel for one set of template values,
keeps the compiled kernel and the argument slots, and fills launch contexts with plain setter
calls.

On the CPU one launch context is kept: Taichi ndarrays are handed to it as the host addresses of
their memory (``Program.get_ndarray_data_ptr_as_int``), the way numpy arrays are, and a context
holding only such addresses and scalars survives its launch, so each call sets only the
arguments that change. Setting an ndarray argument costs about 1.5 us (the step kernel takes
31), so a step saves about 50 us of its launch. On other backends (an ndarray's memory is not
the host's) each launch fills a fresh context: one holding ndarrays as device allocations is
consumed by its launch (its argument block is rewritten).

It relies on Taichi 1.7's Python launch internals (``Kernel.ensure_compiled``,
``make_launch_context``, ``Program.compile_kernel`` / ``launch_kernel``). When any of them is
missing or fails at set-up, the launch falls back to the plain ``kernel(*args)`` call, which
gives the same results, only slower.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_UNSET = object()


class CachedLaunch:
    """``CachedLaunch(kernel, args)``: args is a full argument list of the kernel (templates
    included). ``launch(values)`` takes a dict {argument position: new value} for the scalar or
    numpy arguments that change, launches, and returns the kernel's return value as a tuple of
    Python numbers (vector returns flattened), or None.

    Template arguments are fixed at construction (they chose the compiled kernel); numpy arguments
    are passed by pointer, so the array must stay alive and keep its shape, dtype and
    C-contiguity while the launch may run (the call is synchronous up to the return)."""

    #: Keep one launch context on the CPU (see the module's docstring); False fills a fresh one
    #: per launch everywhere (the results are the same).
    REUSE = True

    def __init__(self, kernel: Any, args: list):
        self.kernel = kernel
        self.args = list(args)
        self.fast = False
        self.reuse = False
        self._ctx: Any = None
        self._last: dict[int, Any] = {}  # the scalars the kept context holds, by position
        self._ret_n = 0
        self._ret_float = True
        try:
            self._setup()
            self.fast = True
        except Exception:  # noqa: BLE001  (Taichi internals changed: use the plain call)
            self.fast = False

    # ------------------------------------------------------------------ set-up
    def _setup(self) -> None:
        from taichi.lang import impl
        from taichi.lang._ndarray import Ndarray
        from taichi.lang.matrix import VectorType
        from taichi.types import primitive_types as pt
        from taichi.types import template

        primal = self.kernel._primal
        key = primal.ensure_compiled(*self.args)
        self._t_kernel = t_kernel = primal.compiled_kernels[key]
        prog = impl.get_runtime().prog
        self._prog = prog
        self._compiled = prog.compile_kernel(prog.config(), prog.get_device_caps(), t_kernel)
        self._runtime = impl.get_runtime()
        # (argument position, setter kind, launch-context index) of every non-template argument
        self._slots: list[tuple[int, str, tuple[int, ...]]] = []
        self._slot_of: dict[int, tuple[str, tuple[int, ...]]] = {}
        self._ann: dict[int, Any] = {}
        k = 0
        for i, a in enumerate(primal.arguments):
            ann = a.annotation
            if isinstance(ann, template):
                continue
            idx = (k,)
            k += 1
            v = self.args[i]
            if isinstance(v, Ndarray):
                kind = "nd"
            elif isinstance(v, np.ndarray):
                kind = "np"
                self._ann[i] = ann
            elif id(ann) in pt.real_type_ids:
                kind = "f"
            elif id(ann) in pt.integer_type_ids:
                kind = "i"
            else:
                raise TypeError(f"argument {a.name}: no fast path for {type(v).__name__}")
            self._slots.append((i, kind, idx))
            self._slot_of[i] = (kind, idx)
        arch = impl.current_cfg().arch
        from taichi._lib import core as _ti_core

        self.reuse = bool(
            self.REUSE
            and arch in (_ti_core.Arch.x64, _ti_core.Arch.arm64)
            and hasattr(prog, "get_ndarray_data_ptr_as_int")
        )
        ret = primal.return_type
        if ret:
            if len(ret) != 1:
                raise TypeError("one return value at most")
            r = ret[0]
            if isinstance(r, VectorType):
                self._ret_n = int(r.n)
                self._ret_float = r.dtype in pt.real_types
                self._ret_vec = True
            else:
                self._ret_n = 1
                self._ret_float = r in pt.real_types
                self._ret_vec = False

    def _set_np(self, ctx: Any, idx: tuple[int, ...], v: np.ndarray, ann: Any) -> None:
        if not v.flags.c_contiguous:
            raise ValueError("numpy arguments must be C-contiguous")
        ed = 0
        dt = getattr(ann, "dtype", None)
        if dt is not None and hasattr(dt, "ndim"):
            ed = int(dt.ndim)
        shape = v.shape[: v.ndim - ed] if ed else v.shape
        ctx.set_arg_external_array_with_shape(idx, int(v.ctypes.data), v.nbytes, list(shape), 0)

    def _set_nd_host(self, ctx: Any, idx: tuple[int, ...], v: Any) -> None:
        """A Taichi ndarray by the host pointer of its memory (CPU backends only)."""
        a = v.arr
        ptr = int(self._prog.get_ndarray_data_ptr_as_int(a))
        nbytes = int(a.nelement() * a.element_size())
        ctx.set_arg_external_array_with_shape(idx, ptr, nbytes, list(v.shape), 0)

    def _set(self, ctx: Any, kind: str, idx: tuple[int, ...], v: Any, i: int, host: bool = True) -> None:
        """One argument; an ndarray by its host address (`host`, a kept context) or as a device
        allocation (a fresh context)."""
        if kind == "f":
            ctx.set_arg_float(idx, float(v))
        elif kind == "i":
            ctx.set_arg_int(idx, int(v))
        elif kind == "nd":
            if host:
                self._set_nd_host(ctx, idx, v)
            else:
                ctx.set_arg_ndarray(idx, v.arr)
        else:
            self._set_np(ctx, idx, v, self._ann[i])

    def _launch_kept(self, values: dict[int, Any] | None) -> Any:
        """Launch the kept context with only `values` set anew (the first call fills it)."""
        ctx = self._ctx
        if ctx is None:
            ctx = self._t_kernel.make_launch_context()
            self._last = {}
            for i, kind, idx in self._slots:
                v = self.args[i]
                self._set(ctx, kind, idx, v, i)
                if kind in ("f", "i"):
                    self._last[i] = v
            self._ctx = ctx
        elif values:
            slot_of = self._slot_of
            last = self._last
            for i, v in values.items():
                kind, idx = slot_of[i]
                if kind in ("f", "i"):
                    # the kept context holds the scalar set last: set only a new value (a setter
                    # call costs about a microsecond, a launch sets a dozen scalars)
                    prev = last.get(i, _UNSET)
                    if prev == v and (v != 0 or math.copysign(1.0, v) == math.copysign(1.0, prev)):
                        continue  # (0.0 and -0.0 compare equal but are different arguments)
                    last[i] = v
                self._set(ctx, kind, idx, v, i)
        self._prog.launch_kernel(self._compiled, ctx)
        return ctx

    # ------------------------------------------------------------------ call
    def launch(self, values: dict[int, Any] | None = None, result: bool = True) -> tuple | None:
        """Launch with the arguments in `values` replaced (by position). ``result=False``: the
        kernel's return value is not read (None is returned; the fast paths skip the read)."""
        if values:
            for i, v in values.items():
                self.args[i] = v
        if self.fast and self.reuse:
            ctx = self._launch_kept(values)
            return self._result(ctx) if result else None
        if not self.fast:
            out = self.kernel(*self.args)
            if out is None:
                return None
            try:
                return tuple(float(x) for x in out)
            except TypeError:
                return (float(out),)
        # A context holding ndarrays as device allocations is consumed by its launch (its
        # argument block is rewritten), so each launch fills a fresh one: a few dozen plain setter
        # calls, no checks, no cache lookup.
        self._ctx = None  # a kept context would miss the arguments changed here
        ctx = self._t_kernel.make_launch_context()
        for i, kind, idx in self._slots:
            self._set(ctx, kind, idx, self.args[i], i, host=False)
        self._prog.launch_kernel(self._compiled, ctx)
        return self._result(ctx) if result else None

    def _result(self, ctx: Any) -> tuple | None:
        if not self._ret_n:
            return None
        # the runtime's sync() without its materialize(): the fields this kernel uses were
        # materialized when it was compiled
        self._prog.synchronize()
        get = ctx.get_struct_ret_float if self._ret_float else ctx.get_struct_ret_int
        if self._ret_vec:
            return tuple(get((0, j)) for j in range(self._ret_n))
        return (get((0,)),)
