"""The one place that initialises Taichi.

The architecture comes from, in this order: the `arch` argument (CLI `--arch`, scene `arch`), the
environment variable SPRAYTAICHI_ARCH, else "cpu". Only "cpu" and "cuda" are accepted: `ti.gpu` and
`ti.opengl`/`ti.vulkan` crash the process on machines without a GPU, so they are never chosen
implicitly. "cuda" is checked against the CUDA driver first, so asking for it on a machine without a
CUDA device gives a clear DeviceError instead of a silent fallback. SPRAYTAICHI_CPU_THREADS, when set,
caps Taichi's CPU threads (the placement evaluator's worker processes run with 1).
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os

import taichi as ti

from ..errors import DeviceError

ALLOWED_ARCHS = ("cpu", "cuda")
_state = {"arch": None}


def cuda_device_count() -> int:
    """Number of CUDA devices the driver reports (0 when there is no driver or device)."""
    try:
        driver = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return 0
    if driver.cuInit(0) != 0:
        return 0
    count = ctypes.c_int(0)
    if driver.cuDeviceGetCount(ctypes.byref(count)) != 0:
        return 0
    return int(count.value)


def requested_arch(arch: str | None = None) -> str:
    """The architecture name to use: argument, else SPRAYTAICHI_ARCH, else 'cpu' (validated)."""
    name = (arch or os.environ.get("SPRAYTAICHI_ARCH") or "cpu").strip().lower()
    if name not in ALLOWED_ARCHS:
        raise DeviceError(f"unknown compute arch {name!r}; allowed: {', '.join(ALLOWED_ARCHS)}")
    return name


def init(arch: str | None = None) -> str:
    """Initialise Taichi once per process (f64 default precision) and return the arch name in use.

    Calling again with the same arch (or no arch) is a no-op; a different arch re-initialises Taichi,
    which drops compiled kernels and existing Taichi ndarrays (objects holding them must be rebuilt).
    """
    name = requested_arch(arch) if (arch or _state["arch"] is None) else _state["arch"]
    if _state["arch"] == name:
        return name
    if name == "cuda" and cuda_device_count() == 0:
        raise DeviceError("arch 'cuda' was requested but no CUDA device is available on this machine; use --arch cpu")
    options = {}
    if os.environ.get("SPRAYTAICHI_CPU_THREADS"):  # worker processes that share the cores ask for one each
        options["cpu_max_num_threads"] = int(os.environ["SPRAYTAICHI_CPU_THREADS"])
    # SPRAYTAICHI_OFFLINE_CACHE=0 compiles every kernel afresh: the cache can hand back a kernel built with
    # an earlier value of a module-level constant it reads (for developers changing such constants)
    offline_cache = os.environ.get("SPRAYTAICHI_OFFLINE_CACHE", "1").strip() not in ("0", "false", "no")
    with contextlib.redirect_stdout(io.StringIO()):  # ti.init prints "[Taichi] Starting on arch=..." to stdout
        ti.init(arch=ti.cuda if name == "cuda" else ti.cpu, default_fp=ti.f64, default_ip=ti.i32,
                offline_cache=offline_cache, log_level=ti.WARN, **options)
    _state["arch"] = name
    return name


def current_arch() -> str | None:
    """The arch Taichi was initialised with, or None before the first init."""
    return _state["arch"]


def ensure_init() -> str:
    """Initialise with the default arch if nothing initialised Taichi yet."""
    return _state["arch"] or init()
