import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.moore_penrose_allocator import (
    MoorePenroseAllocator,
    moore_penrose_matrix,
)
from tests.strategies import grasps, wrenches


@given(grasps(), wrenches(), st.floats(0.05, 5.0))
def test_the_least_norm_wrenches_in_the_scaled_metric(p_OGs_O, h_o, length_m):
    A = moore_penrose_matrix(p_OGs_O, length_m)
    G = grasp_matrix(p_OGs_O)
    h = A @ h_o
    np.testing.assert_allclose(G @ h, h_o, atol=1e-9 * max(1.0, np.abs(h_o).max()))
    # Independently: least squares of the scaled problem, unscaled back.
    scale = np.tile(np.r_[np.ones(3), np.full(3, 1.0 / length_m)], len(p_OGs_O))
    scaled_G = np.diag(np.r_[np.ones(3), np.full(3, 1.0 / length_m)]) @ G / scale
    target = np.r_[h_o[:3], h_o[3:] / length_m]
    y = np.linalg.lstsq(scaled_G, target, rcond=None)[0]
    np.testing.assert_allclose(h, y / scale, atol=1e-8 * max(1.0, np.abs(h).max()))


def test_two_grasps_share_a_weight_equally_and_length_matters_for_torques():
    p_OGs_O = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]
    h = moore_penrose_matrix(p_OGs_O, 1.0) @ [0, 0, 33.4, 0, 0, 0]
    np.testing.assert_allclose(h, [0, 0, 16.7, 0, 0, 0] * 2, atol=1e-12)
    torque = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0]
    short = moore_penrose_matrix(p_OGs_O, 0.01) @ torque
    long = moore_penrose_matrix(p_OGs_O, 100.0) @ torque
    # Short L makes torques expensive: carried as opposing forces instead.
    assert np.abs(short[3::6]).max() < 1e-3 and np.abs(long[2::6]).max() < 1e-3


@pytest.mark.parametrize("length_m", [0.0, -1.0, float("inf"), float("nan")])
def test_a_bad_length_is_named(length_m):
    with pytest.raises(ValueError, match="length_m must be finite and > 0 m"):
        moore_penrose_matrix([[0, -0.4, 0], [0, 0.4, 0]], length_m)


def test_the_system_outputs_the_least_norm_wrenches():
    p_OGs_O = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0], [0.5, 0.0, 0.1]]
    dut = MoorePenroseAllocator(p_OGs_O, 0.5)
    context = dut.CreateDefaultContext()
    h_o = np.array([1.0, -2.0, 30.0, 0.5, 0.2, -0.1])
    dut.get_input_port_object_wrench().FixValue(context, h_o)
    h = dut.get_output_port_grasp_wrenches().Eval(context)
    np.testing.assert_array_equal(h, moore_penrose_matrix(p_OGs_O, 0.5) @ h_o)
