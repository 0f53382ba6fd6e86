"""The checks of a scenario that need no model: every field named by its
dotted path (arms by their names) and the rule it breaks, in one line.

``Scenario.validate`` runs them; ``resolve.resolve_scenario`` then checks
the scenario against its models. Bounds that keep a run finite (plant steps,
log samples) say which setting lifts them.
"""

import math

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from coopdrake.diagrams.scenario import (
    ArmConfig,
    CarryConfig,
    ContactConfig,
    Custom,
    DynamicNullSpace,
    ErrorsConfig,
    ImpedanceConfig,
    JointTorqueLimits,
    LimitQP,
    MoorePenrose,
    Scenario,
    ScriptedLimits,
    arm_path,
)
from coopdrake.systems.contact_forces import HOLD_FORCE_METHODS, MOVING_FORCE_MODES
from coopdrake.systems.wrench_convention import WRENCH_AXES


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _positive_finite(value, name: str, unit: str = "s") -> None:
    _require(
        isinstance(value, int | float) and math.isfinite(value) and value > 0.0,
        f"{name} must be finite and > 0{' ' + unit if unit else ''}, got {value}",
    )


def validate_scenario(scenario: Scenario) -> None:
    """Checks what can be checked without the models.

    Raises:
        ValueError: naming the field and the rule, e.g. "duration must be
            finite and > 0 s, got inf".
    """
    _positive_finite(scenario.duration, "duration")
    _positive_finite(scenario.time_step, "time_step")
    _require(
        scenario.duration >= scenario.time_step,
        f"duration ({scenario.duration:g} s) must be at least one time_step"
        f" ({scenario.time_step:g} s): the plant never steps otherwise",
    )
    _positive_finite(scenario.log_period, "log_period")
    _validate_control_period(scenario)
    _validate_run_size(scenario)
    _validate_plant_config(scenario)
    _validate_simulator_config(scenario.simulator_config)
    count = len(scenario.arms)
    _require(count >= 2, f"arms: a cooperative grasp needs >= 2 arms, got {count}")
    names = [arm.name for arm in scenario.arms]
    _require(len(set(names)) == count, f"arms: names must be distinct, got {names}")
    _require(
        scenario.contact is None or scenario.allocation is None,
        "allocation: point contacts (contact:) take their forces from the friction"
        " cones, not from an allocation strategy; leave allocation out",
    )
    _validate_allocation(scenario.allocation, count)
    if scenario.object_mass is not None:
        _positive_finite(scenario.object_mass, "object_mass", "kg")
    _validate_pose(scenario.X_WO, "X_WO")
    for arm in scenario.arms:
        _validate_arm(arm, arm_path(arm.name))
    _validate_impedance(scenario.impedance)
    if scenario.carry is not None:
        _validate_carry(scenario.carry)
    _validate_errors(scenario.errors, names)
    if scenario.contact is not None:
        _validate_contact(scenario.contact)


def _validate_control_period(scenario: Scenario) -> None:
    period, step = scenario.control_period, scenario.time_step
    if period == 0.0:  # the plant's step
        return
    _positive_finite(period, "control_period")
    steps = period / step
    _require(
        steps >= 1.0 - 1e-9 and abs(steps - round(steps)) <= 1e-9 * steps,
        f"control_period ({period:g} s) must be a whole number of time_steps"
        f" ({step:g} s), got {steps:.6g}",
    )


#: Plant steps (duration / time_step) and log samples (duration /
#: log_period) of one run above these are refused: 1e8 steps is 28 h of a
#: 1 ms plant (half a day of wall time or more), 1e6 samples of ~100
#: signals about 1 GB of log.
MAX_PLANT_STEPS = 10**8
MAX_LOG_SAMPLES = 10**6


def _validate_run_size(scenario: Scenario) -> None:
    steps = scenario.duration / scenario.time_step
    _require(
        steps <= MAX_PLANT_STEPS,
        f"duration: {scenario.duration:g} s is {steps:.3g} plant steps of"
        f" time_step {scenario.time_step:g} s, over the bound of"
        f" {MAX_PLANT_STEPS:.0e}: shorten duration (--duration) or raise time_step",
    )
    samples = scenario.duration / scenario.log_period
    _require(
        samples <= MAX_LOG_SAMPLES,
        f"duration: {scenario.duration:g} s is {samples:.3g} log samples of"
        f" log_period {scenario.log_period:g} s, over the bound of"
        f" {MAX_LOG_SAMPLES:.0e}: shorten duration or raise log_period"
        " (--log-period)",
    )


def _validate_pose(transform, name: str) -> None:
    """A fixed, finite pose whose rotation is a rotation (an ``!AngleAxis``
    with a zero axis is not)."""
    _require(
        transform.IsDeterministic(),
        f"{name}: must be a fixed pose, not a distribution",
    )
    try:
        X = transform.GetDeterministicValue().GetAsMatrix4()
    except (RuntimeError, ValueError):
        X = np.full((4, 4), np.nan)
    R = X[:3, :3]
    _require(
        bool(np.isfinite(X).all()),
        f"{name}: translation and rotation must be finite",
    )
    _require(
        np.abs(R.T @ R - np.eye(3)).max() < 1e-9 and np.linalg.det(R) > 0.0,
        f"{name}.rotation: not a rotation (an !AngleAxis needs a nonzero axis)",
    )


def _validate_impedance(impedance: ImpedanceConfig) -> None:
    for name in ("stiffness", "damping"):
        _finite_vector(
            getattr(impedance, name), 6, f"impedance.{name}", non_negative=True
        )
    for name in ("nullspace_stiffness", "nullspace_damping"):
        value = getattr(impedance, name)
        _require(
            math.isfinite(value) and value >= 0.0,
            f"impedance.{name} must be finite and >= 0, got {value}",
        )


def _validate_carry(carry: CarryConfig) -> None:
    _finite_vector(carry.displacement, 3, "carry.displacement")
    _require(
        math.isfinite(carry.start) and carry.start >= 0.0,
        f"carry.start must be finite and >= 0 s, got {carry.start}",
    )
    _positive_finite(carry.duration, "carry.duration")


#: The values of MultibodyPlantConfig's choices ("" : the stack's choice).
CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")
CONTACT_MODELS = ("", "point", "hydroelastic", "hydroelastic_with_fallback")


def _validate_plant_config(scenario: Scenario) -> None:
    config = scenario.plant_config
    _require(
        config.time_step in (0.0, scenario.time_step),
        f"plant_config.time_step ({config.time_step:g} s) must be left out or equal"
        f" time_step ({scenario.time_step:g} s): the plant steps at the top-level"
        " time_step",
    )
    _require(
        config.discrete_contact_approximation in CONTACT_APPROXIMATIONS,
        "plant_config.discrete_contact_approximation must be one of"
        f" {', '.join(repr(c) for c in CONTACT_APPROXIMATIONS)}",
    )
    _require(
        scenario.contact is not None
        or config.discrete_contact_approximation != "tamsi",
        "plant_config.discrete_contact_approximation: welded grasps are SAP weld"
        " constraints; tamsi has none (use sap, similar or lagged)",
    )
    _require(
        config.contact_model in CONTACT_MODELS,
        f"plant_config.contact_model must be one of"
        f" {', '.join(repr(c) for c in CONTACT_MODELS)}",
    )
    _positive_finite(
        config.penetration_allowance, "plant_config.penetration_allowance", "m"
    )
    _positive_finite(
        config.stiction_tolerance, "plant_config.stiction_tolerance", "m/s"
    )


def _weights(values, count: int, name: str) -> None:
    given = len(values or [])
    _require(
        given in (0, count),
        f"{name} must have one entry per arm ({count}) or none, got {given}",
    )


def _validate_allocation(allocation, count: int) -> None:
    """The checks of each strategy's own fields (shares are checked as load
    shares when the scenario is resolved)."""
    if hasattr(allocation, "beta"):
        _weights(allocation.beta, count, "allocation.beta")
        _weights(allocation.lam, count, "allocation.lam")
    if hasattr(allocation, "limits"):
        validate_limits(allocation.limits, count, "allocation.limits")
    if isinstance(allocation, DynamicNullSpace):
        _positive_finite(allocation.K, "allocation.K", "N/s")
        _require(
            math.isfinite(allocation.epsilon) and 0.0 < allocation.epsilon < 1.0,
            f"allocation.epsilon must lie in (0, 1), got {allocation.epsilon}",
        )
    if isinstance(allocation, LimitQP) and allocation.max_rate:
        rate = allocation.max_rate
        _require(
            len(rate) in (6, 6 * count),
            f"allocation.max_rate must have 6 entries (every arm) or {6 * count},"
            f" got {len(rate)}",
        )
        _require(
            all(math.isfinite(value) and value > 0.0 for value in rate),
            f"allocation.max_rate must be finite and > 0 (N/s, N·m/s), got {rate}",
        )
    if isinstance(allocation, MoorePenrose):
        _positive_finite(allocation.length_m, "allocation.length_m", "m")
    if isinstance(allocation, Custom):
        module, _, function = allocation.factory.rpartition(":")
        _require(
            bool(module) and bool(function),
            "allocation.factory must be module:function",
        )
        _check_plain_numbers(allocation.parameters, "allocation.parameters")


def _check_plain_numbers(value, where: str) -> None:
    """Plain data (a mapping of names to numbers, lists and mappings of
    those) whose every number is finite."""
    if isinstance(value, dict):
        for key, item in value.items():
            _check_plain_numbers(item, f"{where}.{key}")
    elif isinstance(value, list | tuple):
        for index, item in enumerate(value):
            _check_plain_numbers(item, f"{where}[{index}]")
    else:
        number = isinstance(value, int | float) and not isinstance(value, bool)
        _require(
            number and math.isfinite(value),
            f"{where} must be a finite number, got {value!r}",
        )


def validate_limits(limits_config, count: int, where: str) -> None:
    """Checks scripted limits (their size, values and changes); raises
    ValueError naming ``where`` (the field's dotted path)."""
    if isinstance(limits_config, JointTorqueLimits):
        margin = limits_config.margin
        _require(
            math.isfinite(margin) and 0.0 <= margin < 1.0,
            f"{where}.margin must be in [0, 1) (a fraction of each effort limit),"
            f" got {margin}",
        )
    if not isinstance(limits_config, ScriptedLimits):
        return
    limits = limits_config.initial_limits
    _require(
        len(limits) == 6 * count,
        f"{where}.initial_limits must have {6 * count} entries (6 per arm, (f; t)),"
        f" got {len(limits)}",
    )
    _require(
        all(math.isfinite(value) and value > 0.0 for value in limits),
        f"{where}.initial_limits must be finite and > 0 (N, N·m), got {limits}",
    )
    for index, change in enumerate(limits_config.limit_changes):
        name = f"{where}.limit_changes[{index}]"
        _require(
            1 <= change.arm <= count and change.axis in WRENCH_AXES,
            f"{name}: arm must be 1..{count} and axis one of"
            f" {', '.join(WRENCH_AXES)}, got arm {change.arm}, axis {change.axis}",
        )
        _require(
            math.isfinite(change.start) and change.start >= 0.0,
            f"{name}.start must be finite and >= 0 s, got {change.start}",
        )
        _require(
            math.isfinite(change.duration) and change.duration >= 0.0,
            f"{name}.duration must be finite and >= 0 s, got {change.duration}",
        )
        _positive_finite(change.value, f"{name}.value", "N or N·m")


def _validate_arm(arm: ArmConfig, where: str) -> None:
    for name in ("base_frame", "tool_frame", "wrench_sensor_joint", "grasp_frame"):
        _require(bool(getattr(arm, name)), f"{where}.{name} must name a frame or joint")
    _validate_pose(arm.X_WA, f"{where}.X_WA")
    _require(
        arm.payload_kg is None
        or (math.isfinite(arm.payload_kg) and arm.payload_kg > 0),
        f"{where}.payload_kg must be finite and > 0 kg, got {arm.payload_kg}",
    )
    _validate_pose(arm.X_FT, f"{where}.X_FT")
    _require(
        all(math.isfinite(value) for value in arm.q_nominal),
        f"{where}.q_nominal must be finite (rad), got {arm.q_nominal}",
    )
    _require(
        all(math.isfinite(v) and v > 0.0 for v in arm.effort_limits),
        f"{where}.effort_limits must be finite and > 0 N·m, got {arm.effort_limits}",
    )
    _require(
        not arm.effort_limits or arm.add_actuators,
        f"{where}.effort_limits are for add_actuators: true",
    )


def _validate_simulator_config(config: SimulatorConfig) -> None:
    schemes = GetIntegrationSchemes()
    _require(
        config.integration_scheme in schemes,
        f"simulator_config.integration_scheme must be one of {', '.join(schemes)}",
    )
    _positive_finite(config.max_step_size, "simulator_config.max_step_size")
    _positive_finite(config.accuracy, "simulator_config.accuracy", "")
    _require(
        config.start_time == 0.0,
        f"simulator_config.start_time must be 0 (every run starts at t = 0), got"
        f" {config.start_time}",
    )
    _require(
        math.isfinite(config.target_realtime_rate) and config.target_realtime_rate >= 0,
        "simulator_config.target_realtime_rate must be finite and >= 0, got"
        f" {config.target_realtime_rate}",
    )


def _finite_vector(values, size: int, name: str, *, non_negative=False) -> None:
    _require(
        len(values) == size and all(math.isfinite(v) for v in values),
        f"{name} must have {size} finite entries, got {list(values)}",
    )
    if non_negative:
        _require(min(values) >= 0.0, f"{name} must be >= 0, got {list(values)}")


def _validate_errors(errors: ErrorsConfig, names: list[str]) -> None:
    count = len(names)
    _require(
        math.isfinite(errors.object_mass) and errors.object_mass > -1.0,
        f"errors.object_mass is a fraction > -1, got {errors.object_mass}",
    )
    _finite_vector(errors.object_com, 3, "errors.object_com")
    _require(
        len(errors.arms) in (0, count),
        f"errors.arms must have one entry per arm ({count}) or none, got"
        f" {len(errors.arms)}",
    )
    for name, arm in zip(names, errors.arms, strict=False):
        where = f"errors.{arm_path(name)}"
        for name in ("grasp_position", "grasp_rotation", "base_position"):
            _finite_vector(getattr(arm, name), 3, f"{where}.{name}")
        _finite_vector(arm.base_rotation, 3, f"{where}.base_rotation")
        _finite_vector(arm.sensor_bias, 6, f"{where}.sensor_bias")
        _finite_vector(arm.sensor_noise, 6, f"{where}.sensor_noise", non_negative=True)
        _require(
            math.isfinite(arm.sensor_cutoff_hz) and arm.sensor_cutoff_hz >= 0.0,
            f"{where}.sensor_cutoff_hz must be finite and >= 0 Hz, got"
            f" {arm.sensor_cutoff_hz}",
        )
        _require(
            math.isfinite(arm.joint_damping) and arm.joint_damping >= -1.0,
            f"{where}.joint_damping must be finite and >= -1 (a fraction of the"
            f" model's damping), got {arm.joint_damping}",
        )


def _validate_contact(contact: ContactConfig) -> None:
    for name in ("mu", "fingertip_radius", "handover_s", "slip_limit_m"):
        _positive_finite(getattr(contact, name), f"contact.{name}", "")
    if contact.allocator_mu is not None:
        _positive_finite(contact.allocator_mu, "contact.allocator_mu", "")
    _require(
        contact.method in HOLD_FORCE_METHODS,
        f"contact.method must be one of {', '.join(HOLD_FORCE_METHODS)}",
    )
    _require(
        contact.moving_forces in MOVING_FORCE_MODES,
        f"contact.moving_forces must be one of {', '.join(MOVING_FORCE_MODES)},"
        f" got {contact.moving_forces!r}",
    )
    _require(
        not contact.reorient or contact.moving_forces == "paper_shares",
        "contact.reorient needs contact.moving_forces paper_shares (the minimum-"
        "norm forces apply every resultant they can in any orientation)",
    )
    _require(
        math.isfinite(contact.hold_margin) and contact.hold_margin >= 0.0,
        f"contact.hold_margin must be finite and >= 0, got {contact.hold_margin}",
    )
    _positive_finite(
        contact.normal_force_tolerance, "contact.normal_force_tolerance", ""
    )
