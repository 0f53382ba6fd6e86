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

from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed

from coopdrake.models import model_url


def _transform(x: float, y: float, z: float) -> Transform:
    transform = Transform()
    transform.translation = [x, y, z]
    return transform


@dataclass
class ArmConfig:
    """One arm: its model, base pose and grasp."""

    name: str = "arm1"
    model: str = model_url("arm7.sdf")
    # Pose X_WA of the arm's base frame (link0) in the world.
    X_WA: Transform = field(default_factory=Transform)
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
class DynamicAllocationConfig:
    """The dynamic allocator (eq. 20); absent means static allocation only."""

    # Gain K (1/s, times I) and margin epsilon of eq. (18).
    K: float = 100.0
    epsilon: float = 0.05
    # "configuration": limits from each arm's Jacobian and effort limits
    # (PayloadLimits); "scripted": initial_limits plus limit_changes.
    limits: str = "configuration"
    # Scripted limits at t = 0, (6N,), N and N·m; per arm (f; t).
    initial_limits: list[float] = field(default_factory=list)
    limit_changes: list[LimitChange] = field(default_factory=list)


@dataclass
class CarryConfig:
    """A carry motion of the object; absent means hold at rest."""

    # Displacement of the object (m) in the world frame.
    displacement: list[float] = field(default_factory=lambda: [0.0, 0.2, 0.2])
    # Start time and duration of the motion (s).
    start: float = 0.5
    duration: float = 3.0


@dataclass
class Scenario:
    """The whole cooperative set-up; defaults: Sec. V (IROS'15)."""

    arms: list[ArmConfig] = field(default_factory=_default_arms)
    object_model: str = model_url("beam.sdf")
    # Pose X_WO of the object frame (its center of mass) at t = 0.
    X_WO: Transform = field(default_factory=lambda: _transform(0.45, 0.0, 0.4))
    # Load shares beta (sum 1, each in (0, 1)) and compensation weights
    # lambda (sum 1, each in [0, 1]; empty: lambda = beta).
    beta: list[float] = field(default_factory=lambda: [0.5, 0.5])
    lam: list[float] = field(default_factory=list)
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    dynamic_allocation: DynamicAllocationConfig | None = None
    carry: CarryConfig | None = None
    # Simulated time (s), plant time step (s).
    duration: float = 5.0
    time_step: float = 1e-3
    # Integrator for continuous states (the dynamic allocator) and its step.
    integrator: str = "explicit_euler"
    integrator_step: float = 1e-3

    @property
    def compensation_weights(self) -> list[float] | None:
        """lam, or None for lambda = beta."""
        return list(self.lam) if self.lam else None


def load_scenario(filename=None, *, data: str | None = None) -> Scenario:
    """Loads a Scenario from a YAML file (or string); defaults fill the rest.

    Raises:
        ValueError: naming the file, for a missing file, unknown keys, or
            values of the wrong type.
    """
    source = "scenario data" if filename is None else f"scenario file {filename}"
    try:
        if filename is not None:
            path = Path(filename)
            if not path.is_file():
                raise ValueError("no such file")
            return yaml_load_typed(schema=Scenario, filename=str(path))
        return yaml_load_typed(schema=Scenario, data=data or "{}")
    except (RuntimeError, ValueError, TypeError) as error:
        raise ValueError(f"{source}: {error}") from error
