"""Shared fixtures: short simulated runs, computed once per session."""

from __future__ import annotations

import os

# Dense LAPACK with several threads on a small shared machine is far slower than one thread.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import shapeflow as sf  # noqa: E402


@pytest.fixture(autouse=True)
def _raise_on_float_errors():
    with np.errstate(all="raise", under="ignore"):
        yield


@pytest.fixture(scope="session")
def u_shape_run():
    """alpha = 50 from the paper's initial condition to t = 0.8 (steady U-shape), N = 100."""
    return sf.simulate(sf.Params.preset("u-shape"), t_end=0.8, n_out=40)


@pytest.fixture(scope="session")
def hairpin_run():
    """delta = 10 to t = 0.6 (rotating hairpin), N = 100."""
    return sf.simulate(sf.Params.preset("hairpin"), t_end=0.6, n_out=60)
