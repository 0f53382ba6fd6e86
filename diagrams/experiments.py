"""The commands as small experiment definitions.

An experiment says how it turns the base scenario (and the command-line
weights) into cases; ``diagrams/runner.py`` builds, simulates, checks and
writes them, and ``diagrams/cli.py`` only parses and dispatches.

- ``hold``: hold the object at rest with the scenario's arms (any number);
  beta from ``--beta`` or the scenario (empty: Proposition 1's zero-offset
  weights).
- ``carry``: the same, moving the object along the scenario's ``carry``
  (default: 0.2 m up and 0.2 m sideways in 3 s).
- ``hold-beam``: the Sec. V presets (Figs. 5-7): the three load distributions
  of the IROS'15 paper, unless ``--beta`` or the scenario file sets beta.
- ``carry-beam``: ``carry`` under the Sec. V name.
- ``capacity-drop``: dynamic allocation with scripted limits; arm 2's f_z
  limit falls from 40 N to 12 N at t = 1 s (errata item 5b).
"""

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from coopdrake.diagrams.scenario import (
    CarryConfig,
    ContactConfig,
    DynamicAllocationConfig,
    ImpedanceConfig,
    LimitChange,
    Scenario,
)
from coopdrake.diagrams.squeeze_stack import object_name
from coopdrake.models import model_url

#: The three load distributions of Sec. V (Figs. 5-7): (beta, lambda).
SECTION_V_CASES = (
    ((0.5, 0.5), (0.5, 0.5)),
    ((0.7, 0.3), (0.7, 0.3)),
    ((0.7, 0.3), (1.0, 0.0)),
)
#: Capacity drop: limits 50 N / 10 N·m per axis, arm 2's f_z 40 -> 12 N at 1 s.
CAPACITY_DROP_TIME = 1.0


@dataclass(frozen=True)
class Weights:
    """Load shares from the command line (None: not given)."""

    beta: list[float] | None = None
    lam: list[float] | None = None


@dataclass(frozen=True)
class ContactOptions:
    """squeeze-box's choices (None: the scenario's or the default)."""

    object: str = "box"
    method: str | None = None
    hold_margin: float | None = None
    mu: float | None = None
    allocator_mu: float | None = None


@dataclass(frozen=True)
class Experiment:
    """A command: what it does to the base scenario.

    ``cases(base, weights, file_sets_beta, contact)`` returns the (name,
    scenario) pairs to run; ``file_sets_beta`` says whether a scenario file
    set beta, ``contact`` holds squeeze-box's options.
    """

    name: str
    description: str
    cases: Callable
    # Output folder below ./coopdrake-out ("" for the folder itself).
    out_subfolder: str


def case_name(beta, lam) -> str:
    def text(values):
        return "-".join(f"{value:g}" for value in values)

    return f"beta_{text(beta)}_lam_{text(lam)}"


def with_weights(base: Scenario, weights: Weights) -> Scenario:
    """``base`` with the command line's beta and lam, where given."""
    if weights.lam is not None and weights.beta is None:
        raise ValueError("--lam needs --beta")
    if weights.beta is None:
        return base
    return dataclasses.replace(
        base, beta=list(weights.beta), lam=list(weights.lam or [])
    )


def carry_scenario(base: Scenario) -> Scenario:
    """Lift the object 0.2 m and move it 0.2 m sideways in 3 s, then hold
    (the scenario's own ``carry`` when it has one)."""
    return dataclasses.replace(
        base, carry=base.carry or CarryConfig([0.0, 0.2, 0.2], start=0.5, duration=3.0)
    )


def capacity_drop_scenario(base: Scenario) -> Scenario:
    """Dynamic allocation with scripted limits; arm 2's f_z limit drops at 1 s
    (the scenario's own ``dynamic_allocation`` when it has one)."""
    if base.dynamic_allocation is not None:
        return base
    per_arm = [50.0, 50.0, 50.0, 10.0, 10.0, 10.0]
    initial = per_arm * len(base.arms)
    initial[6 + 2] = 40.0
    config = DynamicAllocationConfig(
        K=100.0,
        epsilon=0.05,
        limits="scripted",
        initial_limits=initial,
        limit_changes=[
            LimitChange(
                start=CAPACITY_DROP_TIME, duration=0.0, arm=2, axis="f_z", value=12.0
            )
        ],
    )
    return dataclasses.replace(base, dynamic_allocation=config)


def _hold_cases(base, weights, file_sets_beta, contact=None):
    return [("hold", with_weights(base, weights))]


def _carry_cases(base, weights, file_sets_beta, contact=None):
    return [("carry", carry_scenario(with_weights(base, weights)))]


def _hold_beam_cases(base, weights, file_sets_beta, contact=None):
    if weights.beta is not None or file_sets_beta:
        scenario = with_weights(base, weights)
        if not scenario.beta:
            return [("zero_offset_beta", scenario)]
        return [(case_name(scenario.beta, scenario.lam or scenario.beta), scenario)]
    if weights.lam is not None:
        raise ValueError("--lam needs --beta")
    if len(base.arms) != 2:
        raise ValueError(
            f"hold-beam's Sec. V cases are for two arms, the scenario has"
            f" {len(base.arms)}: give --beta, set beta in the scenario, or use hold"
        )
    return [
        (
            case_name(beta, lam),
            dataclasses.replace(base, beta=list(beta), lam=list(lam)),
        )
        for beta, lam in SECTION_V_CASES
    ]


def _carry_beam_cases(base, weights, file_sets_beta, contact=None):
    return [("carry-beam", carry_scenario(with_weights(base, weights)))]


def _capacity_drop_cases(base, weights, file_sets_beta, contact=None):
    return [("capacity-drop", capacity_drop_scenario(with_weights(base, weights)))]


#: squeeze-box's objects: model file and fingertip contact frames.
SQUEEZE_OBJECTS = ("box", "wedge")


#: Impedance of a fingertip (translation; rotation). A free fingertip leaves
#: the wrist roll with only the tool's inertia (about 1e-3 kg m^2), so the
#: welded grasp's 4 N·m·s/rad would be unstable at the 1 ms control step
#: (h D / I >> 2); a point contact carries no torque, so the orientation
#: gains only keep the finger upright, and the normal stiffness is removed
#: by the stack (see diagrams/squeeze_stack.py).
FINGERTIP_IMPEDANCE = ImpedanceConfig(
    stiffness=[1000.0, 1000.0, 1000.0, 10.0, 10.0, 2.0],
    damping=[60.0, 60.0, 60.0, 0.5, 0.5, 0.1],
    nullspace_stiffness=10.0,
    nullspace_damping=2.0,
)


def fingertip_model(model: str) -> str:
    """The fingertip variant of an arm model URL (``arm7.sdf`` ->
    ``arm7_fingertip.sdf``)."""
    if model.endswith("_fingertip.sdf"):
        return model
    return model.removesuffix(".sdf") + "_fingertip.sdf"


def squeeze_box_scenario(base: Scenario, options: ContactOptions) -> Scenario:
    """Two fingertips squeeze the box (or the wedge): held 1 s, lifted 0.1 m
    in 2 s, then held; the base's arms with fingertip tools.

    A base that already has ``contact`` keeps its object and settings unless
    an option names them.
    """
    if options.object not in SQUEEZE_OBJECTS:
        raise ValueError(
            f"--object must be one of {', '.join(SQUEEZE_OBJECTS)}, got"
            f" {options.object!r}"
        )
    if len(base.arms) != 2:
        raise ValueError(
            f"squeeze-box uses two arms, the scenario has {len(base.arms)}"
        )
    contact = base.contact or ContactConfig()
    changes = {
        key: value
        for key, value in (
            ("method", options.method),
            ("hold_margin", options.hold_margin),
            ("mu", options.mu),
            ("allocator_mu", options.allocator_mu),
        )
        if value is not None
    }
    contact = dataclasses.replace(contact, **changes)
    if base.contact is not None and options.object == "box":
        return dataclasses.replace(base, contact=contact)
    arms = [
        dataclasses.replace(
            arm, model=fingertip_model(arm.model), grasp_frame=f"contact{index}"
        )
        for index, arm in enumerate(base.arms, start=1)
    ]
    return dataclasses.replace(
        base,
        arms=arms,
        object_model=model_url(f"{options.object}.sdf"),
        beta=[],
        lam=[],
        carry=CarryConfig([0.0, 0.0, 0.1], start=1.0, duration=2.0),
        duration=base.duration if base.duration != Scenario().duration else 4.0,
        impedance=FINGERTIP_IMPEDANCE,
        contact=contact,
    )


def _squeeze_box_cases(base, weights, file_sets_beta, contact=None):
    if weights.beta is not None:
        raise ValueError("squeeze-box takes no --beta: the contacts share the load")
    scenario = squeeze_box_scenario(base, contact or ContactOptions())
    return [(f"squeeze-{object_name(scenario)}", scenario)]


EXPERIMENTS = {
    experiment.name: experiment
    for experiment in (
        Experiment(
            "hold",
            "hold the object at rest with any number of arms",
            _hold_cases,
            "hold",
        ),
        Experiment(
            "carry",
            "carry the object along the scenario's carry motion, then hold it",
            _carry_cases,
            "carry",
        ),
        Experiment(
            "hold-beam",
            "hold the beam at rest: the three load distributions of Sec. V",
            _hold_beam_cases,
            "",
        ),
        Experiment(
            "carry-beam",
            "lift the beam 0.2 m and move it 0.2 m sideways in 3 s",
            _carry_beam_cases,
            "carry-beam",
        ),
        Experiment(
            "squeeze-box",
            "two fingertips squeeze the box (or the wedge) with friction and lift"
            " it 0.1 m; slip measured",
            _squeeze_box_cases,
            "squeeze-box",
        ),
        Experiment(
            "capacity-drop",
            "arm 2's f_z limit falls from 40 N to 12 N at 1 s; dynamic allocation",
            _capacity_drop_cases,
            "capacity-drop",
        ),
    )
}
