import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopdrake.systems.static_allocation import StaticAllocator, allocate_wrench
from tests.strategies import grasps, shares, wrenches


@given(st.data())
def test_static_allocator_equals_the_function(data):
    p_OGs_O = data.draw(grasps(max_count=5))
    count = len(p_OGs_O)
    beta = data.draw(shares(count))
    lam = data.draw(st.one_of(st.none(), shares(count, allow_zero=True)))
    F_O = data.draw(wrenches())
    dut = StaticAllocator(p_OGs_O, beta, lam)
    context = dut.CreateDefaultContext()
    dut.get_input_port_object_wrench().FixValue(context, F_O)
    h = dut.get_output_port_grasp_wrenches().Eval(context)
    assert h.shape == (6 * count,)
    np.testing.assert_array_equal(
        dut.get_output_port_reference_wrenches().Eval(context), h
    )
    np.testing.assert_allclose(h, allocate_wrench(F_O, p_OGs_O, beta, lam), atol=1e-12)


def test_static_allocator_ports_are_named_and_direct_feedthrough():
    dut = StaticAllocator([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]], [0.7, 0.3], [1.0, 0.0])
    assert dut.get_input_port_object_wrench().get_name() == "object_wrench"
    assert dut.get_output_port_grasp_wrenches().get_name() == "grasp_wrenches"
    assert dut.get_output_port_grasp_wrenches().size() == 12
    assert dut.HasDirectFeedthrough(0, 0)


def test_static_allocator_rejects_bad_parameters():
    with pytest.raises(ValueError, match="beta must sum to 1"):
        StaticAllocator([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]], [0.7, 0.7])
