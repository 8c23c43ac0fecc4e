"""Pinned CPU code paths, so that the same config and seed give the same bytes on every x86-64 machine
with AVX2, not only on one like the machine that made them.

torch, the BLAS libraries and numpy pick their kernels by the CPU they find (AVX2, AVX-512, ...), and
each kernel rounds differently: a fit on an AVX-512 machine differs in the last bits from the same fit
on an AVX2 one, and a robot-gated method's rollouts, which branch on those bits, then diverge. Every
process of the pipeline (a stage, a worker it forks or spawns, a sweep job, a study unit, the tests)
imports the `pipeline` package first, whose __init__ calls `pin()` before numpy or torch is imported:
it selects the code paths every x86-64 machine with AVX2 and FMA has (PINS), leaving any variable the
user set as it is. HGD_PIN_CPU=0 turns it off (benchmarks/bench_pins.py measures the cost); on a CPU
without AVX2 and FMA, or another architecture, nothing is pinned (those kernels would not run there).
"""

from __future__ import annotations

import os
import platform
from collections.abc import MutableMapping

__all__ = ["PINS", "pin"]

#: variable -> value: the AVX2 code path of each library (set only where the user has not set it)
PINS = {
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's own kernels (torch.backends.cpu.get_cpu_capability() reads it back)
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility: its AVX2 code path (torch's matmuls)
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN's JIT kernels (torch's mkldnn ops)
    "OPENBLAS_CORETYPE": "Haswell",  # OpenBLAS under numpy and scipy: its AVX2 kernels (DYNAMIC_ARCH builds)
    # numpy's dispatched SIMD loops: none beyond AVX2 (the names numpy dispatches: _numpy_avx512, by its version)
    "NPY_DISABLE_CPU_FEATURES": "",
}


def _numpy_avx512() -> str:
    """numpy's names of its dispatched AVX-512 targets, from the installed version's metadata (numpy is not
    imported): X86_V4 AVX512_ICL AVX512_SPR from numpy 2.4 on, the AVX512 feature names before (a name a
    numpy does not dispatch makes it warn at import)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        major, minor = (int(p) for p in version("numpy").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return "X86_V4 AVX512_ICL AVX512_SPR"
    if (major, minor) >= (2, 4):
        return "X86_V4 AVX512_ICL AVX512_SPR"
    return "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"


def _has_avx2(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this is an x86-64 CPU with AVX2 and FMA (from /proc/cpuinfo's flags; False where unreadable)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open(cpuinfo, encoding="ascii", errors="replace") as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return False
    return "avx2" in flags and "fma" in flags


def pin(environ: MutableMapping[str, str] = os.environ, *, capable: bool | None = None) -> dict[str, str]:
    """Set each of PINS in ``environ`` that is unset; returns what it set ({} when HGD_PIN_CPU is 0, or
    ``capable`` -- by default: this CPU has AVX2 and FMA -- is False)."""
    if environ.get("HGD_PIN_CPU", "1").strip() == "0" or not (_has_avx2() if capable is None else capable):
        return {}
    added = {k: v or _numpy_avx512() for k, v in PINS.items() if k not in environ}
    environ.update(added)
    return added
