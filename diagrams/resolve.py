"""A scenario resolved against its models: validated, with beta filled in.

Everything that can be checked before a diagram is built is checked here,
so that a command rejects bad input (exit 2) before it simulates anything.
"""

import dataclasses

from coopdrake.diagrams.allocation import custom_allocator
from coopdrake.diagrams.cooperative_plant import check_arm_models, object_grasp_points
from coopdrake.diagrams.scenario import (
    Custom,
    LimitQP,
    Scenario,
    paper_allocation,
    validate_scenario,
)
from coopdrake.systems.static_allocation import zero_offset_weights
from coopdrake.systems.validation import as_compensation_weights, as_load_shares


def resolve_scenario(
    scenario: Scenario, *, beta_name: str = "beta", lam_name: str = "lam"
) -> Scenario:
    """The scenario validated against its object model, with beta filled in.

    A beta that is not set (or empty) becomes the zero-offset weights of
    Proposition 1 for the object's grasp points (``zero_offset_weights``;
    welded grasps only: point contacts share no load by beta); beta and lam
    are checked as load shares and compensation weights, named beta_name and
    lam_name in the messages.

    Raises:
        ValueError: naming the problem (a model that does not resolve, a
            frame or joint an arm's model lacks, a missing or too close grasp
            frame, bad weights, no zero-offset weights for these grasps).
    """
    scenario = paper_allocation(scenario)
    count = len(scenario.arms)
    if scenario.beta:
        as_load_shares(scenario.beta, count, beta_name)
    if scenario.lam:
        as_compensation_weights(scenario.lam, count, lam_name)
    validate_scenario(scenario)
    p_OGs_O = object_grasp_points(scenario)
    check_arm_models(scenario)
    if isinstance(scenario.allocation, Custom):
        custom_allocator(scenario.allocation, p_OGs_O)  # fails now, not later
    allocation = scenario.allocation
    if isinstance(allocation, LimitQP) and not allocation.beta:
        allocation = dataclasses.replace(
            allocation, beta=zero_offset_weights(p_OGs_O).tolist()
        )
        return dataclasses.replace(scenario, allocation=allocation)
    if scenario.contact is not None or scenario.allocation is not None:
        return scenario  # point contacts and other strategies take no beta
    beta = scenario.beta or zero_offset_weights(p_OGs_O).tolist()
    return dataclasses.replace(scenario, beta=list(beta))
