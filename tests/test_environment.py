"""The test process's numerical environment is the one the pins were
recorded in, with and without xdist (tests/conftest.py)."""

import ctypes
import glob
import os
import warnings
from pathlib import Path

import numpy as np
import pytest


def openblas_core_name() -> str | None:
    """The kernels numpy's bundled OpenBLAS runs (None: no bundled
    OpenBLAS found, e.g. a numpy built against the system's BLAS)."""
    libraries = glob.glob(
        str(Path(np.__file__).parent.parent / "numpy.libs" / "*openblas*")
    )
    for library in libraries:
        blas = ctypes.CDLL(library)
        for name in ("scipy_openblas_get_corename64_", "openblas_get_corename64_"):
            function = getattr(blas, name, None)
            if function is not None:
                function.restype = ctypes.c_char_p
                return function().decode()
    return None


def test_openblas_runs_the_kernels_that_conftest_asks_for():
    # Too late (numpy loaded first), OPENBLAS_CORETYPE is ignored and the
    # machine's own kernels run: on AVX-512, SkylakeX, and the pins move.
    wanted = os.environ.get("OPENBLAS_CORETYPE")
    if wanted is None:
        pytest.skip("no OPENBLAS_CORETYPE: not an x86-64 machine with AVX2")
    core = openblas_core_name()
    if core is None:
        pytest.skip("numpy has no bundled OpenBLAS here")
    assert core.lower() == wanted.lower()


def test_a_drake_deprecation_is_an_error():
    from pydrake.common.deprecation import DrakeDeprecationWarning

    with pytest.raises(DrakeDeprecationWarning):
        warnings.warn("old", DrakeDeprecationWarning, stacklevel=1)
