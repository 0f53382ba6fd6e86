"""A scenario resolved against its models: validated, with every choice the
stack makes filled in.

Everything that can be checked before a diagram is built is checked here,
so that a command rejects bad input (exit 2) before it simulates anything.
A resolved scenario is plain data (its YAML text resolves to itself), and
the builders take one (``scenario.require_resolved``): they never resolve again.
"""

import copy
import dataclasses

from pydrake.multibody.plant import MultibodyPlantConfig

from coopdrake.diagrams.allocation import custom_allocator
from coopdrake.diagrams.cooperative_plant import check_arm_models, object_grasp_points
from coopdrake.diagrams.scenario import Custom, Scenario, WeightedInverse
from coopdrake.systems.argument_checks import as_compensation_weights, as_load_shares
from coopdrake.systems.static_allocation import zero_offset_weights


def resolve_scenario(scenario: Scenario, *, default_allocation=None) -> Scenario:
    """The scenario validated against its models, every choice filled in:

    - ``allocation`` not set (welded grasps): ``default_allocation`` (the
      command's; None: ``!WeightedInverse {}``);
    - a strategy's ``beta`` not set or empty: the zero-offset weights of
      Proposition 1 for the object model's grasp points
      (``zero_offset_weights``); beta and lam checked as load shares and
      compensation weights;
    - ``plant_config``: its time_step, and the contact approximation and
      model the stack chooses where unset (``scenario.unset_plant_config``).

    Raises:
        ValueError: naming the problem (a model that does not resolve, a
            frame or joint an arm's model lacks, a missing or too close grasp
            frame, bad weights, no zero-offset weights for these grasps, a
            custom strategy that fails).
    """
    if scenario.allocation is None and scenario.contact is None:
        allocation = default_allocation or WeightedInverse()
        scenario = dataclasses.replace(scenario, allocation=allocation)
    scenario.validate()
    p_OGs_O = object_grasp_points(scenario)
    check_arm_models(scenario)
    allocation = scenario.allocation
    if hasattr(allocation, "beta"):
        allocation = _with_shares(allocation, p_OGs_O)
    if isinstance(allocation, Custom):
        custom_allocator(allocation, p_OGs_O)  # fails now, not later
    return dataclasses.replace(
        scenario, allocation=allocation, plant_config=resolved_plant_config(scenario)
    )


def _with_shares(allocation, p_OGs_O):
    """A strategy with load shares, its beta filled in and both checked."""
    count = len(p_OGs_O)
    if allocation.beta:
        as_load_shares(allocation.beta, count, "allocation.beta")
    if allocation.lam:
        as_compensation_weights(allocation.lam, count, "allocation.lam")
    beta = allocation.beta or zero_offset_weights(p_OGs_O).tolist()
    return dataclasses.replace(allocation, beta=list(beta), lam=list(allocation.lam))


def resolved_plant_config(scenario: Scenario) -> MultibodyPlantConfig:
    """``plant_config`` with the stack's choices where unset: the scenario's
    time_step; welded grasps SAP's ``lagged`` approximation (weld
    constraints need SAP) and Drake's default contact model; point contacts
    ``sap`` with ``point`` contact."""
    config = copy.copy(scenario.plant_config)
    config.time_step = scenario.time_step
    welded = scenario.contact is None
    if not config.discrete_contact_approximation:
        config.discrete_contact_approximation = "lagged" if welded else "sap"
    if not config.contact_model:
        config.contact_model = (
            MultibodyPlantConfig().contact_model if welded else "point"
        )
    return config
