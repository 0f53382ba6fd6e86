"""The cooperative cell as configuration, loadable from YAML.

The defaults are the Sec. V experiment of the IROS'15 paper: two 7-DoF arms
rigidly holding the 1 m, 3.405 kg beam at (0, -+0.4, 0) m from its center of
mass, allocated by the weighted inverse alone (``!WeightedInverse``, the
command's default). ``examples/scenarios/sec_v_beam.yaml`` holds the same
values. Load with ``load_scenario(filename=...)``, which uses
``pydrake.common.yaml.yaml_load_typed`` (unknown keys and wrong types are
errors); ``resolve.resolve_scenario`` checks a scenario against its models
and fills in what the stack chooses. The application's settings extend
``Scenario`` (``experiments/settings.py``).

Units: m, rad, s, N, N·m; poses are ``pydrake.common.schema.Transform``
(``translation: [x, y, z]``, ``rotation: !Rpy {deg: [r, p, y]}``).
"""

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.schema import Transform
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from coopdrake.diagrams.config_yaml import (
    PlainData,
    compose,
    dump_typed,
    load_typed,
    mapping_get,
    mapping_pop,
    mapping_set,
    override_node,
)
from coopdrake.models import model_url


def _transform(x: float, y: float, z: float) -> Transform:
    transform = Transform()
    transform.translation = [x, y, z]
    return transform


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
    # The vendor's rated payload (kg): the configuration limits credit no
    # force component above payload_kg |g|. None: no rating.
    payload_kg: float | None = None
    # Joint angles (rad) the initial-configuration IK stays close to.
    q_nominal: list[float] = field(default_factory=lambda: [0.0] * 7)
    # Name of the grasp frame on the object model that the tool is welded to.
    grasp_frame: str = "grasp1"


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
    # Compensate each joint's viscous damping as the arm's description gives
    # it (URDF <dynamics damping>, SDF <damping>), as gravity is: tau += D v.
    compensate_joint_damping: bool = True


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


@dataclass
class JointTorqueLimits:
    """ConfigurationLimits' per-axis box, scaled down each step until every
    corner of it keeps every joint torque within (1 - margin) of its effort
    limit, the arm's own weight included (errata item 4b): a wrench anywhere
    in the box, all components at once, saturates no joint."""

    # The fraction of each joint's effort limit kept in reserve, in [0, 1).
    margin: float = 0.02


#: The wrench-limit models of the dynamic allocator, by YAML tag.
LimitsConfig = ConfigurationLimits | ScriptedLimits | JointTorqueLimits


@dataclass
class WeightedInverse:
    """The static allocation of IROS'15: the weighted generalized inverse,
    eqs. (6), (10)-(13). Not set (or empty), beta is the zero-offset
    weights of Proposition 1; empty lam is lambda = beta. The default
    strategy (the top-level ``beta`` and ``lam`` of earlier files)."""

    beta: list[float] | None = None
    lam: list[float] = field(default_factory=list)


@dataclass
class DynamicNullSpace:
    """The weighted inverse with the null-space dynamic allocator of eq. (20)
    on top, away from the wrench limits (the top-level ``dynamic_allocation``
    of earlier files). Gain K (N/s: w_dot = -K G_perp^T U h_tilde, U h_tilde
    dimensionless) and margin epsilon in (0, 1) of eq. (18)."""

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
    """A strategy of your own: ``factory`` ("module:function", importable,
    or "path/to/file.py:function", relative to the file that names it) is called
    as factory(p_OGs_O, **parameters), with the (N, 3) believed
    grasp points (m, in O), and returns a LeafSystem on the strategies'
    port contract (``diagrams/allocation.py``): input ``object_wrench`` (6,
    in O), output ``grasp_wrenches`` (6N, (f; t) per arm in O), and the
    optional inputs ``wrench_limits``, ``arm_states`` and
    ``feedforward_torques``, fed when it has them. Its ``limits`` are fed
    to its ``wrench_limits`` input when it has one, and its allocation is
    checked against them either way."""

    factory: str = ""
    # Keyword arguments of the factory: numbers, lists and mappings of those.
    parameters: PlainData = field(default_factory=dict)
    # The wrench limits of the strategy (fed, logged and checked).
    limits: LimitsConfig = field(default_factory=ConfigurationLimits)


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
    # Moving forces: "minimum_norm" (W^+ F_O) or "paper_shares" (f_i =
    # alpha_i f_t, eqs. 15-28, which may need the object turned: errata item
    # C6), and whether to turn the object's initial pose by the nearest
    # rotation that lets the paper's shares apply the resultant at rest.
    moving_forces: str = "minimum_norm"
    reorient: bool = False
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

    # Believed minus true grasp point, m, in O.
    grasp_position: list[float] = field(default_factory=lambda: [0.0] * 3)
    # The believed grasp orientation's error, a rotation vector, rad, in O.
    grasp_rotation: list[float] = field(default_factory=lambda: [0.0] * 3)
    # Believed minus true base position, m, in W.
    base_position: list[float] = field(default_factory=lambda: [0.0] * 3)
    # The believed base orientation's error, a rotation vector, rad, in W.
    base_rotation: list[float] = field(default_factory=lambda: [0.0] * 3)
    # The wrist sensor's constant bias, (f; t) in the tool frame, N and N·m.
    sensor_bias: list[float] = field(default_factory=lambda: [0.0] * 6)
    # The wrist sensor's white-noise sigma, (f; t) in the tool frame.
    sensor_noise: list[float] = field(default_factory=lambda: [0.0] * 6)
    # The wrist sensor's first-order low-pass cutoff, Hz (0: no filter).
    sensor_cutoff_hz: float = 0.0
    # Fractional error of the believed joint damping (0.2: 20 % more than
    # the description's; -1: none believed).
    joint_damping: float = 0.0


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


def unset_plant_config() -> MultibodyPlantConfig:
    """Drake's MultibodyPlantConfig with the fields the stack chooses left
    unset (``resolve_scenario`` fills them): ``time_step`` 0 (the top-level
    ``time_step``), ``discrete_contact_approximation`` and ``contact_model``
    "" (welded grasps: ``lagged``, which weld constraints need, and Drake's
    default contact model; point contacts: ``sap`` with ``point``)."""
    return MultibodyPlantConfig(
        time_step=0.0, discrete_contact_approximation="", contact_model=""
    )


@dataclass(eq=False)
class Scenario:
    """The cooperative cell: arms, object, impedance, allocation, Drake's
    plant and simulator settings, and what the controllers get wrong;
    defaults: Sec. V (IROS'15).

    The application's settings (checks, robustness draws, monitored limits,
    drivers) extend it in ``experiments/settings.py``; a file may hold both.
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
    # The object's true mass (kg), its inertia scaled with it; None: the
    # model's.
    object_mass: float | None = None
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    # The allocation strategy; not set: the command's default
    # (``resolve_scenario`` records it).
    allocation: AllocationConfig | None = None
    carry: CarryConfig | None = None
    contact: ContactConfig | None = None
    # Simulated time (s), plant time step (s).
    duration: float = 5.0
    time_step: float = 1e-3
    # The controllers' period (s), a multiple of time_step (0: time_step):
    # their torques computed at t_k are applied over [t_k, t_k +
    # control_period).
    control_period: float = 0.0
    # Drake's plant settings (AddMultibodyPlant); its time_step is the one
    # above, and unset fields are the stack's choice (``unset_plant_config``).
    plant_config: MultibodyPlantConfig = field(default_factory=unset_plant_config)
    # Drake's simulator settings (ApplySimulatorConfig); the integrator
    # advances the continuous states (the dynamic allocator).
    simulator_config: SimulatorConfig = field(default_factory=default_simulator_config)
    # Sampling period of the loggers (s).
    log_period: float = 0.01
    errors: ErrorsConfig = field(default_factory=ErrorsConfig)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        return scenario_to_yaml(self) == scenario_to_yaml(other)

    @classmethod
    def upgrade_node(cls, node: yaml.MappingNode) -> None:
        """Rewrites, in place, a composed file written for an earlier schema
        (``upgrade_legacy_keys``); an extension adds its own keys."""
        upgrade_legacy_keys(node)

    def validate(self) -> None:
        """``scenario_checks.validate_scenario``; an extension checks its own
        fields too."""
        from coopdrake.diagrams.scenario_checks import validate_scenario

        validate_scenario(self)


def arm_path(name: str) -> str:
    """The dotted path of the arm named ``name``: ``arms[left]``."""
    return f"arms[{name}]"


def require_resolved(scenario: Scenario, builder: str) -> None:
    """Raises ValueError unless ``scenario`` was resolved
    (``resolve.resolve_scenario``): a builder takes what the planning
    checked, every choice filled in."""
    shares = getattr(scenario.allocation, "beta", True)
    welded_unset = scenario.contact is None and (
        scenario.allocation is None or not shares
    )
    if welded_unset or scenario.plant_config.time_step != scenario.time_step:
        raise ValueError(
            f"{builder} needs a resolved scenario: pass it through"
            " diagrams.resolve.resolve_scenario first"
        )


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML text; ``load_scenario(data=...)`` reads it back."""
    return dump_typed(scenario)


def yaml_error_message(error: yaml.YAMLError) -> str:
    """A YAML syntax error in one line: the problem and where it is."""
    problem = getattr(error, "problem", None) or "malformed YAML"
    mark = getattr(error, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    return f"{problem}{where}"


def load_scenario(filename=None, *, data: str | None = None, schema=Scenario):
    """Loads and validates a scenario (``schema``: Scenario or an extension
    of it) from a YAML file (or string).

    Defaults fill what the YAML leaves out. A model given as a file path
    (not a URL) becomes a file:// URL, relative to the file's folder. Files
    written for earlier schemas load too (``schema.upgrade_node``).

    Raises:
        ValueError: one line naming the file and the problem: a missing file,
            malformed YAML, an unknown key or tag (with its dotted path), a
            wrong type, or a value that ``schema.validate`` rejects.
    """
    source = "scenario data" if filename is None else f"scenario file {filename}"
    try:
        if filename is not None:
            path = Path(filename)
            if not path.is_file():
                raise ValueError("no such file")
            data = path.read_text()
        scenario = parse_scenario(data or "", schema)
        if filename is not None:
            _resolve_model_paths(scenario, path.resolve().parent)
        scenario.validate()
    except yaml.YAMLError as error:
        raise ValueError(f"{source}: {yaml_error_message(error)}") from error
    except (RuntimeError, ValueError, TypeError) as error:
        message = " ".join(str(error).split())
        raise ValueError(f"{source}: {message}") from error
    return scenario


def parse_scenario(data: str, schema=Scenario):
    """The ``schema`` scenario of YAML text, upgraded from earlier schemas
    but not validated: ``load_scenario`` validates it; a resolved case's own
    text (``scenario_to_yaml``) was validated when it was resolved.

    Raises:
        ValueError, RuntimeError: for an unknown key or tag or a wrong type.
        yaml.YAMLError: for malformed YAML.
    """
    node = compose(data)
    schema.upgrade_node(node)
    return load_typed(schema, node)


def with_overrides(base: Scenario, overrides: dict) -> Scenario:
    """``base`` with each dotted path of ``overrides`` set (path -> plain
    value: ``{"duration": 2.0, "arms.1.X_WA.translation": [0, 0.4, 0]}``),
    layered by ``yaml_load_typed(..., defaults=base)``; not validated (the
    case is, once, when it is resolved).

    An optional block that ``base`` lacks (``carry``) starts from its
    defaults; a tagged one keeps its tag and its other fields (``beta`` on
    ``allocation: !DynamicNullSpace {K: 50}`` keeps K). The paths of
    earlier files name the allocation block: ``beta`` and ``lam`` are
    ``allocation.beta`` and ``allocation.lam``; ``dynamic_allocation[.x]``
    makes the allocation a DynamicNullSpace (keeping beta and lam) and sets
    ``allocation[.x]``, and ``dynamic_allocation: None`` a WeightedInverse.

    Raises:
        ValueError: naming the path and the problem.
    """
    if not overrides:
        return base
    base, overrides = _allocation_paths(base, overrides)
    node = override_node(base, overrides)
    type(base).upgrade_node(node)
    return load_typed(type(base), node, defaults=base)


def _allocation_paths(base: Scenario, overrides: dict) -> tuple[Scenario, dict]:
    """(base, overrides) with the legacy allocation paths translated (see
    ``with_overrides``)."""
    translated, allocation = {}, base.allocation
    for path, value in overrides.items():
        head, _, rest = str(path).partition(".")
        if head in ("beta", "lam") and not rest:
            translated[f"allocation.{head}"] = value
        elif head == "dynamic_allocation":
            allocation = _as_paper_allocation(allocation, dynamic=value is not None)
            if rest:
                translated[f"allocation.{rest}"] = value
            else:
                for key, item in (value or {}).items():
                    translated[f"allocation.{key}"] = item
        else:
            translated[path] = value
    if allocation is not base.allocation:
        base = dataclasses.replace(base, allocation=allocation)
    return base, translated


def _as_paper_allocation(allocation, *, dynamic: bool):
    """``allocation`` as a DynamicNullSpace (``dynamic``) or a
    WeightedInverse, keeping beta and lam (and a DynamicNullSpace's K,
    epsilon and limits while it stays one)."""
    kind = DynamicNullSpace if dynamic else WeightedInverse
    if isinstance(allocation, kind):
        return allocation
    beta = getattr(allocation, "beta", None)
    return kind(beta=beta, lam=list(getattr(allocation, "lam", [])))


#: Top-level keys of earlier files that said which of the paper's
#: allocators runs; read into the ``allocation`` block.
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

    The top-level ``beta``, ``lam`` and ``dynamic_allocation`` become the
    ``allocation`` block: ``!DynamicNullSpace {beta, lam, K, epsilon,
    limits}`` with a ``dynamic_allocation`` block, else ``!WeightedInverse
    {beta, lam}``. ``limits: configuration`` becomes ``!ConfigurationLimits
    {}``; ``limits: scripted`` with ``initial_limits`` and ``limit_changes``
    beside it becomes ``!ScriptedLimits {initial_limits, limit_changes}``.

    Raises:
        ValueError: for a file with both an ``allocation`` block and the
            keys of earlier files, a removed key (``integrator``: one line
            naming ``simulator_config``), or an unknown limits shorthand.
    """
    for key, replacement in REMOVED_KEYS.items():
        if mapping_get(node, key) is not None:
            raise ValueError(f"{key}: removed; use Drake's {replacement}")
    _upgrade_allocation_keys(node)
    for key in ("dynamic_allocation", "allocation"):
        block = mapping_get(node, key)
        if isinstance(block, yaml.MappingNode):
            _upgrade_limits(block, key)


def _is_null(value) -> bool:
    return isinstance(value, yaml.ScalarNode) and value.tag.endswith(":null")


def _upgrade_allocation_keys(node) -> None:
    """The top-level beta, lam and dynamic_allocation as an ``allocation``
    block (``upgrade_legacy_keys``)."""
    present = [key for key in LEGACY_KEYS if mapping_get(node, key) is not None]
    if not present:
        return
    if mapping_get(node, "allocation") is not None:
        raise ValueError(
            "allocation: set either an allocation block or the top-level"
            f" {', '.join(present)} of earlier files, not both"
        )
    values = {key: mapping_pop(node, key) for key in present}
    dynamic = values.pop("dynamic_allocation", None)
    if dynamic is not None and _is_null(dynamic):
        dynamic = None
    if dynamic is not None and not isinstance(dynamic, yaml.MappingNode):
        raise ValueError("dynamic_allocation must be a mapping of K, epsilon, limits")
    items = [] if dynamic is None else list(dynamic.value)
    for key, value in values.items():
        items.append((yaml.ScalarNode("tag:yaml.org,2002:str", key), value))
    tag = "!WeightedInverse" if dynamic is None else "!DynamicNullSpace"
    mapping_set(node, "allocation", yaml.MappingNode(tag, items))


def _upgrade_limits(block, where: str) -> None:
    limits = mapping_get(block, "limits")
    if not isinstance(limits, yaml.ScalarNode) or limits.tag.startswith("!"):
        return
    tag = LIMITS_SHORTHANDS.get(limits.value)
    if tag is None:
        raise ValueError(
            f"{where}.limits must be one of {', '.join(LIMITS_SHORTHANDS)}"
            f" or a tagged block ({', '.join(LIMITS_SHORTHANDS.values())})"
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
    resolve_factory_path(scenario.allocation, folder)


def resolve_factory_path(allocation, folder: Path) -> None:
    """Makes a ``!Custom`` strategy's factory file (``path/to/file.py:
    function``, relative to the file that names it, in ``folder``)
    absolute, in place; any other allocation is left as it is."""
    if isinstance(allocation, Custom):
        module, _, function = allocation.factory.rpartition(":")
        if module.endswith(".py") and not Path(module).is_absolute():
            allocation.factory = f"{(folder / module).resolve()}:{function}"
