"""Scenario configuration of the cooperative set-up, loadable from YAML.

The defaults are the Sec. V experiment of the IROS'15 paper: two 7-DoF arms
rigidly holding the 1 m, 3.405 kg beam at (0, -+0.4, 0) m from its center of
mass, static allocation only. ``examples/scenarios/sec_v_beam.yaml`` holds the
same values. Load with ``load_scenario(filename=...)``, which uses
``pydrake.common.yaml.yaml_load_typed`` (unknown keys and wrong types are
errors).

Units: m, rad, s, N, N·m; poses are ``pydrake.common.schema.Transform``
(``translation: [x, y, z]``, ``rotation: !Rpy {deg: [r, p, y]}``).
"""

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from coopdrake.diagrams.config_yaml import (
    compose,
    load_typed,
    mapping_get,
    mapping_pop,
    override_node,
)
from coopdrake.models import model_url
from coopdrake.systems.contact_forces import HOLD_FORCE_METHODS
from coopdrake.systems.wrench_convention import WRENCH_AXES


def _transform(x: float, y: float, z: float) -> Transform:
    transform = Transform()
    transform.translation = [x, y, z]
    return transform


#: The arm-driver message types ``DriverConfig.messages`` may name.
DRIVER_MESSAGES = ("iiwa", "panda")


@dataclass
class DriverConfig:
    """How one arm's driver speaks LCM (``coopdrake control`` and
    ``coopdrake robots``): Drake's driver messages in torque mode."""

    # "iiwa": lcmt_iiwa_command/status (drake-iiwa-driver, torque-only);
    # "panda": lcmt_panda_command/status (drake-franka-driver, torque mode).
    messages: str = "iiwa"
    # Channels; empty: <IIWA|PANDA>_COMMAND_<arm>, <IIWA|PANDA>_STATUS_<arm>
    # and FT_<arm> (the wrist F/T reading, lcmt_force_torque, in T).
    command_channel: str = ""
    status_channel: str = ""
    wrench_channel: str = ""
    # The driver's status period (s): the simulated robots publish at it.
    status_period: float = 0.001
    # The driver adds the robot's own gravity compensation to the torque it
    # is sent (both torque modes do): the command is tau + tau_g(q).
    compensates_gravity: bool = True


@dataclass
class ArmConfig:
    """One arm: its model (any URDF/SDF, named by its frames and joints), base
    pose and grasp. The defaults name this package's arm7 models."""

    name: str = "arm1"
    model: str = model_url("arm7.sdf")
    # The model's frame welded to the world, at pose X_WA (m, rad).
    base_frame: str = "link0"
    X_WA: Transform = field(default_factory=Transform)
    # The model's frame F that carries the tool frame T, and T's fixed pose
    # X_FT in F (identity: T is F). T is welded to the grasp frame.
    tool_frame: str = "tool"
    X_FT: Transform = field(default_factory=Transform)
    # The weld joint whose reaction force is the wrist F/T reading (the
    # bodies welded below it are weight-compensated).
    wrench_sensor_joint: str = "ft_sensor"
    # Joints that are not part of the arm (a gripper's fingers): welded at
    # their default positions, in the plant and in every controller plant.
    weld_joints: list[str] = field(default_factory=list)
    # For descriptions without actuators (a URDF without <transmission>):
    # actuate every remaining revolute joint, with the effort limits (N·m)
    # of the model file, or these (one per revolute joint).
    add_actuators: bool = False
    effort_limits: list[float] = field(default_factory=list)
    # Bodies that may touch the object (None: none for a welded grasp, the
    # fingertip's body for a point contact).
    object_contact_bodies: list[str] | None = None
    # Joint angles (rad) the initial-configuration IK stays close to.
    q_nominal: list[float] = field(default_factory=lambda: [0.0] * 7)
    # Name of the grasp frame on the object model that the tool is welded to.
    grasp_frame: str = "grasp1"
    # Its driver over LCM (None: iiwa messages on the default channels).
    driver: DriverConfig | None = None


def _default_arms() -> list[ArmConfig]:
    return [
        ArmConfig(
            name="arm1",
            model=model_url("arm7.sdf"),
            X_WA=_transform(0.0, -0.4, 0.0),
            q_nominal=[0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0],
            grasp_frame="grasp1",
        ),
        ArmConfig(
            name="arm2",
            model=model_url("arm7_light.sdf"),
            X_WA=_transform(0.0, 0.4, 0.0),
            q_nominal=[0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0],
            grasp_frame="grasp2",
        ),
    ]


def default_fingertip_arms() -> list[ArmConfig]:
    """The Sec. V arms with fingertips instead of grippers (their tool frame
    T at the fingertip sphere's center), grasping the contact frames of the
    squeeze objects: ``coopdrake squeeze-box``'s arms."""
    arms = _default_arms()
    for index, (arm, model) in enumerate(
        zip(arms, ("arm7_fingertip.sdf", "arm7_light_fingertip.sdf"), strict=True),
        start=1,
    ):
        arm.model = model_url(model)
        arm.grasp_frame = f"contact{index}"
    return arms


@dataclass
class ImpedanceConfig:
    """Cartesian impedance of each arm's tool, in the world frame."""

    # Stiffness (N/m x 3; N·m/rad x 3), (translation; rotation).
    stiffness: list[float] = field(
        default_factory=lambda: [1500.0, 1500.0, 1500.0, 60.0, 60.0, 60.0]
    )
    # Damping (N·s/m x 3; N·m·s/rad x 3).
    damping: list[float] = field(
        default_factory=lambda: [80.0, 80.0, 80.0, 4.0, 4.0, 4.0]
    )
    # Null-space posture stiffness (N·m/rad) and damping (N·m·s/rad).
    nullspace_stiffness: float = 10.0
    nullspace_damping: float = 2.0


@dataclass
class LimitChange:
    """A scripted change of one wrench limit."""

    # Start time (s) and ramp duration (s; 0 is a step).
    start: float = 1.0
    duration: float = 0.0
    # Arm number (1-based) and axis name (f_x ... t_z).
    arm: int = 2
    axis: str = "f_z"
    # New limit (N or N·m).
    value: float = 12.0


@dataclass
class ConfigurationLimits:
    """Wrench limits from each arm's configuration: its PayloadLimits
    (Jacobian and effort limits, errata item 4) on its believed controller
    plant. ``limits: configuration`` is shorthand for ``!ConfigurationLimits
    {}``."""


@dataclass
class ScriptedLimits:
    """Wrench limits given as a script: values at t = 0 and scheduled
    changes. ``limits: scripted`` (with ``initial_limits`` and
    ``limit_changes`` beside it) is the shorthand of earlier files."""

    # Limits at t = 0, (6N,), N and N·m; per arm (f; t).
    initial_limits: list[float] = field(default_factory=list)
    limit_changes: list[LimitChange] = field(default_factory=list)

    @property
    def changes_end(self) -> float:
        """When the last scripted change is complete (s); 0 with none."""
        return max(
            [change.start + change.duration for change in self.limit_changes] or [0.0]
        )


#: The wrench-limit models of the dynamic allocator, by YAML tag.
LimitsConfig = ConfigurationLimits | ScriptedLimits


@dataclass
class DynamicAllocationConfig:
    """The dynamic allocator (eq. 20); absent means static allocation only."""

    # Gain K (N/s: w_dot = -K G_perp^T U h_tilde, U h_tilde dimensionless)
    # and margin epsilon of eq. (18).
    K: float = 100.0
    epsilon: float = 0.05
    limits: LimitsConfig = field(default_factory=ConfigurationLimits)


@dataclass
class WeightedInverse:
    """The static allocation of IROS'15: the weighted generalized inverse,
    eqs. (6), (10)-(13). Not set (or empty), beta is the zero-offset
    weights of Proposition 1; empty lam is lambda = beta. The default."""

    beta: list[float] | None = None
    lam: list[float] = field(default_factory=list)


@dataclass
class DynamicNullSpace:
    """The weighted inverse with the null-space dynamic allocator of eq. (20)
    on top, away from the wrench limits (the top-level ``dynamic_allocation``
    of earlier files)."""

    beta: list[float] | None = None
    lam: list[float] = field(default_factory=list)
    K: float = 100.0
    epsilon: float = 0.05
    limits: LimitsConfig = field(default_factory=ConfigurationLimits)


@dataclass
class MoorePenrose:
    """h = G^+ h_o, least-norm in |f|^2 + |t / length_m|^2 per arm; no limits."""

    # The length (m) that makes torques comparable with forces.
    length_m: float = 1.0


@dataclass
class LimitQP:
    """The weighted inverse moved in ker G by a QP each step so that every
    |h_k| <= hbar_k and, with ``max_rate``, |h_k - h_prev,k| <= max_rate_k dt
    (eqs. 14-15); when both cannot hold, the rate stays hard and the least
    excess over the limits is taken (the ``infeasible`` signal says so)."""

    beta: list[float] | None = None
    lam: list[float] = field(default_factory=list)
    limits: LimitsConfig = field(default_factory=ConfigurationLimits)
    # N/s and N·m/s: 6 values (f; t) for every arm, or 6N; empty: no limit.
    max_rate: list[float] = field(default_factory=list)


@dataclass
class MinimumEffort:
    """The wrenches of least sum_i |(J_i^T F_i - tau_g,i) / tau_max,i|^2 on
    G h = h_o, from each arm's believed controller plant; no limits."""


@dataclass
class Custom:
    """A strategy of your own: ``factory`` ("module:function", importable)
    is called as factory(p_OGs_O, **parameters), with the (N, 3) believed
    grasp points (m, in O), and returns a LeafSystem with an input port
    ``object_wrench`` (6, in O) and an output port ``grasp_wrenches`` (6N,
    (f; t) per arm in O); an input ``arm_states`` is fed when it has one."""

    factory: str = ""
    parameters: dict[str, float] = field(default_factory=dict)


#: The allocation strategies, by YAML tag (``allocation: !MoorePenrose {}``).
AllocationConfig = (
    WeightedInverse | DynamicNullSpace | MoorePenrose | LimitQP | MinimumEffort | Custom
)


@dataclass
class CarryConfig:
    """A carry motion of the object; absent means hold at rest."""

    # Displacement of the object (m) in the world frame.
    displacement: list[float] = field(default_factory=lambda: [0.0, 0.2, 0.2])
    # Start time and duration of the motion (s).
    start: float = 0.5
    duration: float = 3.0


@dataclass
class ContactConfig:
    """Point-contact (fingertip) grasps; absent means welded grasps.

    The arms' models must carry a fingertip sphere (``*_fingertip.sdf``) and
    their grasp frames are the object's contact frames (z axis: the face's
    inner normal).
    """

    # Friction coefficient of the plant (fingertips and object alike), and
    # the one the allocator believes (None: the same).
    mu: float = 0.6
    allocator_mu: float | None = None
    # Hold force: "socp" (exact, problem 7) or "paper" (Sec. 3), times the
    # hold margin. A plain name, as Drake's own config structs name a
    # parameterless choice (MultibodyPlantConfig's contact approximation).
    method: str = "socp"
    hold_margin: float = 1.5
    # Radius of the fingertip spheres (m), as in the arm models.
    fingertip_radius: float = 0.02
    # The fingertips take the object over from its support in this time (s).
    handover_s: float = 0.3
    # Checks: largest slip of a fingertip on its face (m) and the relative
    # error of the measured normal forces at rest.
    slip_limit_m: float = 0.002
    normal_force_tolerance: float = 0.1

    @property
    def believed_mu(self) -> float:
        return self.mu if self.allocator_mu is None else self.allocator_mu


@dataclass
class ArmErrorsConfig:
    """What one arm's controller and sensor get wrong (all zero: nothing)."""

    # Believed minus true grasp point (m, in O) and grasp orientation error
    # (rotation vector, rad, in O).
    grasp_position: list[float] = field(default_factory=lambda: [0.0] * 3)
    grasp_rotation: list[float] = field(default_factory=lambda: [0.0] * 3)
    # Believed minus true base position (m, in W) and base orientation error
    # (rotation vector, rad, in W).
    base_position: list[float] = field(default_factory=lambda: [0.0] * 3)
    base_rotation: list[float] = field(default_factory=lambda: [0.0] * 3)
    # Wrist sensor: constant bias and white-noise sigma, (f; t) in the tool
    # frame, N and N·m; first-order low-pass cutoff (Hz; 0: none).
    sensor_bias: list[float] = field(default_factory=lambda: [0.0] * 6)
    sensor_noise: list[float] = field(default_factory=lambda: [0.0] * 6)
    sensor_cutoff_hz: float = 0.0


@dataclass
class ErrorsConfig:
    """Calibration, model and sensor errors. The plant is the truth; these
    change what the trajectory source, the controllers and the allocator
    believe, and what the sensors report."""

    # Seed of the sensor noise (Drake's RandomGenerator).
    seed: int = 0
    # Fractional error of the believed object mass (0.02: 2 % heavier).
    object_mass: float = 0.0
    # Believed minus true center of mass (m, in O).
    object_com: list[float] = field(default_factory=lambda: [0.0] * 3)
    # One entry per arm in scenario order, or none.
    arms: list[ArmErrorsConfig] = field(default_factory=list)


@dataclass
class RobustnessConfig:
    """Standard deviations (per axis) of the errors ``coopdrake robustness``
    draws, and the sensor noise and filter it applies to every trial."""

    grasp_position_m: float = 0.002
    grasp_rotation_rad: float = 0.5 * math.pi / 180.0
    base_position_m: float = 0.001
    base_rotation_rad: float = 0.2 * math.pi / 180.0
    object_mass: float = 0.02
    sensor_bias_N: float = 0.3
    sensor_bias_Nm: float = 0.03
    # Applied as they are (not drawn): white-noise sigma and low-pass cutoff.
    sensor_noise_N: float = 0.2
    sensor_noise_Nm: float = 0.02
    sensor_cutoff_hz: float = 50.0


@dataclass
class ChecksConfig:
    """Limits of the checks every case evaluates (``experiments/checks.py``)."""

    # Joint torques may be clipped only during this first stretch (s).
    torque_clip_grace_s: float = 0.2
    # Largest object position error (m) against the desired path.
    position_error_m: float = 5e-3
    # At rest, |mean measured - mean desired| per arm and component over the
    # last averaging_window_s: forces (N) and torques (N·m).
    force_error_N: float = 0.5
    torque_error_Nm: float = 0.05
    averaging_window_s: float = 1.0
    # Largest |G h - h_o| (N and N·m) of the allocated wrenches.
    grasp_residual: float = 1e-9
    # Dynamic allocation: limits are checked this long after the last limit
    # change (s); phi may rise by this much (round-off) between samples
    # while the limits and the object wrench are constant.
    limit_settle_s: float = 0.5
    lyapunov_rise: float = 1e-9


def default_simulator_config() -> SimulatorConfig:
    """Fixed-step explicit Euler at 1 ms, publishing only at the loggers'
    periods (Drake's default, and the only choice in newer Drake, which has
    no ``publish_every_time_step``). Drake's own default integrator,
    error-controlled RK3, would change the dynamic allocator's results and
    cost three derivative calls a step."""
    return SimulatorConfig(
        integration_scheme="explicit_euler",
        max_step_size=1e-3,
        use_error_control=False,
    )


@dataclass(eq=False)
class Scenario:
    """The whole cooperative set-up; defaults: Sec. V (IROS'15).

    Two scenarios are equal when their YAML texts are (``Transform`` has no
    value equality of its own).
    """

    arms: list[ArmConfig] = field(default_factory=_default_arms)
    object_model: str = model_url("beam.sdf")
    # Packages the models may name (package://NAME/...): package.xml files or
    # folders searched for them, relative to the scenario file.
    # coopdrake_models and, when installed, example-robot-data are known.
    package_paths: list[str] = field(default_factory=list)
    # Pose X_WO of the object frame (its center of mass) at t = 0.
    X_WO: Transform = field(default_factory=lambda: _transform(0.45, 0.0, 0.4))
    # Load shares beta (sum 1, each in (0, 1)) and compensation weights
    # lambda (sum 1, each in [0, 1]; empty: lambda = beta).
    # Not set (None) or empty, beta means the zero-offset weights of
    # Proposition 1 (for the Sec. V beam: 0.5, 0.5); hold-beam runs its
    # three Sec. V distributions only while beta is not set.
    beta: list[float] | None = None
    lam: list[float] = field(default_factory=list)
    # The object's true mass (kg), its inertia scaled with it; None: the
    # model's.
    object_mass: float | None = None
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    # The allocation strategy; not set: the top-level beta, lam and
    # dynamic_allocation of earlier files say which of the paper's two.
    allocation: AllocationConfig | None = None
    dynamic_allocation: DynamicAllocationConfig | None = None
    # Wrench limits logged (and checked) beside a strategy that does not take
    # limits (capacity-drop sets them); None: none.
    monitored_limits: LimitsConfig | None = None
    carry: CarryConfig | None = None
    contact: ContactConfig | None = None
    # Simulated time (s), plant time step (s).
    duration: float = 5.0
    time_step: float = 1e-3
    # Drake's simulator settings (ApplySimulatorConfig); the integrator
    # advances the continuous states (the dynamic allocator).
    simulator_config: SimulatorConfig = field(default_factory=default_simulator_config)
    # Sampling period of the loggers (s).
    log_period: float = 0.01
    checks: ChecksConfig = field(default_factory=ChecksConfig)
    errors: ErrorsConfig = field(default_factory=ErrorsConfig)
    robustness: RobustnessConfig = field(default_factory=RobustnessConfig)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return scenario_to_yaml(self) == scenario_to_yaml(other)

    @property
    def compensation_weights(self) -> list[float] | None:
        """lam, or None for lambda = beta."""
        return list(self.lam) if self.lam else None


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML text; ``load_scenario(data=...)`` reads it back."""
    return yaml_dump_typed(scenario)


def yaml_error_message(error: yaml.YAMLError) -> str:
    """A YAML syntax error in one line: the problem and where it is."""
    problem = getattr(error, "problem", None) or "malformed YAML"
    mark = getattr(error, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    return f"{problem}{where}"


def load_scenario(filename=None, *, data: str | None = None) -> Scenario:
    """Loads and validates a Scenario from a YAML file (or string).

    Defaults fill what the YAML leaves out. A model given as a file path
    (not a URL) becomes a file:// URL, relative to the file's folder. Files
    written for earlier schemas load too (``upgrade_legacy_keys``).

    Raises:
        ValueError: one line naming the file and the problem: a missing file,
            malformed YAML, an unknown key or tag (with its dotted path), a
            wrong type, or a value that ``validate_scenario`` rejects.
    """
    source = "scenario data" if filename is None else f"scenario file {filename}"
    try:
        if filename is not None:
            path = Path(filename)
            if not path.is_file():
                raise ValueError("no such file")
            data = path.read_text()
        node = compose(data or "")
        upgrade_legacy_keys(node)
        scenario = load_typed(Scenario, node)
        if filename is not None:
            _resolve_model_paths(scenario, path.resolve().parent)
        validate_scenario(scenario)
    except yaml.YAMLError as error:
        raise ValueError(f"{source}: {yaml_error_message(error)}") from error
    except (RuntimeError, ValueError, TypeError) as error:
        message = " ".join(str(error).split())
        raise ValueError(f"{source}: {message}") from error
    return scenario


def with_overrides(base: Scenario, overrides: dict) -> Scenario:
    """``base`` with each dotted path of ``overrides`` set (path -> plain
    value: ``{"duration": 2.0, "arms.1.X_WA.translation": [0, 0.4, 0]}``),
    layered by ``yaml_load_typed(..., defaults=base)`` and validated.

    An optional block that ``base`` lacks (``carry``) starts from its
    defaults; a tagged one keeps its tag. Setting the top-level beta, lam or
    dynamic_allocation replaces the base's ``allocation`` block.

    Raises:
        ValueError: naming the path and the problem.
    """
    if not overrides:
        return base
    legacy = [path for path in overrides if str(path).split(".")[0] in LEGACY_KEYS]
    if legacy and base.allocation is not None and "allocation" not in overrides:
        # An allocation given from outside the file replaces the file's own.
        overrides = {**overrides, "allocation": None}
    node = override_node(base, overrides)
    upgrade_legacy_keys(node)
    scenario = load_typed(Scenario, node, defaults=base)
    validate_scenario(scenario)
    return scenario


#: Top-level keys of earlier files that say which of the paper's allocators
#: runs (``allocation`` says it now; the two exclude each other).
LEGACY_KEYS = ("beta", "lam", "dynamic_allocation")
#: Keys of earlier schemas that no longer load, and what replaced them.
REMOVED_KEYS = {
    "integrator": "simulator_config: {integration_scheme: ..., max_step_size: ...}",
    "integrator_step": "simulator_config: {max_step_size: ...}",
}
#: Shorthand names of the limit models (earlier files: ``limits: scripted``).
LIMITS_SHORTHANDS = {
    "configuration": "!ConfigurationLimits",
    "scripted": "!ScriptedLimits",
}


def upgrade_legacy_keys(node) -> None:
    """Rewrites, in place, a composed scenario written for an earlier schema.

    ``limits: configuration`` becomes ``!ConfigurationLimits {}``; ``limits:
    scripted`` with ``initial_limits`` and ``limit_changes`` beside it becomes
    ``!ScriptedLimits {initial_limits, limit_changes}`` (in
    ``dynamic_allocation`` and in an ``allocation`` block alike).

    Raises:
        ValueError: for a removed key (``integrator``: one line naming
            ``simulator_config``), or an unknown limits shorthand.
    """
    for key, replacement in REMOVED_KEYS.items():
        if mapping_get(node, key) is not None:
            raise ValueError(f"{key}: removed; use Drake's {replacement}")
    for key in ("dynamic_allocation", "allocation"):
        block = mapping_get(node, key)
        if isinstance(block, yaml.MappingNode):
            _upgrade_limits(block, key)


def _upgrade_limits(block, where: str) -> None:
    limits = mapping_get(block, "limits")
    if not isinstance(limits, yaml.ScalarNode) or limits.tag.startswith("!"):
        return
    tag = LIMITS_SHORTHANDS.get(limits.value)
    if tag is None:
        raise ValueError(
            f"{where}.limits must be one of {', '.join(LIMITS_SHORTHANDS)}"
            f" or a tagged block ({', '.join(LIMITS_SHORTHANDS.values())}), got"
            f" {limits.value!r}"
        )
    moved = []
    for key in ("initial_limits", "limit_changes"):
        value = mapping_pop(block, key)
        if value is not None:
            moved.append((yaml.ScalarNode("tag:yaml.org,2002:str", key), value))
    if moved and tag != "!ScriptedLimits":
        raise ValueError(
            f"{where}: initial_limits and limit_changes belong to"
            " limits: !ScriptedLimits"
        )
    limits_index = [key.value for key, _ in block.value].index("limits")
    key_node = block.value[limits_index][0]
    block.value[limits_index] = (key_node, yaml.MappingNode(tag, moved))


def _resolve_model_paths(scenario: Scenario, folder: Path) -> None:
    def resolved(model: str) -> str:
        if "://" in model:
            return model
        return (folder / model).resolve().as_uri()

    scenario.object_model = resolved(scenario.object_model)
    for arm in scenario.arms:
        arm.model = resolved(arm.model)
    scenario.package_paths = [
        str((folder / path).resolve()) for path in scenario.package_paths
    ]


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
    _validate_simulator_config(scenario.simulator_config)
    count = len(scenario.arms)
    _require(count >= 2, f"arms: a cooperative grasp needs >= 2 arms, got {count}")
    names = [arm.name for arm in scenario.arms]
    _require(len(set(names)) == count, f"arms: names must be distinct, got {names}")
    _require(
        scenario.allocation is None
        or (
            scenario.beta is None
            and not scenario.lam
            and scenario.dynamic_allocation is None
        ),
        "allocation: set either an allocation block or the top-level beta, lam"
        " and dynamic_allocation of earlier files, not both",
    )
    _validate_allocation(scenario.allocation, len(scenario.arms))
    if scenario.monitored_limits is not None:
        _validate_limits(scenario.monitored_limits, count, "monitored_limits")
    _validate_checks(scenario.checks)
    for key in ("beta", "lam"):
        values = getattr(scenario, key) or []
        _require(
            len(values) in (0, count),
            f"{key} must have one entry per arm ({count}) or none, got {len(values)}",
        )
    if scenario.object_mass is not None:
        _positive_finite(scenario.object_mass, "object_mass", "kg")
    for index, arm in enumerate(scenario.arms):
        _validate_arm(arm, f"arms[{index}]")
    _validate_errors(scenario.errors, count)
    if scenario.dynamic_allocation is not None:
        _validate_dynamic_allocation(scenario.dynamic_allocation, count)
    if scenario.contact is not None:
        _validate_contact(scenario.contact)


def _validate_checks(checks: ChecksConfig) -> None:
    for name in (
        "averaging_window_s",
        "position_error_m",
        "force_error_N",
        "torque_error_Nm",
        "grasp_residual",
    ):
        _positive_finite(getattr(checks, name), f"checks.{name}", "")
    for name in ("torque_clip_grace_s", "limit_settle_s", "lyapunov_rise"):
        value = getattr(checks, name)
        _require(
            math.isfinite(value) and value >= 0.0,
            f"checks.{name} must be finite and >= 0, got {value}",
        )


def _validate_allocation(allocation, count: int) -> None:
    if isinstance(allocation, LimitQP):
        _validate_limits(allocation.limits, count, "allocation.limits")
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
        module, _, function = allocation.factory.partition(":")
        _require(
            bool(module) and bool(function),
            f"allocation.factory must be module:function, got {allocation.factory!r}",
        )
        _require(
            all(math.isfinite(value) for value in allocation.parameters.values()),
            "allocation.parameters must be finite numbers, got"
            f" {allocation.parameters}",
        )


def paper_allocation(scenario: Scenario) -> Scenario:
    """``scenario`` with a WeightedInverse or DynamicNullSpace block written
    as the top-level beta, lam and dynamic_allocation that the stack reads
    (the other strategies stay in ``allocation``)."""
    allocation = scenario.allocation
    if isinstance(allocation, WeightedInverse):
        return dataclasses.replace(
            scenario, allocation=None, beta=allocation.beta, lam=list(allocation.lam)
        )
    if isinstance(allocation, DynamicNullSpace):
        dynamic = DynamicAllocationConfig(
            K=allocation.K, epsilon=allocation.epsilon, limits=allocation.limits
        )
        return dataclasses.replace(
            scenario,
            allocation=None,
            beta=allocation.beta,
            lam=list(allocation.lam),
            dynamic_allocation=dynamic,
        )
    return scenario


def _validate_dynamic_allocation(config: DynamicAllocationConfig, count: int) -> None:
    _positive_finite(config.K, "dynamic_allocation.K", "N/s")
    _positive_finite(config.epsilon, "dynamic_allocation.epsilon", "")
    _validate_limits(config.limits, count, "dynamic_allocation.limits")


def _validate_limits(limits_config, count: int, where: str) -> None:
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
    _require(
        all(math.isfinite(v) and v > 0.0 for v in arm.effort_limits),
        f"{where}.effort_limits must be finite and > 0 N·m, got {arm.effort_limits}",
    )
    _require(
        not arm.effort_limits or arm.add_actuators,
        f"{where}.effort_limits are for add_actuators: true",
    )
    if arm.driver is not None:
        _require(
            arm.driver.messages in DRIVER_MESSAGES,
            f"{where}.driver.messages must be one of {', '.join(DRIVER_MESSAGES)},"
            f" got {arm.driver.messages!r}",
        )
        _positive_finite(arm.driver.status_period, f"{where}.driver.status_period")


def _validate_simulator_config(config: SimulatorConfig) -> None:
    schemes = GetIntegrationSchemes()
    _require(
        config.integration_scheme in schemes,
        f"simulator_config.integration_scheme must be one of {', '.join(schemes)},"
        f" got {config.integration_scheme!r}",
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


def _validate_errors(errors: ErrorsConfig, count: int) -> None:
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
    for index, arm in enumerate(errors.arms, start=1):
        where = f"errors.arms[{index}]"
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


def _validate_contact(contact: ContactConfig) -> None:
    for name in ("mu", "fingertip_radius", "handover_s", "slip_limit_m"):
        _positive_finite(getattr(contact, name), f"contact.{name}", "")
    if contact.allocator_mu is not None:
        _positive_finite(contact.allocator_mu, "contact.allocator_mu", "")
    _require(
        contact.method in HOLD_FORCE_METHODS,
        f"contact.method must be one of {', '.join(HOLD_FORCE_METHODS)}, got"
        f" {contact.method!r}",
    )
    _require(
        math.isfinite(contact.hold_margin) and contact.hold_margin >= 0.0,
        f"contact.hold_margin must be finite and >= 0, got {contact.hold_margin}",
    )
    _positive_finite(
        contact.normal_force_tolerance, "contact.normal_force_tolerance", ""
    )
