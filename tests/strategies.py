"""Hypothesis strategies for grasps and weights (shared by the tests)."""

import numpy as np
from hypothesis import strategies as st


@st.composite
def grasps(draw, min_count: int = 2, max_count: int = 8):
    """Grasp points p_OGs_O (N, 3) in m with a spread of at least 0.1 m."""
    count = draw(st.integers(min_count, max_count))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1.0, 1.0, size=(count, 3))
    points[1] = points[0] + rng.uniform(0.1, 1.0) * _unit(rng)
    return points


@st.composite
def shares(draw, count: int, *, allow_zero: bool = False):
    """A weight vector of length count, sum 1; entries > 0 unless allow_zero."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.05, 1.0, size=count)
    if allow_zero and count > 1:
        weights[rng.integers(count)] = 0.0
    return weights / weights.sum()


@st.composite
def wrenches(draw):
    """An object wrench (f; t), N and N·m."""
    seed = draw(st.integers(0, 2**32 - 1))
    return np.random.default_rng(seed).normal(scale=10.0, size=6)


def _unit(rng) -> np.ndarray:
    direction = rng.normal(size=3)
    return direction / np.linalg.norm(direction)
