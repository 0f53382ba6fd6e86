"""Shared test settings: hypothesis runs are repeatable and never timed, and
numpy's BLAS rounds the same on every x86-64 machine.

OpenBLAS picks its kernels by CPU, so the last bits of numpy's results
depend on the machine: on an AVX-512 CPU its SkylakeX kernels moved the
pinned summaries (tests/data/pinned_summaries.json) by up to 1e-7 relative.
The pins were recorded with its Haswell kernels, which every x86-64 CPU with
AVX2 runs. Set here, before numpy is imported (OpenBLAS reads it once, as
it loads), with and without xdist, so that xdist's workers and every
subprocess inherit it. Nothing in pyproject.toml may import numpy before
this file: its Drake deprecation filter is added here for that reason.
"""

import os
import platform

from hypothesis import settings


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            return any(line.startswith("flags") and " avx2" in line for line in cpuinfo)
    except OSError:
        return False


if platform.machine() == "x86_64" and _has_avx2():
    os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")


def pytest_configure(config):
    # A Drake deprecation fails loudly: the code must keep working on newer
    # Drake. (Resolving the category imports pydrake, so after the above.)
    config.addinivalue_line(
        "filterwarnings", "error::pydrake.common.deprecation.DrakeDeprecationWarning"
    )


settings.register_profile("coopdrake", deadline=None, derandomize=True, max_examples=60)
settings.load_profile("coopdrake")
