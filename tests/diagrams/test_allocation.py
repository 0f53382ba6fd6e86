"""The allocation seam: every strategy in the loop, the paper's two under
their tags and under the keys of earlier files, and your own."""

import json
import os
import subprocess

import numpy as np
import pytest

from coopdrake.diagrams.scenario import load_scenario
from coopdrake.experiments.runner import simulate_case
from coopdrake.systems.moore_penrose_allocator import moore_penrose_matrix
from tests.commands import COOPDRAKE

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

from coopdrake.systems.moore_penrose_allocator import moore_penrose_matrix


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


def run_hold(tmp_path, block: str):
    (tmp_path / "my_allocation.py").write_text(FACTORY)
    scenario = tmp_path / "custom.yaml"
    scenario.write_text(f"duration: 0.3\nallocation: {block}\n")
    environment = {**os.environ, "PYTHONPATH": str(tmp_path)}
    return subprocess.run(
        [COOPDRAKE, "hold", "--scenario", scenario, "--no-html", "--out",
         tmp_path / "out"],
        capture_output=True, text=True, env=environment,
    )  # fmt: skip


def test_your_own_strategy_runs_in_hold(tmp_path):
    result = run_hold(
        tmp_path, "!Custom {factory: 'my_allocation:make', parameters: {length_m: 0.4}}"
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
    ],
)
def test_a_strategy_that_cannot_run_exits_2_in_one_line(tmp_path, block, message):
    result = run_hold(tmp_path, block)
    assert result.returncode == 2
    (line,) = [line for line in result.stderr.splitlines() if "error" in line]
    assert message in line
    assert not (tmp_path / "out/summary.json").exists()


def test_an_allocation_block_and_the_keys_of_earlier_files_exclude_each_other():
    with pytest.raises(ValueError, match="set either an allocation block or the"):
        load_scenario(data="beta: [0.5, 0.5]\nallocation: !MoorePenrose {}\n")
