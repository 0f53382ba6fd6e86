"""``coopdrake robustness``: the Sec. V cases under drawn calibration,
model and sensor errors, run on the sweep engine.

Each trial draws, per axis and independently, from zero-mean normal
distributions with the standard deviations of the scenario's ``robustness``
block: each arm's grasp offset and rotation, base position and rotation and
sensor bias, and the object's mass error; every trial applies the same
sensor white noise and low-pass filter, with its own noise seed. The trials
of case c are seeded by (seed, c, trial), so a seed reproduces the study.

Outputs (beside the sweep's files): ``robustness.png``, box plots per case of
each arm's measured - desired f_z and t_x at rest and of the internal force
|f_int| (the scatter of the paper's Figs. 5-7), and ``robustness.md`` /
``robustness.json``, the medians and 5-95 % ranges of the same quantities.
Units: N and N·m.
"""

import dataclasses

import numpy as np

from coopdrake.diagrams.scenario import ArmErrorsConfig, ErrorsConfig
from coopdrake.experiments.cluster import check_case_count, check_engine_arguments
from coopdrake.experiments.figures import pyplot, write_figure
from coopdrake.experiments.flags import DEFAULT_MAX_CASES, ENGINE_FLAGS, add_flags
from coopdrake.experiments.interrupts import NEVER
from coopdrake.experiments.outputs import (
    atomic_write,
    check_writable,
    output_lock,
    write_json,
    write_text,
)
from coopdrake.experiments.pipeline import (
    load_base,
    plan,
    run_overrides,
    with_default_allocation,
)
from coopdrake.experiments.runner import DEFAULT_OUT
from coopdrake.experiments.settings import CaseScenario
from coopdrake.experiments.sweep import (
    Sweep,
    add_case,
    derived_seed,
    finish_without_plots,
    finished_records,
    report_sweep,
    run_sweep,
)


def draw_errors(scenario: CaseScenario, rng: np.random.Generator, seed: int):
    """One trial's ErrorsConfig drawn from ``scenario.robustness``."""
    sigma = scenario.robustness

    def normal(std: float, size: int = 3) -> list[float]:
        return rng.normal(0.0, std, size).tolist()

    noise = [sigma.sensor_noise_N] * 3 + [sigma.sensor_noise_Nm] * 3
    arms = [
        ArmErrorsConfig(
            grasp_position=normal(sigma.grasp_position_m),
            grasp_rotation=normal(sigma.grasp_rotation_rad),
            base_position=normal(sigma.base_position_m),
            base_rotation=normal(sigma.base_rotation_rad),
            sensor_bias=normal(sigma.sensor_bias_N) + normal(sigma.sensor_bias_Nm),
            sensor_noise=list(noise),
            sensor_cutoff_hz=sigma.sensor_cutoff_hz,
        )
        for _ in scenario.arms
    ]
    return ErrorsConfig(
        seed=seed, object_mass=float(rng.normal(0.0, sigma.object_mass)), arms=arms
    )


def robustness_sweep(
    base: CaseScenario, *, trials: int, seed: int, every=None,
    max_cases: int = DEFAULT_MAX_CASES,
) -> Sweep:  # fmt: skip
    """The Sec. V cases (hold-beam's three, whatever beta ``base`` sets),
    each resolved once with ``every`` applied, times ``trials`` error draws,
    as a sweep (refused, before any is drawn, past ``max_cases``)."""
    if trials < 1:
        raise ValueError(f"--trials must be >= 1, got {trials}")
    check_case_count(3 * trials, max_cases, f"robustness with --trials {trials}")
    if len(base.arms) != 2:
        raise ValueError(
            f"robustness runs the two-arm Sec. V cases; the scenario has"
            f" {len(base.arms)} arms"
        )
    base = with_default_allocation(base, "hold-beam")
    if hasattr(base.allocation, "beta"):
        unset = dataclasses.replace(base.allocation, beta=None, lam=[])
        base = dataclasses.replace(base, allocation=unset)
    sweep = Sweep("robustness", f"robustness: trials {trials}, seed {seed}", [], [])
    sweep.grid_paths = ["case"]
    known = {}
    for case_index, (name, scenario) in enumerate(plan(base, "hold-beam", every=every)):
        for trial in range(trials):
            trial_seed = derived_seed(seed, case_index, trial)
            rng = np.random.default_rng(trial_seed)
            drawn = dataclasses.replace(
                scenario, errors=draw_errors(base, rng, trial_seed)
            )
            values = {"case": name, "trial": trial}
            add_case(sweep, drawn, values, trial_seed, f"trial {trial}", known=known)
    return sweep


def spread(values) -> dict:
    """Median and 5-95 % range of ``values``."""
    values = np.asarray(values, dtype=float)
    low, median, high = np.percentile(values, [5.0, 50.0, 95.0])
    return {"median": float(median), "p5": float(low), "p95": float(high)}


def robustness_table(records: list[dict]) -> dict:
    """{case: {quantity: spread}} over the finished trials of each case."""
    quantities = {}
    for record in records:
        if not record["summary"]:
            continue
        case = quantities.setdefault(record["values"]["case"], {})
        for arm in record["summary"]["arms"]:
            for axis, label in ((2, "f_z error (N)"), (3, "t_x error (N·m)")):
                key = f"{arm['name']} {label}"
                error = arm["measured"][axis] - arm["desired"][axis]
                case.setdefault(key, []).append(error)
        internal = record["summary"]["internal_wrench"]["force_norm_N"]
        case.setdefault("|f_int| (N)", []).append(internal)
    return {
        case: {key: spread(values) for key, values in table.items()}
        for case, table in quantities.items()
    }


def format_table(table: dict) -> str:
    """Markdown: one row per case and quantity."""
    lines = [
        "| case | quantity | median | 5 % | 95 % |",
        "|---|---|---|---|---|",
    ]
    for case, rows in table.items():
        for key, row in rows.items():
            lines.append(
                f"| {case} | {key} | {row['median']:.3f} | {row['p5']:.3f} |"
                f" {row['p95']:.3f} |"
            )
    return "\n".join(lines)


def plot_robustness(records: list[dict], path) -> None:
    """Box plots per case: each arm's f_z and t_x errors, and |f_int|."""
    plt = pyplot()
    finished = [record for record in records if record["summary"]]
    cases = list(dict.fromkeys(record["values"]["case"] for record in finished))
    arms = [arm["name"] for arm in finished[0]["summary"]["arms"]]
    panels = [
        (f"{arm} {label}", arm, axis)
        for axis, label in ((2, "f_z error (N)"), (3, "t_x error (N·m)"))
        for arm in arms
    ] + [("|f_int| (N)", None, None)]
    figure, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 4.2))
    for ax, (title, arm, axis) in zip(axes, panels, strict=True):
        data = []
        for case in cases:
            values = []
            for record in finished:
                if record["values"]["case"] != case:
                    continue
                summary = record["summary"]
                if arm is None:
                    values.append(summary["internal_wrench"]["force_norm_N"])
                else:
                    (entry,) = [a for a in summary["arms"] if a["name"] == arm]
                    values.append(entry["measured"][axis] - entry["desired"][axis])
            data.append(values)
        ax.boxplot(data)
        ax.set_xticks(
            range(1, len(cases) + 1),
            [case.replace("_lam", "\nlam") for case in cases],
            fontsize=7,
        )
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    figure.suptitle(
        f"Sec. V cases under calibration, model and sensor errors"
        f" ({len(finished)} trials): measured - desired at rest"
    )
    write_figure(plt, figure, path, dpi=100)


def write_report(records: list[dict], out_dir, *, plots: bool = True) -> str:
    """robustness.png (with ``plots``), .md and .json; returns the markdown
    table."""
    table = robustness_table(records)
    text = format_table(table)
    write_json(out_dir / "robustness.json", table)
    write_text(out_dir / "robustness.md", text + "\n")
    if plots and any(record["summary"] for record in records):
        atomic_write(
            out_dir / "robustness.png",
            lambda p: plot_robustness(records, p),
        )
    return text


def add_robustness_arguments(commands, *, formatter_class):
    """The ``robustness`` subcommand; returns its parser."""
    robustness = commands.add_parser(
        "robustness",
        help="the Sec. V cases under drawn calibration, model and sensor errors",
        description="Runs the three Sec. V cases with K draws each from the"
        " scenario's robustness error distribution, on the sweep engine.",
        formatter_class=formatter_class,
    )
    add_flags(
        robustness, "scenario", "duration", "trials", "seed", *ENGINE_FLAGS,
        help={
            "scenario": "scenario YAML file; its robustness block sets the"
            " standard deviations (default: the Sec. V beam, 2 mm / 0.5 deg"
            " grasps, 1 mm / 0.2 deg bases, 2 %% mass, 0.3 N / 0.03 N·m bias,"
            " 0.2 N / 0.02 N·m noise, 50 Hz)",
            "duration": "simulated seconds per trial (default: the scenario's, 5 s)",
        },
        trials=8, seed=0, out=DEFAULT_OUT / "robustness",
    )  # fmt: skip
    return robustness


def run_robustness_command(arguments, stop=NEVER) -> int:
    """The robustness command: draw, run on the sweep engine, report."""
    security = check_engine_arguments(arguments)
    sweep = robustness_sweep(
        load_base(arguments.scenario),
        trials=arguments.trials,
        seed=arguments.seed,
        every=run_overrides(arguments),
        max_cases=arguments.max_cases,
    )
    check_writable(arguments.out)
    with output_lock(arguments.out, "robustness"):
        summary = run_sweep(
            sweep,
            arguments.out,
            workers=arguments.workers,
            scheduler=arguments.scheduler,
            security=security,
            resume=arguments.resume,
            finish=finish_without_plots if arguments.no_plots else None,
            stop=stop,
        )
        records = finished_records(sweep, arguments.out)
        print(write_report(records, arguments.out, plots=not arguments.no_plots))
    return report_sweep(summary, arguments.out)
