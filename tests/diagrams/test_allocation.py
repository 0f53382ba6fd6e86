"""The allocation seam: every strategy in the loop, the paper's two under
their tags and under the keys of earlier files, and your own."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams.cooperative_plant import build_cooperative_plant
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import load_scenario
from coopdrake.experiments.commands import capacity_drop_scenario
from coopdrake.experiments.runner import simulate_case
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.minimum_effort_allocator import MinimumEffortAllocator, effort
from coopdrake.systems.moore_penrose_allocator import moore_penrose_matrix
from coopdrake.systems.static_allocation import allocate_wrench, zero_offset_weights
from tests.commands import coopdrake

ROOT = Path(__file__).resolve().parents[2]
F_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])


def hold(text: str, duration: float = 0.6):
    scenario = load_scenario(data=f"duration: {duration}\n{text}")
    return simulate_case(scenario, name="hold")


@pytest.mark.parametrize(
    "block", ["!MoorePenrose {length_m: 0.4}", "!MinimumEffort {}"]
)
def test_every_strategy_meets_the_object_wrench_in_the_loop(block):
    stack, result = hold(f"allocation: {block}\n")
    summary = result.summary
    assert summary["passed"], summary["checks"]
    assert summary["checks"]["grasp_residual"]["value"] <= 1e-9
    assert summary["allocation"] == block.split()[0][1:]
    if block.startswith("!MoorePenrose"):
        expected = moore_penrose_matrix(stack.believed.p_OGs_O, 0.4) @ F_O
        np.testing.assert_allclose(result.log["arm_wrenches"][-1], expected, atol=1e-9)


def test_the_paper_s_strategies_under_tags_equal_the_keys_of_earlier_files():
    for tagged, legacy in (
        ("allocation: !WeightedInverse {beta: [0.7, 0.3], lam: [1.0, 0.0]}\n",
         "beta: [0.7, 0.3]\nlam: [1.0, 0.0]\n"),
        ("allocation: !DynamicNullSpace {K: 150.0, limits: configuration}\n",
         "dynamic_allocation: {K: 150.0, limits: configuration}\n"),
    ):  # fmt: skip
        _, first = hold(tagged, 0.3)
        _, second = hold(legacy, 0.3)
        for key in ("arms", "checks", "internal_wrench"):
            assert first.summary[key] == second.summary[key], key


FACTORY = """
import numpy as np
from pydrake.systems.framework import LeafSystem

from coopdrake.systems.minimum_effort_allocator import MinimumEffortAllocator, effort
from coopdrake.systems.moore_penrose_allocator import moore_penrose_matrix
from coopdrake.systems.static_allocation import allocate_wrench, zero_offset_weights


class EqualShares(LeafSystem):
    def __init__(self, p_OGs_O, length_m, outputs):
        super().__init__()
        self.A = moore_penrose_matrix(p_OGs_O, length_m)
        self.DeclareVectorInputPort("object_wrench", 6)
        self.DeclareVectorOutputPort("grasp_wrenches", outputs, self.calc)

    def calc(self, context, output):
        output.set_value(self.A @ self.get_input_port(0).Eval(context))


def make(p_OGs_O, length_m=1.0):
    return EqualShares(p_OGs_O, length_m, 6 * len(p_OGs_O))


def wrong_size(p_OGs_O):
    return EqualShares(p_OGs_O, 1.0, 5)


def not_a_system(p_OGs_O):
    return 42
"""


def run_hold(tmp_path, monkeypatch, block: str):
    """``coopdrake hold`` with ``block``, my_allocation.py on the path (as
    PYTHONPATH would put it) and imported afresh."""
    (tmp_path / "my_allocation.py").write_text(FACTORY)
    scenario = tmp_path / "custom.yaml"
    scenario.write_text(f"duration: 0.3\nallocation: {block}\n")
    monkeypatch.syspath_prepend(tmp_path)
    monkeypatch.delitem(sys.modules, "my_allocation", raising=False)
    return coopdrake(
        "hold", "--scenario", scenario, "--no-html", "--no-plots", "--out",
        tmp_path / "out",
    )  # fmt: skip


def test_your_own_strategy_runs_in_hold(tmp_path, monkeypatch):
    result = run_hold(
        tmp_path,
        monkeypatch,
        "!Custom {factory: 'my_allocation:make', parameters: {length_m: 0.4}}",
    )
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "out/summary.json").read_text())["cases"]
    assert case["allocation"] == "Custom" and case["passed"]


@pytest.mark.parametrize(
    "block, message",
    [
        ("!Custom {factory: 'no_such_module:make'}", "does not import"),
        ("!Custom {factory: 'my_allocation:nothing'}", "does not import"),
        ("!Custom {factory: 'my_allocation:not_a_system'}", "returned int, not a"),
        (
            "!Custom {factory: 'my_allocation:wrong_size'}",
            "'grasp_wrenches' of size 12",
        ),
        ("!Custom {factory: 'my_allocation:make', parameters: {speed: 1}}", "failed"),
        ("!Custom {factory: 'my_allocation'}", "must be module:function"),
        ("!MoorePenrose {length_m: 0.0}", "allocation.length_m must be finite and > 0"),
        ("!NoSuchStrategy {}", "allocation: unknown tag !NoSuchStrategy"),
        ("!LimitQP {max_rate: [1, 1]}", "allocation.max_rate must have 6 entries"),
        ("!LimitQP {max_rate: [-1, 1, 1, 1, 1, 1]}", "max_rate must be finite and > 0"),
        (
            "!LimitQP {max_rate: [.inf, 1, 1, 1, 1, 1]}",
            "max_rate must be finite and > 0",
        ),
    ],
)
def test_a_strategy_that_cannot_run_exits_2_in_one_line(
    tmp_path, monkeypatch, block, message
):
    result = run_hold(tmp_path, monkeypatch, block)
    assert result.returncode == 2
    (line,) = [line for line in result.stderr.splitlines() if "error" in line]
    assert message in line
    assert not (tmp_path / "out/summary.json").exists()


def test_an_allocation_block_and_the_keys_of_earlier_files_exclude_each_other():
    with pytest.raises(ValueError, match="set either an allocation block or the"):
        load_scenario(data="beta: [0.5, 0.5]\nallocation: !MoorePenrose {}\n")


def drop(block: str, duration: float = 1.6, log_period: float = 0.01):
    """The capacity drop (arm 2's f_z limit 40 -> 12 N at 1 s) run by
    ``block``; (summary, log)."""
    base = load_scenario(
        data=f"duration: {duration}\nlog_period: {log_period}\nallocation: {block}\n"
    )
    _, result = simulate_case(capacity_drop_scenario(base), name="drop")
    return result.summary, result.log


@pytest.mark.parametrize("block", ["!WeightedInverse {}", "!MoorePenrose {}"])
def test_strategies_that_ignore_limits_exceed_the_dropped_one(block):
    summary, _ = drop(block)
    check = summary["checks"]["allocated_limit_ratio"]
    assert check["value"] == pytest.approx(16.702 / 12.0, abs=1e-3)  # >= 1.3
    assert check["limit"] == 1.0 and not check["passed"] and not summary["passed"]


def test_the_limit_qp_holds_the_limit_from_one_step_after_the_drop():
    summary, log = drop("!LimitQP {}", log_period=0.001)
    assert summary["checks"]["allocated_limit_ratio"]["passed"]
    # The first sample with the lower limit, and from one step after it.
    dropped = log["time"][np.argmax(log["wrench_limits"][:, 8] < 40.0)]
    after = log["time"] >= dropped + 1e-3 - 1e-9
    ratios = np.abs(log["arm_wrenches"][after]) / log["wrench_limits"][after]
    assert ratios.max() <= 1.0 + 1e-6
    G = grasp_matrix([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    residual = log["arm_wrenches"] @ G.T - log["desired_object_wrench"]
    assert np.abs(residual).max() <= 1e-9
    assert summary["qp_infeasible_s"] == 0.0  # without a rate limit: one step


def test_with_a_rate_limit_the_move_takes_its_time_and_says_so():
    summary, log = drop("!LimitQP {max_rate: [20, 20, 20, 20, 20, 20]}", 1.5, 0.001)
    rates = np.abs(np.diff(log["arm_wrenches"], axis=0)) / 1e-3
    assert rates.max() <= 20.0 * (1 + 1e-6)
    f_z = log["arm_wrenches"][:, 8]
    reached = log["time"][np.argmax((log["time"] > 1.0) & (f_z <= 12.0 * (1 + 1e-6)))]
    assert reached - 1.0 <= (16.702 - 12.0) / 20.0 + 2e-3
    infeasible = log["time"][log["allocator.infeasible"][:, 0] > 0]
    assert infeasible.min() >= 1.0 and infeasible.max() < reached
    assert summary["qp_infeasible_s"] == pytest.approx(reached - 1.0, abs=3e-3)


@pytest.mark.parametrize("scenario_file", ["sec_v_beam.yaml", "plate_three_arms.yaml"])
def test_minimum_effort_spends_the_least_effort_at_rest(scenario_file):
    scenario = load_scenario(ROOT / "examples/scenarios" / scenario_file)
    cooperative = build_cooperative_plant(DiagramBuilder(), resolve_scenario(scenario))
    arms = cooperative.arms
    dut = MinimumEffortAllocator(
        cooperative.p_OGs_O,
        [(arm.controller_plant, arm.controller_tool_frame) for arm in arms],
        [X_OG.rotation().matrix() for X_OG in cooperative.X_OGs],
    )
    context = dut.CreateDefaultContext()
    states = np.concatenate([np.r_[arm.q0, np.zeros(arm.num_joints)] for arm in arms])
    dut.get_input_port_arm_states().FixValue(context, states)
    h_o = np.r_[-cooperative.object_mass * cooperative.gravity_W, np.zeros(3)]
    dut.get_input_port_object_wrench().FixValue(context, h_o)
    terms = list(zip(*dut.arm_terms(context), strict=True))
    least = effort(*terms, dut.get_output_port_grasp_wrenches().Eval(context))
    p = cooperative.p_OGs_O
    others = {
        "WeightedInverse": allocate_wrench(h_o, p, zero_offset_weights(p)),
        "MoorePenrose": moore_penrose_matrix(p, 1.0) @ h_o,
        "MoorePenrose 0.1 m": moore_penrose_matrix(p, 0.1) @ h_o,
    }
    for name, h in others.items():
        assert least <= effort(*terms, h) * (1 + 1e-6), name
