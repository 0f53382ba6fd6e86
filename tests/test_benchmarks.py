"""Smoke test of the benchmarks: quick mode runs and its results agree.

Timings are never asserted here (that is the benchmark's own report).
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from benchmarks import instructions
from benchmarks.run import (
    SIZES,
    baseline_law_simulator,
    format_table,
    largest_change,
    median_round,
    paired_step_walls,
    pid_hold_simulator,
    run,
    sec_v_case,
)


@pytest.fixture(scope="module")
def results():
    return run(quick=True, smoke=True)


def test_every_method_agrees_on_every_size(results):
    assert [row["N"] for row in results["static_allocation"]] == list(SIZES)
    for row in results["static_allocation"]:
        assert row["max_abs_diff"] <= 1e-6
    assert results["batched"]["max_abs_diff"] <= 1e-12
    assert results["batched"]["wrenches"] == 10_000


def test_the_report_has_the_issue_s_shape(results):
    for key in ("machine", "static_allocation", "batched", "system_step", "full_stack"):
        assert key in results
    stack = results["full_stack"]
    assert np.isclose(
        stack["wall_ratio"], stack["wall_seconds"] / stack["baseline_wall_seconds"]
    )
    assert len(stack["wall_ratio_rounds"]) == 3
    assert stack["wall_ratio"] == sorted(stack["wall_ratio_rounds"])[1]
    assert len(results["targets"]) == 15
    ik = results["grasp_ik"]
    assert set(ik) == {"restarted_s", "perturbed_max_s", "unreachable_s"}
    assert all(seconds > 0.0 for seconds in ik.values())  # timing: benchmarks/
    compute = results["control_compute"]
    for name in ("static", "dynamic", "squeeze"):
        assert set(compute[name]) >= {"mean_us", "p99_us", "max_us"}
        assert compute[name]["max_us"] >= compute[name]["p99_us"]
    assert "CartesianImpedanceController" in compute["static"]["systems_us"]
    assert "DynamicAllocator" in compute["dynamic"]["systems_us"]
    assert "wall_ratio_dynamic" in results["full_stack"]
    assert results["full_stack"]["wall_ratio_paired"] == compute["static"]["wall_ratio"]
    budget = results["control_budget"]
    assert set(budget["controller_in_loop_us"]) == {"arm1", "arm2"}
    assert min(budget["controller_in_loop_us"].values()) > 0
    assert {"controller_warm_us", "ports_only_us", "logging_us"} <= set(budget)
    assert budget["wall_ratio_floor"] == pytest.approx(
        (compute["baseline_step_us"] + budget["ports_only_us"])
        / compute["baseline_step_us"]
    )
    assert results["squeeze"]["real_time_factor"] > 0
    roundoff = results["roundoff_sensitivity"]
    assert 0.0 < roundoff["max_summary_change"] < 1e-3
    assert roundoff["where"].startswith(("/checks", "/arms", "/internal", "/object"))
    assert results["sweep"]["same_results"]
    # A warm build skips the per-file parse a cold one pays (the cache).
    assert 0 < results["case_build"]["warm_ms"] < results["case_build"]["cold_ms"]
    study = results["study"]
    assert study["cases"] == 2  # quick: the ideal runs only
    assert min(study["one_worker_sim_per_wall"], study["two_workers_sim_per_wall"]) > 0
    cycle = results["lcm_cycle"]
    assert cycle["cycles"] == round(cycle["sim_seconds"] / 1e-3)  # one per step
    assert 0 < cycle["mean_ms"] <= cycle["p99_ms"] <= cycle["max_ms"]
    assert cycle["robots_step_ms"] > 0
    assert "| target | value | met |" in format_table(results)


def test_the_socp_never_costs_more_than_the_paper(results):
    for row in results["hold_force"].values():
        assert row["socp_cost"] <= row["paper_cost"] + 1e-6


def ramp_simulator():
    builder = DiagramBuilder()
    integrator = builder.AddSystem(Integrator(1))
    source = builder.AddSystem(ConstantVectorSource([1.0]))
    builder.Connect(source.get_output_port(), integrator.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    return simulator


def test_paired_steps_advance_both_simulators_one_step_at_a_time():
    first, second = ramp_simulator(), ramp_simulator()
    second.AdvanceTo(0.5)  # each continues from its own time
    walls, other = paired_step_walls(first, second, 0.01, step=1e-3)
    assert walls.shape == other.shape == (10,)
    assert (walls > 0).all() and (other > 0).all()
    assert first.get_context().get_time() == pytest.approx(0.01, abs=1e-12)
    assert second.get_context().get_time() == pytest.approx(0.51, abs=1e-12)


def test_the_baseline_law_stack_moves_the_plant_as_the_cpp_baseline():
    # Its ports-only cost is a fair floor only if the plant does the same work.
    hold = sec_v_case(duration=0.3)
    stack, baseline = baseline_law_simulator(hold), pid_hold_simulator(hold)
    for simulator in (stack, baseline):
        simulator.AdvanceTo(0.3)
    stack_plant = stack.get_system().GetSubsystemByName("plant")
    baseline_plant = baseline.get_system().GetSubsystemByName("plant")
    x_stack = stack_plant.GetPositionsAndVelocities(
        stack_plant.GetMyContextFromRoot(stack.get_context())
    )
    x_baseline = baseline_plant.GetPositionsAndVelocities(
        baseline_plant.GetMyContextFromRoot(baseline.get_context())
    )
    # The baseline itself drifts ~1e-6 from its start in this time.
    assert np.abs(x_baseline - x_stack).max() <= 1e-9


def test_largest_change_finds_the_number_that_moved_most_and_skips_timings():
    first = {"a": 1.0, "b": [2.0, 3.0], "wall_seconds": 1.0, "name": "x"}
    second = {"a": 1.5, "b": [2.0, 5.0], "wall_seconds": 9.0, "name": "x"}
    assert largest_change(first, second) == (2.0, "/b[1]")


def test_the_whole_run_ratio_is_that_of_the_median_round():
    # Ratios 4, 2 and 6: the median round is the first one listed, and has
    # neither the median wall nor the median baseline wall.
    assert median_round([(1.0, 0.25), (2.0, 1.0), (12.0, 2.0)]) == (1.0, 0.25)
    assert median_round([(4.0, 2.0)]) == (4.0, 2.0)


SUMMARY = """==16742== Cachegrind, a cache and branch-prediction profiler
==16742== I   refs:      4,870,373,559
==16742== I1  misses:       18,741,203
==16742== LLi misses:          596,338
==16742== D   refs:      2,180,956,543  (1,383,632,836 rd   + 797,323,707 wr)
==16742== D1  misses:       29,948,667  (   24,697,523 rd   +   5,251,144 wr)
"""


def test_cachegrind_summaries_are_read_exactly():
    assert instructions.parse_summary(SUMMARY) == {
        "instructions": 4_870_373_559,
        "i1_misses": 18_741_203,
        "d1_misses": 29_948_667,
    }
    with pytest.raises(ValueError, match="no 'D1  misses' line"):
        instructions.parse_summary(SUMMARY.replace("D1  misses", "D1 hits"))


def test_counts_per_step_are_net_of_the_run_with_no_steps(monkeypatch):
    runs = {0: (1000, 10, 20), 300: (4000, 70, 50)}
    keys = list(instructions.COUNTERS.values())
    monkeypatch.setattr(
        instructions,
        "cachegrind_totals",
        lambda case, steps: dict(zip(keys, runs[steps], strict=True)),
    )
    assert instructions.per_step("static", 300) == {
        "instructions": 10.0,
        "i1_misses": 0.2,
        "d1_misses": 0.1,
    }


@pytest.mark.parametrize("case", instructions.CASES)
def test_each_counted_case_warms_up_then_advances_its_steps(case):
    reached = instructions.run_steps(case, 3)
    assert reached == pytest.approx(instructions.WARM_UP_SECONDS + 3e-3, abs=1e-12)


def test_counting_refuses_bad_cases_and_a_missing_valgrind(monkeypatch, capsys):
    assert instructions.main(["static", "sideways"]) == 2
    assert "['sideways']" in capsys.readouterr().err
    monkeypatch.setattr(instructions.shutil, "which", lambda name: None)
    assert instructions.main(["static"]) == 2
    assert "valgrind is not on the PATH" in capsys.readouterr().err
