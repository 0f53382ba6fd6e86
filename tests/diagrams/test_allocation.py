"""The allocation seam: every strategy on one port contract and in the
loop, the paper's two under their tags and under the keys of earlier files,
and your own."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from coopdrake.diagrams.allocation import strategy_system
from coopdrake.diagrams.cooperative_plant import (
    build_cooperative_plant,
    make_controller_arms,
    parse_object_model,
)
from coopdrake.diagrams.errors import believed_model
from coopdrake.diagrams.graphviz import export_graph
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import load_scenario
from coopdrake.experiments.pipeline import plan
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import load_case_scenario
from coopdrake.systems.dynamic_allocator import DynamicAllocator
from coopdrake.systems.grasp import grasp_matrix, grasp_null_space
from coopdrake.systems.minimum_effort_allocator import MinimumEffortAllocator, effort
from coopdrake.systems.moore_penrose_allocator import moore_penrose_matrix
from coopdrake.systems.payload_limits import scripted_wrench_limits
from coopdrake.systems.static_allocation import allocate_wrench, zero_offset_weights
from tests.commands import COOPDRAKE, coopdrake
from tests.oracles import effort_by_inverse_dynamics

ROOT = Path(__file__).resolve().parents[2]
F_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])


def hold(text: str, duration: float = 0.6):
    base = load_case_scenario(data=f"duration: {duration}\n{text}")
    ((_, scenario),) = plan(base, "hold")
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


def reads_limits(p_OGs_O, length_m=1.0):
    # EqualShares that also declares a wrench_limits input, and ignores it.
    system = EqualShares(p_OGs_O, length_m, 6 * len(p_OGs_O))
    system.DeclareVectorInputPort("wrench_limits", 6 * len(p_OGs_O))
    return system


def wrong_size(p_OGs_O):
    return EqualShares(p_OGs_O, 1.0, 5)


def not_a_system(p_OGs_O):
    return 42


def exits(p_OGs_O):
    sys.exit(0)
"""
#: Modules that fail as they are imported.
FAILING_MODULES = {
    "raises_at_import": "raise RuntimeError('no licence server')\n",
    "exits_at_import": "import sys\nsys.exit(0)\n",
}


def run_hold(tmp_path, monkeypatch, block: str):
    """``coopdrake hold`` with ``block``, my_allocation.py on the path (as
    PYTHONPATH would put it) and imported afresh."""
    (tmp_path / "my_allocation.py").write_text("import sys\n" + FACTORY)
    for name, text in FAILING_MODULES.items():
        (tmp_path / f"{name}.py").write_text(text)
        monkeypatch.delitem(sys.modules, name, raising=False)
    scenario = tmp_path / "custom.yaml"
    scenario.write_text(f"duration: 0.6\nallocation: {block}\n")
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
        ("!Custom {factory: 'my_allocation:nothing'}", "has no nothing()"),
        (
            "!Custom {factory: 'raises_at_import:make'}",
            "raises_at_import:make does not import: RuntimeError: no licence server",
        ),
        (
            "!Custom {factory: 'exits_at_import:make'}",
            "exits_at_import:make does not import: it called sys.exit(0)",
        ),
        (
            "!Custom {factory: 'my_allocation:exits'}",
            "my_allocation:exits failed: it called sys.exit(0)",
        ),
        ("!Custom {factory: 'my_allocation:not_a_system'}", "returned int, not a"),
        (
            "!Custom {factory: 'my_allocation:wrong_size'}",
            "'grasp_wrenches' of size 12",
        ),
        (
            "!Custom {factory: 'my_allocation:make', parameters: {speed: 1}}",
            "allocation.parameters do not fit make(p_OGs_O, length_m=1.0): got an"
            " unexpected keyword argument 'speed'",
        ),
        (
            "!Custom {factory: 'my_allocation:wrong_size', parameters: {k: [1]}}",
            "do not fit wrong_size(p_OGs_O): got an unexpected keyword argument 'k'",
        ),
        (
            "!Custom {factory: 'my_allocation:make', parameters: {length_m: [1]}}",
            "my_allocation:make failed: TypeError",
        ),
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
    base = load_case_scenario(
        data=f"duration: {duration}\nlog_period: {log_period}\nallocation: {block}\n"
    )
    ((_, scenario),) = plan(base, "capacity-drop")
    _, result = simulate_case(scenario, name="drop")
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
    # Graded by Drake's inverse dynamics of each arm, not the allocator's
    # own Jacobians and gravity terms.
    arms_alone = [(arm.controller_plant, arm.controller_tool_frame) for arm in arms]
    R_OTs = [X_OG.rotation() for X_OG in cooperative.X_OGs]
    qs = [arm.q0 for arm in arms]

    def oracle(h):
        return effort_by_inverse_dynamics(arms_alone, qs, R_OTs, h)

    h_least = dut.get_output_port_grasp_wrenches().Eval(context)
    least = oracle(h_least)
    terms = list(zip(*dut.arm_terms(context), strict=True))
    assert effort(*terms, h_least) == pytest.approx(least, rel=1e-9)
    p = cooperative.p_OGs_O
    others = {
        "WeightedInverse": allocate_wrench(h_o, p, zero_offset_weights(p)),
        "MoorePenrose": moore_penrose_matrix(p, 1.0) @ h_o,
        "MoorePenrose 0.1 m": moore_penrose_matrix(p, 0.1) @ h_o,
    }
    for name, h in others.items():
        assert least <= oracle(h) * (1 + 1e-6), name
    # And no step along G's null space lowers it (a minimum, not a bound).
    Z = grasp_null_space(grasp_matrix(p))
    for column in range(0, Z.shape[1], 3):
        for step in (1e-3, -1e-3):
            assert least <= oracle(h_least + step * Z[:, column]) + 1e-12


BEAM_P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
EPSILON = 0.05

#: Every strategy, its blocks resolved as the pipeline would (beta filled).
STRATEGY_BLOCKS = (
    "!WeightedInverse {beta: [0.7, 0.3], lam: [1.0, 0.0]}",
    "!DynamicNullSpace {beta: [0.6, 0.4]}",
    "!MoorePenrose {length_m: 0.3}",
    "!LimitQP {beta: [0.5, 0.5]}",
    "!MinimumEffort {}",
    "!Custom {factory: 'my_allocation:make'}",
)


@pytest.mark.parametrize("block", STRATEGY_BLOCKS)
def test_every_strategy_is_a_leaf_system_on_one_port_contract(
    tmp_path, monkeypatch, block
):
    (tmp_path / "my_allocation.py").write_text("import sys\n" + FACTORY)
    for name, text in FAILING_MODULES.items():
        (tmp_path / f"{name}.py").write_text(text)
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.syspath_prepend(tmp_path)
    monkeypatch.delitem(sys.modules, "my_allocation", raising=False)
    scenario = resolve_scenario(load_scenario(data=f"allocation: {block}\n"))
    arms = make_controller_arms(scenario)
    believed = believed_model(scenario, arms, parse_object_model(scenario))
    system = strategy_system(scenario.allocation, believed, 1e-3)
    assert isinstance(system, LeafSystem)
    assert system.GetInputPort("object_wrench").size() == 6
    assert system.GetOutputPort("grasp_wrenches").size() == 12
    # Every name on the system is the contract's (no old port names left).
    contract = {"object_wrench", "wrench_limits", "arm_states", "feedforward_torques"}
    inputs = {
        system.get_input_port(i).get_name() for i in range(system.num_input_ports())
    }
    assert inputs <= contract
    assert not {"desired_object_wrench", "static_arm_wrenches"} & inputs


def test_the_strategy_s_graph_exports_as_dot_and_svg(tmp_path, monkeypatch):
    allocator = DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], 100.0, EPSILON)
    allocator.set_name("allocator")
    written = export_graph(allocator, tmp_path / "allocator")
    dot = written["dot"].read_text()
    assert "object_wrench" in dot and "grasp_wrenches" in dot
    assert written["svg"].read_text().lstrip().startswith(("<?xml", "<svg"))
    # Without Graphviz the .dot is still written, with a note.
    monkeypatch.setenv("PATH", str(tmp_path))
    fallback = export_graph(allocator, tmp_path / "no_graphviz")
    assert fallback["svg"] is None and fallback["dot"].exists()
    assert "dot -Tsvg" in fallback["note"]


def test_the_dynamic_allocator_moves_the_load_to_arm_1_on_a_capacity_drop():
    """Sec. V beam, arm 2's f_z limit 40 -> 12 N at t = 1 s (errata item 5b)."""
    initial = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
    initial[8] = 40.0
    builder = DiagramBuilder()
    allocator = builder.AddSystem(
        DynamicAllocator(BEAM_P_OGS_O, [0.5, 0.5], 100.0, EPSILON)
    )
    wrench = builder.AddSystem(ConstantVectorSource(F_O))
    limits = builder.AddSystem(scripted_wrench_limits(initial, [(1.0, 0.0, 8, 12.0)]))
    builder.Connect(wrench.get_output_port(), allocator.get_input_port_object_wrench())
    builder.Connect(limits.get_output_port(), allocator.get_input_port_wrench_limits())
    arm_log = LogVectorOutput(allocator.get_output_port_grasp_wrenches(), builder, 1e-3)
    limit_log = LogVectorOutput(limits.get_output_port(), builder, 1e-3)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(3.0)
    context = simulator.get_context()
    times = arm_log.FindLog(context).sample_times()
    h_tilde = arm_log.FindLog(context).data()
    hbar = limit_log.FindLog(context).data()
    final = h_tilde[:, -1].reshape(2, 6)
    assert final[1, 2] == pytest.approx(7.40, abs=0.005)
    assert final[0, 2] == pytest.approx(26.01, abs=0.005)
    np.testing.assert_allclose(final[:, 3], 3.72, atol=0.005)
    settled = times >= 1.5
    assert np.all(np.abs(h_tilde[:, settled]) <= (1 + EPSILON) * hbar[:, settled])
    residual = grasp_matrix(BEAM_P_OGS_O) @ h_tilde - F_O[:, None]
    assert np.abs(residual).max() < 1e-9


READER = """
import numpy as np
from pydrake.systems.framework import LeafSystem

from coopdrake.systems.static_allocation import allocate_wrench


class Reader(LeafSystem):
    \"\"\"The weighted inverse, with every optional input of the contract;
    it keeps what it was fed in ``seen``.\"\"\"

    def __init__(self, p_OGs_O, states, torques):
        super().__init__()
        self.p_OGs_O, self.seen = p_OGs_O, {}
        self.DeclareVectorInputPort("object_wrench", 6)
        self.DeclareVectorInputPort("arm_states", int(states))
        self.DeclareVectorInputPort("feedforward_torques", int(torques))
        self.DeclareVectorOutputPort(
            "grasp_wrenches", 6 * len(p_OGs_O), self.calc,
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )

    def calc(self, context, output):
        for name in ("arm_states", "feedforward_torques"):
            self.seen[name] = self.GetInputPort(name).Eval(context).copy()
        F_O = self.GetInputPort("object_wrench").Eval(context)
        output.set_value(allocate_wrench(F_O, self.p_OGs_O, [0.5, 0.5]))


def make(p_OGs_O, states=28, torques=14):
    return Reader(p_OGs_O, states, torques)
"""


def test_the_seam_feeds_a_strategy_each_arm_s_state_and_feedforward_in_arm_order(
    tmp_path, monkeypatch
):
    # The default arms differ (arm7 and arm7_light, other postures), so a
    # repeated or swapped arm index changes what the strategy is fed.
    (tmp_path / "my_reader.py").write_text(READER)
    monkeypatch.syspath_prepend(tmp_path)
    monkeypatch.delitem(sys.modules, "my_reader", raising=False)
    base = load_case_scenario(
        data="duration: 0.05\nlog_period: 0.001\n"
        "allocation: !Custom {factory: 'my_reader:make'}\n"
    )
    ((_, scenario),) = plan(base, "hold")
    from coopdrake.experiments.case_kinds import build_welded_case

    stack = build_welded_case(scenario)
    simulator = Simulator(stack.diagram, stack.create_context())
    simulator.AdvanceTo(0.03)
    context = simulator.get_context()
    seen = stack.allocator.seen
    states, feedforwards = [], []
    for index, controller in enumerate(stack.control.controllers):
        own = controller.GetMyContextFromRoot(context)
        states.append(controller.get_input_port_arm_state().Eval(own))
        feedforwards.append(controller.get_output_port_feedforward_torques().Eval(own))
        plant_state = stack.cooperative.get_output_port_arm_state(index).Eval(
            stack.cooperative.plant.GetMyContextFromRoot(context)
        )
        np.testing.assert_array_equal(states[-1], plant_state)
    np.testing.assert_array_equal(seen["arm_states"], np.concatenate(states))
    np.testing.assert_array_equal(
        seen["feedforward_torques"], np.concatenate(feedforwards)
    )
    assert np.abs(feedforwards[0] - feedforwards[1]).max() > 0.1  # the arms differ


@pytest.mark.parametrize(
    "factory", ["my_allocation:reads_limits", "my_allocation:make"]
)
def test_a_custom_strategy_is_fed_and_checked_against_the_scripted_drop(
    tmp_path, monkeypatch, factory
):
    # Fed the configuration limits (f_z about 71 N) instead, the strategy's
    # equal 16.702 N split read 0.234 of its limit and passed; its checks
    # said one thing and summary.json's monitored limits another.
    (tmp_path / "my_allocation.py").write_text("import sys\n" + FACTORY)
    monkeypatch.syspath_prepend(tmp_path)
    monkeypatch.delitem(sys.modules, "my_allocation", raising=False)
    summary, log = drop(f"!Custom {{factory: '{factory}'}}")
    check = summary["checks"]["allocated_limit_ratio"]
    assert check["value"] == pytest.approx(16.702 / 12.0, abs=1e-3)
    assert not check["passed"] and not summary["passed"]
    np.testing.assert_allclose(log["wrench_limits"][-1, [2, 8]], [50.0, 12.0])
    assert "!ScriptedLimits" in summary["scenario"]


def test_a_factory_from_a_file_resolves_beside_the_scenario(tmp_path, monkeypatch):
    (tmp_path / "lab").mkdir()
    (tmp_path / "lab/strategies.py").write_text("import sys\n" + FACTORY)
    scenario = tmp_path / "custom.yaml"
    scenario.write_text(
        "duration: 0.6\nallocation: !Custom {factory: 'lab/strategies.py:make',"
        " parameters: {length_m: 0.4}}\n"
    )
    monkeypatch.chdir(tmp_path.parent)  # not where the file is
    out = tmp_path / "out"
    result = coopdrake("hold", "--scenario", scenario, "--no-html", "--no-plots",
                       "--out", out)  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((out / "summary.json").read_text())["cases"]
    assert f"factory: {tmp_path}/lab/strategies.py:make" in case["scenario"]
    scenario.write_text(
        "duration: 0.3\nallocation: !Custom {factory: 'lab/missing.py:make'}\n"
    )
    result = coopdrake("hold", "--scenario", scenario, "--no-html", "--no-plots",
                       "--out", out)  # fmt: skip
    assert result.returncode == 2
    assert (
        f"missing.py:make does not import: FileNotFoundError: no file {tmp_path}"
        in (result.stderr)
    )


def test_the_proportional_split_example_runs_without_pythonpath(tmp_path):
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    scenario = ROOT / "examples/scenarios/beam_proportional_split.yaml"
    result = subprocess.run(
        [COOPDRAKE, "hold", "--scenario", scenario, "--duration", "0.6",
         "--no-html", "--no-plots", "--out", tmp_path],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "summary.json").read_text())["cases"]
    F_O = [0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0]
    h = allocate_wrench(F_O, [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]], [0.8, 0.2])
    for arm, expected in zip(case["arms"], h.reshape(2, 6), strict=True):
        np.testing.assert_allclose(arm["desired"], expected, atol=1e-9)
    assert case["passed"] and case["checks"]["allocated_limit_ratio"]["passed"]
