"""Smoke test of the benchmarks: quick mode runs and its results agree.

Timings are never asserted here (that is the benchmark's own report).
"""

import numpy as np
import pytest

from benchmarks.run import SIZES, format_table, run


@pytest.fixture(scope="module")
def results():
    return run(quick=True)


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
    assert len(results["targets"]) == 12
    compute = results["control_compute"]
    for name in ("static", "dynamic", "squeeze"):
        assert set(compute[name]) >= {"mean_us", "p99_us", "max_us"}
        assert compute[name]["max_us"] >= compute[name]["p99_us"]
    assert "CartesianImpedanceController" in compute["static"]["systems_us"]
    assert "DynamicAllocator" in compute["dynamic"]["systems_us"]
    assert "wall_ratio_dynamic" in results["full_stack"]
    assert results["squeeze"]["real_time_factor"] > 0
    assert results["sweep"]["same_results"]
    assert "| target | value | met |" in format_table(results)


def test_the_socp_never_costs_more_than_the_paper(results):
    for row in results["hold_force"].values():
        assert row["socp_cost"] <= row["paper_cost"] + 1e-6
