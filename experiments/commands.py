"""The commands as small experiment definitions.

An experiment says how it turns the base scenario into cases, and which
strategy runs when the scenario names none; the pipeline
(``experiments/pipeline.py``) layers the overrides and resolves each case,
the runner (``experiments/runner.py``) builds, simulates, checks and
writes them, and ``experiments/cli.py`` only parses and dispatches.

- ``hold``: hold the object at rest with the scenario's arms (two or more)
  and strategy; beta from ``--beta`` or the scenario (not set or empty:
  Proposition 1's zero-offset weights).
- ``carry``: the same, moving the object along the scenario's ``carry``
  (default: 0.2 m up and 0.2 m sideways in 3 s).
- ``hold-beam``: the Sec. V presets (Figs. 5-7): the three load distributions
  of the IROS'15 paper, unless ``--beta`` or the scenario file sets beta.
- ``carry-beam``: ``carry`` under the Sec. V name.
- ``capacity-drop``: the scenario's strategy (default: dynamic allocation)
  under scripted limits; arm 2's f_z limit falls from 40 N to 12 N at
  t = 1 s (errata item 5b).
- ``squeeze-box``: two fingertips squeeze a box (or a wedge, or the paper's
  object A) with friction and lift it (point contacts).
"""

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from coopdrake.diagrams.contact_planning import object_name
from coopdrake.diagrams.scenario import (
    CarryConfig,
    ContactConfig,
    DynamicNullSpace,
    ImpedanceConfig,
    LimitChange,
    Scenario,
    ScriptedLimits,
    WeightedInverse,
    default_fingertip_arms,
)
from coopdrake.experiments.flags import add_flags
from coopdrake.models import model_url
from coopdrake.systems.argument_checks import as_compensation_weights, as_load_shares
from coopdrake.systems.contact_forces import HOLD_FORCE_METHODS, MOVING_FORCE_MODES
from coopdrake.systems.wrench_convention import WRENCH_AXES

#: The three load distributions of Sec. V (Figs. 5-7): (beta, lambda).
SECTION_V_CASES = (
    ((0.5, 0.5), (0.5, 0.5)),
    ((0.7, 0.3), (0.7, 0.3)),
    ((0.7, 0.3), (1.0, 0.0)),
)
#: Capacity drop: limits 50 N / 10 N·m per axis, arm 2's f_z 40 -> 12 N at 1 s.
CAPACITY_DROP_TIME = 1.0
#: squeeze-box's objects: model file and fingertip contact frames.
SQUEEZE_OBJECTS = ("box", "wedge", "object_a")


@dataclass(frozen=True)
class ContactOptions:
    """squeeze-box's choices (None: the scenario's or the default)."""

    object: str = "box"
    method: str | None = None
    hold_margin: float | None = None
    mu: float | None = None
    allocator_mu: float | None = None
    moving_forces: str | None = None
    reorient: bool | None = None


@dataclass(frozen=True)
class Experiment:
    """A command: what it does to the base scenario.

    ``cases(base, arguments)`` returns the (name, scenario) pairs to run
    (``arguments``: the parsed command line, or None for a sweep);
    ``add_arguments(parser)`` declares the command's own options;
    ``default_allocation`` is the strategy of a scenario that names none.
    """

    name: str
    description: str
    cases: Callable
    # Output folder below ./coopdrake-out ("" for the folder itself).
    out_subfolder: str
    add_arguments: Callable
    default_allocation: object = field(default_factory=WeightedInverse)


def case_name(beta, lam) -> str:
    def text(values):
        return "-".join(f"{value:g}" for value in values)

    return f"beta_{text(beta)}_lam_{text(lam)}"


def carry_scenario(base: Scenario) -> Scenario:
    """Lift the object 0.2 m and move it 0.2 m sideways in 3 s, then hold
    (the scenario's own ``carry`` when it has one)."""
    return dataclasses.replace(
        base, carry=base.carry or CarryConfig([0.0, 0.2, 0.2], start=0.5, duration=3.0)
    )


@dataclass(frozen=True)
class CapacityDrop:
    """One limit's step: arm ``arm`` (1-based), wrench component ``axis``
    (f_x ... t_z), from ``start_value`` (None: the untouched limit, 50 N or
    10 N·m) to ``value`` (N or N·m) at ``at`` (s). The default is the
    paper's: arm 2's f_z, 40 -> 12 N at 1 s."""

    arm: int = 2
    axis: str = "f_z"
    start_value: float | None = 40.0
    value: float = 12.0
    at: float = CAPACITY_DROP_TIME


#: The limits the drop leaves alone, per arm (f; t), N and N·m.
UNTOUCHED_LIMITS = [50.0, 50.0, 50.0, 10.0, 10.0, 10.0]


def capacity_drop_limits(arm_count: int, drop=None) -> ScriptedLimits:
    """The scripted limits of ``drop`` (a CapacityDrop; None: the paper's),
    UNTOUCHED_LIMITS on every other axis."""
    drop = CapacityDrop() if drop is None else drop
    initial = UNTOUCHED_LIMITS * arm_count
    index = 6 * (drop.arm - 1) + WRENCH_AXES.index(drop.axis)
    if drop.start_value is not None:
        initial[index] = drop.start_value
    change = LimitChange(
        start=drop.at, duration=0.0, arm=drop.arm, axis=drop.axis, value=drop.value
    )
    return ScriptedLimits(initial_limits=initial, limit_changes=[change])


def capacity_drop_scenario(base, drop=None):
    """The scenario's strategy under scripted limits: its own
    ``!ScriptedLimits`` when it has them, else ``capacity_drop_limits``.
    A strategy that takes limits allocates within them; beside one that
    does not, they are monitored (``monitored_limits``) and checked. A base
    without a strategy gets dynamic allocation."""
    allocation = base.allocation or DynamicNullSpace()
    script = capacity_drop_limits(len(base.arms), drop)
    if hasattr(allocation, "limits"):
        if not isinstance(allocation.limits, ScriptedLimits):
            allocation = dataclasses.replace(allocation, limits=script)
        return dataclasses.replace(base, allocation=allocation)
    if isinstance(base.monitored_limits, ScriptedLimits):
        return dataclasses.replace(base, allocation=allocation)
    return dataclasses.replace(base, allocation=allocation, monitored_limits=script)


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


def squeeze_box_scenario(base: Scenario, options: ContactOptions) -> Scenario:
    """Two fingertips squeeze the box (or the wedge): held 1 s, lifted 0.1 m
    in 2 s, then held to 4 s, by the Sec. V arms with fingertip tools
    (``default_fingertip_arms``).

    A base that already has ``contact`` keeps its arms, object, settings and
    duration unless an option names them.
    """
    if options.object not in SQUEEZE_OBJECTS:
        raise ValueError(
            f"--object must be one of {', '.join(SQUEEZE_OBJECTS)}, got"
            f" {options.object!r}"
        )
    if base.contact is not None and len(base.arms) != 2:
        raise ValueError(
            f"squeeze-box uses two arms, the scenario has {len(base.arms)}"
        )
    changes = {
        key: value
        for key, value in (
            ("method", options.method),
            ("hold_margin", options.hold_margin),
            ("mu", options.mu),
            ("allocator_mu", options.allocator_mu),
            ("moving_forces", options.moving_forces),
            ("reorient", options.reorient),
        )
        if value is not None
    }
    contact = dataclasses.replace(base.contact or ContactConfig(), **changes)
    if base.contact is not None and options.object == "box":
        return dataclasses.replace(base, contact=contact)
    return dataclasses.replace(
        base,
        arms=default_fingertip_arms(),
        object_model=model_url(f"{options.object}.sdf"),
        allocation=None,
        carry=CarryConfig([0.0, 0.0, 0.1], start=1.0, duration=2.0),
        duration=4.0,
        impedance=FINGERTIP_IMPEDANCE,
        contact=contact,
    )


def _hold_cases(base, arguments):
    return [("hold", base)]


def _carry_cases(base, arguments):
    return [("carry", carry_scenario(base))]


def _hold_beam_cases(base, arguments):
    allocation = base.allocation
    if not hasattr(allocation, "beta"):
        raise ValueError(
            f"hold-beam: the Sec. V cases set beta and lambda, and allocation"
            f" !{type(allocation).__name__} takes none; use hold"
        )
    if allocation.beta is not None:
        if not allocation.beta:
            return [("zero_offset_beta", base)]
        return [(case_name(allocation.beta, allocation.lam or allocation.beta), base)]
    if len(base.arms) != 2:
        raise ValueError(
            f"hold-beam's Sec. V cases are for two arms, the scenario has"
            f" {len(base.arms)}: give --beta, set allocation.beta, or use hold"
        )
    return [
        (
            case_name(beta, lam),
            dataclasses.replace(
                base,
                allocation=dataclasses.replace(
                    allocation, beta=list(beta), lam=list(lam)
                ),
            ),
        )
        for beta, lam in SECTION_V_CASES
    ]


def _carry_beam_cases(base, arguments):
    return [("carry-beam", carry_scenario(base))]


def _capacity_drop_cases(base, arguments):
    drop = None if arguments is None else capacity_drop_of(arguments, base)
    return [("capacity-drop", capacity_drop_scenario(base, drop))]


def capacity_drop_of(arguments, base) -> CapacityDrop | None:
    """The CapacityDrop of capacity-drop's --arm, --component, --from, --to
    and --at (None when none is given: the paper's drop).

    Raises:
        ValueError: naming the flag: an arm the scenario does not have, a
            limit not finite and >= 0, a time not finite and >= 0.
    """
    flags = ("arm", "component", "start_value", "value", "at")
    if all(getattr(arguments, flag, None) is None for flag in flags):
        return None
    names = [arm.name for arm in base.arms]
    arm = arguments.arm if arguments.arm is not None else names[1]
    if arm not in names:
        raise ValueError(
            f"--arm must name an arm of the scenario ({', '.join(names)}), got {arm!r}"
        )
    paper = CapacityDrop()
    axis = arguments.component or paper.axis
    start = arguments.start_value
    if start is None and (arm, axis) == (names[1], paper.axis):
        start = paper.start_value  # the paper's 40 N unless --from says otherwise
    for flag, number in (("--from", start), ("--to", arguments.value),
                         ("--at", arguments.at)):  # fmt: skip
        if number is not None and not (math.isfinite(number) and number >= 0.0):
            raise ValueError(f"{flag} must be finite and >= 0, got {number}")
    return CapacityDrop(
        arm=names.index(arm) + 1,
        axis=axis,
        start_value=start,
        value=paper.value if arguments.value is None else arguments.value,
        at=paper.at if arguments.at is None else arguments.at,
    )


def add_capacity_drop_arguments(command) -> None:
    """capacity-drop's --beta/--lam and the drop's own flags (defaults: the
    paper's: arm 2's f_z, 40 -> 12 N at 1 s)."""
    add_weight_arguments(command)
    command.add_argument(
        "--arm", metavar="NAME", help="the arm whose limit drops (default: the second)"
    )
    command.add_argument(
        "--component", choices=WRENCH_AXES, help="the wrench component (default: f_z)"
    )
    command.add_argument(
        "--from", dest="start_value", type=float, metavar="X",
        help="its limit before the drop, N or N·m (default: 40 N for the second"
        " arm's f_z, else the untouched 50 N or 10 N·m)",
    )  # fmt: skip
    command.add_argument(
        "--to", dest="value", type=float, metavar="X",
        help="its limit after the drop, N or N·m (default: 12)",
    )  # fmt: skip
    command.add_argument(
        "--at", type=float, metavar="S", help="when it drops, s (default: 1.0)"
    )


def _squeeze_box_cases(base, arguments):
    options = ContactOptions()
    if arguments is not None:
        options = ContactOptions(
            object=arguments.object,
            method=arguments.method,
            hold_margin=arguments.hold_margin,
            mu=arguments.mu,
            allocator_mu=arguments.allocator_mu,
            moving_forces=arguments.moving_forces,
            reorient=arguments.reorient or None,
        )
    scenario = squeeze_box_scenario(base, options)
    return [(f"squeeze-{object_name(scenario)}", scenario)]


def add_weight_arguments(command) -> None:
    """The welded-grasp commands' ``--beta`` and ``--lam``."""
    add_flags(command, "beta", "lam")


def add_contact_arguments(command) -> None:
    """squeeze-box's options (defaults: ContactConfig's)."""
    command.add_argument(
        "--object", choices=SQUEEZE_OBJECTS, default="box", help="the object"
    )
    command.add_argument(
        "--method",
        choices=HOLD_FORCE_METHODS,
        help="hold force: the exact SOCP or the paper's direction method"
        " (default: socp)",
    )
    command.add_argument(
        "--hold-margin",
        type=float,
        metavar="S",
        help="factor on the least hold force (default: 1.5)",
    )
    command.add_argument(
        "--mu", type=float, metavar="MU", help="the plant's friction (default: 0.6)"
    )
    command.add_argument(
        "--allocator-mu",
        type=float,
        metavar="MU",
        help="the friction coefficient the allocator believes (default: --mu)",
    )
    command.add_argument(
        "--moving-forces",
        choices=MOVING_FORCE_MODES,
        help="the moving forces: the minimum-norm ones, or the paper's shares of"
        " the resultant force (default: minimum_norm)",
    )
    command.add_argument(
        "--reorient",
        action="store_true",
        help="with --moving-forces paper_shares: turn the object by the nearest"
        " rotation with which the shares apply the resultant",
    )


EXPERIMENTS = {
    experiment.name: experiment
    for experiment in (
        Experiment(
            "hold",
            "hold the object at rest with two or more arms",
            _hold_cases,
            "hold",
            add_weight_arguments,
        ),
        Experiment(
            "carry",
            "carry the object along the scenario's carry motion, then hold it",
            _carry_cases,
            "carry",
            add_weight_arguments,
        ),
        Experiment(
            "hold-beam",
            "hold the beam at rest: the three load distributions of Sec. V",
            _hold_beam_cases,
            "",
            add_weight_arguments,
        ),
        Experiment(
            "carry-beam",
            "lift the beam 0.2 m and move it 0.2 m sideways in 3 s",
            _carry_beam_cases,
            "carry-beam",
            add_weight_arguments,
        ),
        Experiment(
            "squeeze-box",
            "two fingertips squeeze the box (or the wedge) with friction and lift"
            " it 0.1 m; slip measured",
            _squeeze_box_cases,
            "squeeze-box",
            add_contact_arguments,
        ),
        Experiment(
            "capacity-drop",
            "one arm's limit drops (default: arm 2's f_z, 40 N to 12 N at 1 s);"
            " the scenario's strategy runs (dynamic allocation when it names"
            " none)",
            _capacity_drop_cases,
            "capacity-drop",
            add_capacity_drop_arguments,
            DynamicNullSpace(),
        ),
    )
}


def weight_overrides(arguments, base) -> dict:
    """``--beta``/``--lam`` as overrides of ``base``'s strategy
    (``allocation.beta``, ``allocation.lam``), checked and named after
    their flags; ``--beta`` alone resets lam (lambda = beta)."""
    beta, lam = getattr(arguments, "beta", None), getattr(arguments, "lam", None)
    if lam is not None and beta is None:
        raise ValueError("--lam needs --beta")
    if beta is None:
        return {}
    allocation = base.allocation
    if not hasattr(allocation, "beta"):
        raise ValueError(
            f"--beta: allocation !{type(allocation).__name__} takes no load shares"
        )
    count = len(base.arms)
    return {
        "allocation.beta": as_load_shares(beta, count, "--beta").tolist(),
        "allocation.lam": []
        if lam is None
        else as_compensation_weights(lam, count, "--lam").tolist(),
    }
