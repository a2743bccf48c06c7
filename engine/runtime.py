"""Taichi start-up in one place: backend choice and the offline kernel cache.

Import taichi only through :func:`init_taichi` so that light commands (``validate``,
``--help``) never pay for it.
"""

from __future__ import annotations

import os
from pathlib import Path

_BACKEND: str | None = None

#: Where compiled kernels are kept between runs unless $PHYSCHOREO_CACHE says otherwise.
DEFAULT_CACHE = Path.home() / ".cache" / "physchoreo" / "taichi"
#: Largest size of the kernel cache before Taichi drops its least recently used quarter, bytes
#: ($PHYSCHOREO_CACHE_MB in MiB overrides it). Taichi's own default, 100 MiB, holds about 28 of
#: the step kernels (3.5 MB each, one per set of materials, ground and friction; the liquid
#: step's besides): a user of a few scenes and timelines, or the test suite, went past it, and
#: each kernel dropped was compiled again later, half a minute to several minutes on two cores.
CACHE_MAX_BYTES = 1 << 30


def cache_dir() -> Path:
    """The folder of Taichi's offline cache: ``$PHYSCHOREO_CACHE`` or ``~/.cache/physchoreo/taichi``."""
    env = os.environ.get("PHYSCHOREO_CACHE")
    return Path(env) if env else DEFAULT_CACHE


def cache_max_bytes() -> int:
    """The kernel cache's size limit: $PHYSCHOREO_CACHE_MB (MiB, a positive number, at most
    2047: Taichi keeps the limit in a 32-bit integer) or CACHE_MAX_BYTES."""
    env = os.environ.get("PHYSCHOREO_CACHE_MB", "").strip()
    if env:
        try:
            mb = float(env)
        except ValueError:
            mb = 0.0
        if mb > 0:
            return min(int(mb * (1 << 20)), (1 << 31) - 1)
    return CACHE_MAX_BYTES


def backend() -> str | None:
    """The backend chosen by the first :func:`init_taichi` call ("cpu"/"cuda"), or None before it."""
    return _BACKEND


def _cuda_driver_present() -> bool:
    """True when the CUDA driver library can be found (a device may still be missing)."""
    import ctypes.util

    if ctypes.util.find_library("cuda"):
        return True
    for path in (
        "/usr/lib/x86_64-linux-gnu/libcuda.so.1",
        "/usr/lib64/libcuda.so.1",
        "/usr/lib/wsl/lib/libcuda.so.1",
    ):
        if os.path.exists(path):
            return True
    return False


def init_taichi(arch: str = "auto") -> str:
    """Start Taichi once per process and return the backend name, "cpu" or "cuda".

    arch: "auto" (cuda when a CUDA device works, else cpu), "cpu" or "cuda". Idempotent: a later
    call returns the backend of the first call whatever it asks for (Taichi cannot be restarted
    without losing every field). float32 is the default float type; kernels are cached on disk.
    """
    global _BACKEND  # noqa: PLW0603  (one Taichi runtime per process)
    if _BACKEND is not None:
        return _BACKEND
    if arch not in ("auto", "cpu", "cuda"):
        raise ValueError(f"arch must be auto, cpu or cuda, not {arch!r}")
    os.environ["TI_SKIP_VERSION_CHECK"] = "ON"
    import taichi as ti

    cache = cache_dir()
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError:
        pass
    common = dict(
        default_fp=ti.f32,
        default_ip=ti.i32,
        offline_cache=True,
        offline_cache_file_path=str(cache),
        offline_cache_max_size_of_files=cache_max_bytes(),
        log_level=ti.WARN,
        random_seed=0,
    )
    if arch == "cpu":
        ti.init(arch=ti.cpu, **common)
        chosen = "cpu"
    elif arch == "auto" and not _cuda_driver_present():
        ti.init(arch=ti.cpu, **common)  # no driver: skip Taichi's CUDA probe and its warnings
        chosen = "cpu"
    else:
        # Taichi falls back to the CPU by itself when no CUDA device works.
        ti.init(arch=ti.cuda, **common)
        chosen = "cuda" if ti.lang.impl.current_cfg().arch == ti.cuda else "cpu"
        if arch == "cuda" and chosen != "cuda":
            raise RuntimeError("arch cuda was asked for but no CUDA device is available")
    if os.environ.get("PHYSCHOREO_TAICHI_SOURCE_HINTS", "") != "1":
        _short_source_hints()
    _quick_class_check()
    _source_once()
    _BACKEND = chosen
    return chosen


def _short_source_hints() -> None:
    """Make Taichi's per-statement source hints one line ("file", line N, in f).

    Taichi turns every kernel from Python source into its IR in each new process (its offline
    cache skips only the machine-code step), and for every statement it formats a hint for error
    messages: the source line wrapped with a caret line under it, about half of that start-up
    work (seconds for the MPM step). The short hint names the same file and line. Set
    PHYSCHOREO_TAICHI_SOURCE_HINTS=1 to keep Taichi's full hints (when debugging a kernel)."""
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:  # a Taichi without that class: nothing to shorten
        return
    if getattr(ASTTransformerContext, "_physchoreo_short", False):
        return

    def get_pos_info(self, node):
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}:\n'

    ASTTransformerContext.get_pos_info = get_pos_info
    ASTTransformerContext._physchoreo_short = True


def _quick_class_check() -> None:
    """Make Taichi's "is this function defined inside a class?" check read one source line.

    Each ``@ti.func`` and ``@ti.kernel`` decoration asks it, and the MPM step's functions are
    decorated as the step is built for a scene. Taichi answers with ``inspect.getframeinfo``,
    which looks the frame's module up by scanning every loaded module (about 2 ms a call here, 80
    calls for the default scene). The same answer comes from the frame's file and line through
    ``linecache``, which ``inspect`` reads in the end too."""
    try:
        from taichi.lang import kernel_impl
    except ImportError:
        return
    patterns = getattr(kernel_impl, "_KERNEL_CLASS_STACKFRAME_STMT_RES", None)
    if patterns is None or getattr(kernel_impl, "_physchoreo_quick", False):
        return
    import itertools
    import linecache
    import sys

    original = kernel_impl._inside_class

    def _inside_class(level_of_class_stackframe):
        try:
            frame = sys._getframe(level_of_class_stackframe)
            lineno = frame.f_lineno
            if frame.f_lasti >= 0 and hasattr(frame.f_code, "co_positions"):
                # the first line of the running instruction, as inspect.getframeinfo takes it
                pos = next(itertools.islice(frame.f_code.co_positions(), frame.f_lasti // 2, None))
                lineno = pos[0] if pos[0] is not None else lineno
            line = linecache.getline(frame.f_code.co_filename, lineno).strip()
        except (ValueError, AttributeError, StopIteration):
            return False
        return any(p.match(line) for p in patterns)

    kernel_impl._inside_class = _inside_class
    kernel_impl._physchoreo_quick = True
    kernel_impl._physchoreo_original_inside_class = original


def _source_once() -> None:
    """Look each Taichi function's source up once per process instead of at every call site.

    Taichi inlines a ``@ti.func`` at each call and reads its source again each time through
    ``inspect.getsourcelines`` (which looks the module up by scanning every loaded module) and
    ``inspect.getsourcefile``: 283 lookups for the default scene's step, about a seventh of
    building its kernels in a new process. A function's source does not change while the process
    runs (``inspect`` itself answers from ``linecache``), so the answers are kept per code object;
    each call gets its own copy of the lines."""
    try:
        from taichi.lang import kernel_impl
    except ImportError:
        return
    if getattr(kernel_impl, "_physchoreo_source_once", False):
        return

    def once(lookup, copy):
        seen: dict = {}

        def cached(obj):
            key = getattr(obj, "__code__", None)
            if key is None:
                return lookup(obj)
            got = seen.get(key)
            if got is None:
                got = seen[key] = lookup(obj)
            return copy(got)

        return cached

    kernel_impl.getsourcelines = once(kernel_impl.getsourcelines, lambda got: (list(got[0]), got[1]))
    kernel_impl.getsourcefile = once(kernel_impl.getsourcefile, lambda got: got)
    kernel_impl._physchoreo_source_once = True
