"""The pinned CPU code paths (pipeline.base.cpu): set before numpy or torch in every pipeline process and
the workers it starts, and never over a value the user set."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pipeline.base.cpu import PINS, _has_avx2, _numpy_avx512, pin

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
AVX2 = pytest.mark.skipif(not _has_avx2(), reason="the pins apply on x86-64 CPUs with AVX2 and FMA only")


def test_pin_sets_what_is_unset_and_keeps_what_the_user_set():
    env = {"ATEN_CPU_CAPABILITY": "default"}
    added = pin(env, capable=True)
    assert env["ATEN_CPU_CAPABILITY"] == "default" and "ATEN_CPU_CAPABILITY" not in added
    expected = {k: v or _numpy_avx512() for k, v in PINS.items() if k != "ATEN_CPU_CAPABILITY"}
    assert {k: env[k] for k in expected} == expected == added
    assert env["NPY_DISABLE_CPU_FEATURES"].split()[0] in ("X86_V4", "AVX512F")  # the installed numpy's own names
    assert pin({"HGD_PIN_CPU": "0"}, capable=True) == {}  # turned off
    assert pin({}, capable=False) == {}  # a CPU without AVX2: those kernels would not run


def test_cpuinfo_without_avx2_is_not_capable(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor : 0\nflags : fpu sse sse2 avx\n")
    assert not _has_avx2(str(info))
    info.write_text("processor : 0\nflags : fpu sse sse2 avx avx2 fma\n")
    assert _has_avx2(str(info)) == (os.uname().machine in ("x86_64", "amd64"))


PROBE = """
import multiprocessing as mp, os, sys
import pipeline  # noqa: F401 -- every stage's first import
import torch

def capability(_):
    import torch
    return torch.backends.cpu.get_cpu_capability(), os.environ.get("OPENBLAS_CORETYPE")

if __name__ == "__main__":
    print(torch.backends.cpu.get_cpu_capability(), os.environ.get("OPENBLAS_CORETYPE"))
    with mp.get_context("spawn").Pool(1) as pool:  # a fresh interpreter, as loky's and Ray's workers are
        print(*pool.map(capability, [0])[0])
"""


@AVX2
@pytest.mark.parametrize("user, expected", [(None, "AVX2"), ("default", "DEFAULT")])
def test_a_stage_process_and_a_worker_it_spawns_run_the_pinned_code_path(tmp_path, user, expected):
    # on a CPU without AVX-512 torch picks AVX2 anyway: there OPENBLAS_CORETYPE, which nothing else sets, is what
    # shows that the pins ran, in the process and in the spawned worker; a user's value is kept (DEFAULT)
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    env = {k: v for k, v in os.environ.items() if k not in PINS}
    if user is not None:
        env["ATEN_CPU_CAPABILITY"] = user
    env["PYTHONPATH"] = ROOT
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == [expected, "Haswell", expected, "Haswell"], out.stderr
