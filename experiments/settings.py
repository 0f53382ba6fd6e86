"""The application's settings beside the cell: what the commands check,
draw, monitor and talk to.

A scenario file holds both parts. ``CaseScenario`` extends the cell
(``diagrams.scenario.Scenario``) with the checks' limits, the robustness
study's error sigmas, the wrench limits monitored beside a strategy that
takes none, and each arm's LCM driver; ``load_case_scenario`` reads a file
into it. The builders see only the cell; the runner, the checks and the LCM
processes read the rest.

Units: m, rad, s, N, N·m.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import yaml

from coopdrake.diagrams.config_yaml import mapping_get, mapping_pop, mapping_set
from coopdrake.diagrams.scenario import (
    ArmConfig,
    LimitsConfig,
    Scenario,
    load_scenario,
)
from coopdrake.diagrams.scenario_checks import validate_limits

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
class RobustnessConfig:
    """Standard deviations (per axis) of the errors ``coopdrake robustness``
    and ``coopdrake compare`` draw, and the sensor noise and filter applied
    to every trial."""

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
    # The limits are checked this long after the last limit change (s).
    limit_settle_s: float = 0.5
    # Dynamic allocation: phi may rise by this fraction of itself (round-off)
    # between samples, at the earlier sample's limits (net of their drift),
    # while the object wrench is constant and the limits only drift.
    lyapunov_rise: float = 1e-9


@dataclass(eq=False)
class CaseScenario(Scenario):
    """A scenario file as the commands read it: the cell (``Scenario``) and
    the application's settings beside it."""

    # Wrench limits logged (and checked) beside a strategy that does not take
    # limits (capacity-drop sets them); None: none.
    monitored_limits: LimitsConfig | None = None
    checks: ChecksConfig = field(default_factory=ChecksConfig)
    robustness: RobustnessConfig = field(default_factory=RobustnessConfig)
    # Each arm's LCM driver by arm name; an arm not named: iiwa messages on
    # the default channels.
    drivers: dict[str, DriverConfig] = field(default_factory=dict)

    @classmethod
    def upgrade_node(cls, node: yaml.MappingNode) -> None:
        """The cell's upgrades, and each arm's ``driver`` of earlier files
        moved to ``drivers.<arm name>``."""
        super().upgrade_node(node)
        upgrade_arm_drivers(node)

    def validate(self) -> None:
        super().validate()
        validate_settings(self)


def load_case_scenario(filename=None, *, data: str | None = None) -> CaseScenario:
    """``diagrams.scenario.load_scenario`` into a CaseScenario (ValueError,
    one line, naming the file and the problem)."""
    return load_scenario(filename, data=data, schema=CaseScenario)


def upgrade_arm_drivers(node: yaml.MappingNode) -> None:
    """Moves each ``arms[i].driver`` block of an earlier file to
    ``drivers.<the arm's name>``, in place.

    Raises:
        ValueError: when ``drivers`` already names that arm.
    """
    arms = mapping_get(node, "arms")
    if not isinstance(arms, yaml.SequenceNode):
        return
    moved = []
    for arm in arms.value:
        if not isinstance(arm, yaml.MappingNode):
            continue
        driver = mapping_pop(arm, "driver")
        if driver is not None:
            name = mapping_get(arm, "name")
            moved.append((name.value if name is not None else ArmConfig().name, driver))
    if not moved:
        return
    drivers = mapping_get(node, "drivers")
    if drivers is None:
        drivers = yaml.MappingNode("tag:yaml.org,2002:map", [])
        mapping_set(node, "drivers", drivers)
    for name, driver in moved:
        if mapping_get(drivers, name) is not None:
            raise ValueError(
                f"drivers.{name}: given twice (as drivers.{name} and as that arm's"
                " driver: entry of earlier files)"
            )
        mapping_set(drivers, name, driver)


def validate_settings(case: CaseScenario) -> None:
    """Checks the settings' fields.

    Raises:
        ValueError: naming the field and the rule.
    """
    count = len(case.arms)
    if case.monitored_limits is not None:
        validate_limits(case.monitored_limits, count, "monitored_limits")
    _validate_checks(case.checks)
    for sigma in dataclasses.fields(RobustnessConfig):
        name = f"robustness.{sigma.name}"
        _non_negative(getattr(case.robustness, sigma.name), name)
    names = [arm.name for arm in case.arms]
    for name, driver in case.drivers.items():
        where = f"drivers.{name}"
        if name not in names:
            raise ValueError(f"{where}: no arm named {name!r} (arms: {names})")
        if driver.messages not in DRIVER_MESSAGES:
            raise ValueError(
                f"{where}.messages must be one of {', '.join(DRIVER_MESSAGES)}"
            )
        _non_negative(driver.status_period, f"{where}.status_period", positive=True)


def _non_negative(value, name: str, *, positive: bool = False) -> None:
    rule = "> 0" if positive else ">= 0"
    if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
        raise ValueError(f"{name} must be finite and {rule}, got {value}")


def _validate_checks(checks: ChecksConfig) -> None:
    for name in (
        "averaging_window_s",
        "position_error_m",
        "force_error_N",
        "torque_error_Nm",
        "grasp_residual",
    ):
        _non_negative(getattr(checks, name), f"checks.{name}", positive=True)
    for name in ("torque_clip_grace_s", "limit_settle_s", "lyapunov_rise"):
        _non_negative(getattr(checks, name), f"checks.{name}")


def driver_of(case: CaseScenario, arm: str) -> DriverConfig:
    """The driver of the arm named ``arm`` (the default one when unnamed)."""
    return case.drivers.get(arm) or DriverConfig()
