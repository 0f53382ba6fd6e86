"""The robustness study's draws and table, value by value (no simulation)."""

import dataclasses

import numpy as np
import pytest

from coopdrake.experiments.robustness import (
    draw_errors,
    format_table,
    robustness_sweep,
    robustness_table,
    spread,
)
from coopdrake.experiments.settings import (
    CaseScenario,
    RobustnessConfig,
    load_case_scenario,
)


def many_draws(sigma: RobustnessConfig, count: int = 400):
    scenario = dataclasses.replace(CaseScenario(), robustness=sigma)
    rng = np.random.default_rng(3)
    return [draw_errors(scenario, rng, seed) for seed in range(count)]


def test_each_error_is_drawn_with_its_own_sigma():
    sigma = RobustnessConfig(
        grasp_position_m=1e-3,
        grasp_rotation_rad=2e-3,
        base_position_m=3e-3,
        base_rotation_rad=4e-3,
        object_mass=0.05,
        sensor_bias_N=0.5,
        sensor_bias_Nm=0.005,
    )
    draws = many_draws(sigma)
    arms = [arm for errors in draws for arm in errors.arms]

    def std(values) -> float:
        return float(np.std(np.asarray(values)))

    # 400 x 2 arms x 3 axes: each sigma to within 10 %.
    for name, expected in (
        ("grasp_position", 1e-3),
        ("grasp_rotation", 2e-3),
        ("base_position", 3e-3),
        ("base_rotation", 4e-3),
    ):
        assert std([getattr(arm, name) for arm in arms]) == pytest.approx(
            expected, rel=0.1
        ), name
    assert std([arm.sensor_bias[:3] for arm in arms]) == pytest.approx(0.5, rel=0.1)
    assert std([arm.sensor_bias[3:] for arm in arms]) == pytest.approx(0.005, rel=0.1)
    masses = [errors.object_mass for errors in draws]
    assert std(masses) == pytest.approx(0.05, rel=0.1) and len(set(masses)) == 400
    # Applied as they are, not drawn.
    assert all(arm.sensor_noise == [0.2] * 3 + [0.02] * 3 for arm in arms)
    assert all(arm.sensor_cutoff_hz == 50.0 for arm in arms)


def test_the_spread_is_the_median_and_the_5_95_percentiles():
    values = np.arange(1.0, 101.0)  # 1 ... 100
    assert spread(values) == {"median": 50.5, "p5": 5.95, "p95": 95.05}
    assert spread(values[::-1]) == spread(values)


def record(case: str, f_z_error: float, internal: float) -> dict:
    arm = {"name": "arm1", "desired": [0, 0, 10.0, 1.0, 0, 0]}
    arm["measured"] = [0, 0, 10.0 + f_z_error, 1.25, 0, 0]
    return {
        "values": {"case": case},
        "summary": {"arms": [arm], "internal_wrench": {"force_norm_N": internal}},
    }


def test_the_table_reports_each_case_s_median_and_range_in_that_order():
    records = [record("a", error, 2 * error) for error in np.linspace(-1, 3, 21)]
    records.append({"values": {"case": "a"}, "summary": None})  # raised: skipped
    table = robustness_table(records)
    row = table["a"]["arm1 f_z error (N)"]
    assert row == pytest.approx({"median": 1.0, "p5": -0.8, "p95": 2.8})
    assert table["a"]["arm1 t_x error (N·m)"]["median"] == pytest.approx(0.25)
    assert table["a"]["|f_int| (N)"]["p95"] == pytest.approx(5.6)
    line = next(
        line for line in format_table(table).splitlines() if "f_z error" in line
    )
    assert line == "| a | arm1 f_z error (N) | 1.000 | -0.800 | 2.800 |"


def test_the_sec_v_cases_are_planned_once_whatever_beta_the_base_sets():
    # The base's own beta (and its strategy's K) do not choose the cases;
    # each of the three is resolved once, the trials only draw errors.
    base = load_case_scenario(
        data="allocation: !DynamicNullSpace {beta: [0.6, 0.4], K: 40.0}\n"
    )
    sweep = robustness_sweep(base, trials=2, seed=5, every={"duration": 0.7})
    assert [case.values["case"] for case in sweep.cases] == [
        name for name in ("beta_0.5-0.5_lam_0.5-0.5", "beta_0.7-0.3_lam_0.7-0.3",
                          "beta_0.7-0.3_lam_1-0") for _ in range(2)
    ]  # fmt: skip
    scenarios = [load_case_scenario(data=c.scenario_yaml) for c in sweep.cases]
    assert {s.allocation.K for s in scenarios} == {40.0} and scenarios[
        0
    ].duration == 0.7
    assert scenarios[2].allocation.lam == [0.7, 0.3]
    assert scenarios[4].allocation.lam == [1.0, 0.0]
    assert scenarios[0].errors != scenarios[1].errors  # two draws per case
