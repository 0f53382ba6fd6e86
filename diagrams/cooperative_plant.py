"""The cooperative plant: N arms whose tools are welded to one object.

Notation:
    W    world; A_i base frame of arm i (pose X_WA from the scenario).
    O    object frame at its center of mass; G_i its grasp frames.
    T_i  tool frame of arm i (on the body below its wrist sensor).
    Wrenches are (force; torque), N and N·m; angles rad; lengths m.

Design: the arms and the object form a closed kinematic chain. Every grasp is
a weld *constraint* (``AddWeldConstraint``, discrete plant with SAP), none a
weld joint: the arms are treated alike, any arm can be changed or removed
without re-rooting the object's tree, and the object keeps its own floating
state, so its pose and drift are read directly. The price, a constraint that
SAP enforces to within micrometers rather than exactly, is measured in the
tests.
"""

import functools
import itertools
from dataclasses import dataclass

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import (
    CollisionFilterDeclaration,
    ProximityProperties,
    Role,
    RoleAssign,
)
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia
from pydrake.solvers import SnoptSolver, SolverOptions

from coopdrake.diagrams.arm_model import add_arm
from coopdrake.diagrams.model_files import add_model, inertial_problem
from coopdrake.diagrams.scenario import (
    ArmConfig,
    Scenario,
    arm_path,
    require_resolved,
)
from coopdrake.models import configure_parser
from coopdrake.systems.controller_plant import joint_names
from coopdrake.systems.grasp_wrench_sensor import GraspWrenchSensor
from coopdrake.systems.wrench_convention import rotated_to_drake_order

#: The fewest joints an arm may have: 6 place a tool in position and
#: orientation (with exactly 6 there is no null space, nor posture term).
MIN_ARM_JOINTS = 6
#: An initial configuration must meet each grasp to this (m and rad).
GRASP_TOLERANCE = 1e-6
#: Two grasp frames closer than this (m) would put two tools in one place.
MIN_GRASP_SEPARATION = 0.02


@dataclass
class ArmHandles:
    """One arm of the cooperative plant."""

    name: str
    model_instance: object
    controller_plant: MultibodyPlant
    # T in the controller plant and in the simulation plant.
    controller_tool_frame: object
    tool_frame: object
    q0: np.ndarray
    grasp_error_m: float
    grasp_error_rad: float
    sensor: GraspWrenchSensor

    @property
    def num_joints(self) -> int:
        return self.controller_plant.num_positions()

    @property
    def joint_names(self) -> list[str]:
        """The model's joint names, in the arm's state order."""
        return joint_names(self.controller_plant)


@dataclass(frozen=True)
class ObjectModel:
    """The object as a stack models or believes it: its pose X_WO at t = 0,
    the grasp (or fingertip) frames X_OGs, mass (kg), rotational inertia
    I_OO_O (kg m^2, about O, in O) and gravity g_W (m/s^2, in W);
    ``p_OGs_O`` (N, 3), m, in O: the object model's grasp points (None
    where unused)."""

    X_WO: object
    X_OGs: list
    mass: float
    I_OO_O: np.ndarray
    gravity_W: np.ndarray
    p_OGs_O: np.ndarray | None = None


@dataclass
class CooperativePlant:
    """What ``build_cooperative_plant`` added, with the set-up's figures."""

    plant: MultibodyPlant
    scene_graph: object
    arms: list[ArmHandles]
    object_body: object
    X_WO: RigidTransform
    X_OGs: list[RigidTransform]
    p_OGs_O: np.ndarray
    object_mass: float
    I_OO_O: np.ndarray
    # Gravity (m/s^2, in W), read from the plant.
    gravity_W: np.ndarray
    # Point contacts only: the contact points on the faces (N, 3), m, and
    # their inner unit normals (N, 3), in O; X_OGs are then the fingertip
    # centers' targets.
    p_OCs_O: np.ndarray | None = None
    normals_O: np.ndarray | None = None

    def set_object_inertia(self, plant_context) -> None:
        """Writes object_mass and I_OO_O into ``plant_context``.

        Needed only when the scenario overrides the model's mass (the plant's
        defaults come from the model file).
        """
        # The same unit inertia scales the rotational inertia with the mass.
        unit_inertia = self.object_body.default_spatial_inertia().get_unit_inertia()
        self.object_body.SetSpatialInertiaInBodyFrame(
            plant_context, SpatialInertia(self.object_mass, np.zeros(3), unit_inertia)
        )

    def object_model(self) -> ObjectModel:
        """The object as modeled in this plant (the truth)."""
        return ObjectModel(
            self.X_WO,
            self.X_OGs,
            self.object_mass,
            self.I_OO_O,
            self.gravity_W,
            self.p_OGs_O,
        )

    def get_output_port_arm_state(self, arm: int):
        return self.plant.get_state_output_port(self.arms[arm].model_instance)

    def get_input_port_arm_actuation(self, arm: int):
        return self.plant.get_actuation_input_port(self.arms[arm].model_instance)

    def get_output_port_measured_wrench(self, arm: int):
        return self.arms[arm].sensor.get_output_port_measured_wrench()


def _add_model(parser: Parser, url: str, what: str):
    try:
        instance = add_model(parser, url)
    except RuntimeError as error:
        raise ValueError(f"{what}: {url} does not resolve: {error}") from error
    return instance


def _add_arm_model(plant, parser, scenario: Scenario, index: int, X_WA, rename):
    """``add_arm`` of arm ``index``, a model that does not parse named."""
    arm = scenario.arms[index]
    where = arm_path(arm.name)
    try:
        return add_arm(plant, parser, arm, X_WA, where=where, rename=rename)
    except RuntimeError as error:
        message = " ".join(str(error).split())
        raise ValueError(
            f"{where}.model: {arm.model} does not resolve: {message}"
        ) from error


def check_arm_models(scenario: Scenario) -> None:
    """Resolves every arm's model and names in a plant of its own, so that a
    scenario naming a frame, joint or body its model lacks is rejected
    before anything is built (once per distinct arm: sweeps plan many).

    Raises:
        ValueError: one line naming the arm's field (see ``add_arm``).
    """
    for index, arm in enumerate(scenario.arms):
        _check_arm_model(yaml_dump_typed(arm), tuple(scenario.package_paths), index)


@functools.lru_cache(maxsize=64)
def _check_arm_model(arm_yaml: str, packages: tuple, index: int) -> None:
    arm = yaml_load_typed(schema=ArmConfig, data=arm_yaml)
    scenario = Scenario(arms=[arm] * (index + 1), package_paths=list(packages))
    plant = make_controller_plant(scenario, index).plant
    where = arm_path(arm.name)
    if plant.num_positions() < MIN_ARM_JOINTS:
        raise ValueError(
            f"{where}.model: {arm.model} has {plant.num_positions()} moving joints"
            f" once welded (weld_joints); an arm needs at least {MIN_ARM_JOINTS}"
            " to place its tool in 6 dimensions"
        )
    if len(arm.q_nominal) != plant.num_positions():
        raise ValueError(
            f"{where}.q_nominal must have {plant.num_positions()} entries (one per"
            f" joint of {arm.model}), got {len(arm.q_nominal)}"
        )
    check_model_inertias(packages, arm.model, f"{where}.model")


def check_model_inertias(packages, url: str, where: str) -> None:
    """Raises ValueError, naming ``where`` and the link, when the model file
    at ``url`` gives a link a mass or inertia Drake would replace
    (``model_files.inertial_problem``)."""
    parser = configure_parser(Parser(MultibodyPlant(0.0)), packages)
    try:
        path = parser.package_map().ResolveUrl(url)
    except RuntimeError:
        return  # parsing the model names the problem
    problem = inertial_problem(path)
    if problem:
        raise ValueError(f"{where}: {url}: {problem}")


@dataclass(frozen=True)
class ControllerArm:
    """One arm alone, as its controllers see it: a finalized plant and the
    tool frame T in it."""

    plant: MultibodyPlant
    tool_frame: object


def make_controller_plant(
    scenario: Scenario, arm: int, *, X_WA: RigidTransform | None = None
) -> ControllerArm:
    """A finalized plant of arm ``arm`` alone, its base welded at X_WA.

    Controllers and payload models of that arm use it (never the simulation
    plant); its world frame is the simulation's.

    Args:
        X_WA: the base pose; None: the scenario's (a believed pose other
            than the true one models a base calibration error).
    """
    plant = MultibodyPlant(0.0)
    parser = configure_parser(Parser(plant), scenario.package_paths)
    if X_WA is None:
        X_WA = scenario.arms[arm].X_WA.GetDeterministicValue()
    model = _add_arm_model(plant, parser, scenario, arm, X_WA, rename=False)
    plant.Finalize()
    return ControllerArm(plant, model.tool_frame)


def make_controller_arms(scenario: Scenario) -> list[ControllerArm]:
    """Every arm's ControllerArm at its true base pose: what the IK, the
    simulated drivers and (without calibration errors) the controllers
    use."""
    return [
        make_controller_plant(scenario, index) for index in range(len(scenario.arms))
    ]


def solve_grasp_configuration(controller: ControllerArm, X_WT_target, q_nominal, name):
    """Joint angles that put the tool frame at X_WT_target, within joint limits.

    Inverse kinematics (SNOPT) with the grasp as an exact constraint and a
    posture cost toward q_nominal, then Newton steps projected onto the joint
    limits. The grasp counts as reached when that configuration meets it to
    GRASP_TOLERANCE. SNOPT starts from q_nominal first, then from
    IK_RESTARTS seeded samples within the joint limits, in order, and the
    first start that reaches the grasp is kept (a local minimum of one start
    is not the arm's reach).

    Returns:
        (q, position error in m, orientation error in rad).

    Raises:
        ValueError: when no start reaches the grasp: names the arm, the best
            miss over all starts (and the joints it pins at their limits),
            and, when the grasp lies beyond the arm's reach sphere, both
            distances.
    """
    controller_plant = controller.plant
    q_nominal = np.asarray(q_nominal, dtype=float)
    if q_nominal.shape != (controller_plant.num_positions(),):
        raise ValueError(
            f"{name}.q_nominal must have {controller_plant.num_positions()} entries,"
            f" got {q_nominal.size}"
        )
    best = None
    for start in ik_starts(controller_plant, q_nominal):
        attempt = _grasp_attempt(controller, X_WT_target, q_nominal, start)
        if attempt.reached:
            return attempt.q, attempt.position_error, attempt.angle_error
        if best is None or attempt.miss < best.miss:
            best = attempt
    lower = controller_plant.GetPositionLowerLimits()
    upper = controller_plant.GetPositionUpperLimits()
    raise ValueError(
        f"{name} cannot reach its grasp within its joint limits from"
        f" {IK_RESTARTS + 1} starts{_reach_note(controller, X_WT_target)}: the"
        f" best configuration misses it by {best.position_error:.3g} m and"
        f" {best.angle_error:.3g} rad{best.solver_note}"
        f"{_joints_at_limits(best.q, lower, upper, joint_names(controller_plant))}"
    )


#: Seeded starts the grasp IK tries after q_nominal.
IK_RESTARTS = 8
#: The seed of those starts (the same starts in every run).
IK_SEED = 0


def ik_starts(controller_plant, q_nominal: np.ndarray):
    """q_nominal, then IK_RESTARTS samples uniform within the joint limits
    (within +-pi where a limit is infinite), from IK_SEED."""
    yield q_nominal
    lower = np.maximum(controller_plant.GetPositionLowerLimits(), -np.pi)
    upper = np.minimum(controller_plant.GetPositionUpperLimits(), np.pi)
    generator = np.random.default_rng(IK_SEED)
    for _ in range(IK_RESTARTS):
        yield generator.uniform(lower, upper)


@dataclass(frozen=True)
class _GraspAttempt:
    """One IK start's polished configuration and how far it misses."""

    q: np.ndarray
    position_error: float
    angle_error: float
    solver_note: str

    @property
    def reached(self) -> bool:
        return max(self.position_error, self.angle_error) <= GRASP_TOLERANCE

    @property
    def miss(self) -> float:
        """Position error (m) plus angle error (rad) times 0.1 m: a miss
        comparable across starts."""
        return self.position_error + 0.1 * self.angle_error


def _grasp_attempt(controller, X_WT_target, q_nominal, start) -> _GraspAttempt:
    """SNOPT from ``start``, then the polish; the polished configuration
    is what counts (within the limits by construction): SNOPT's status only
    explains a miss (it may also stop short of certifying a good answer)."""
    controller_plant, tool = controller.plant, controller.tool_frame
    result, q = _grasp_ik(controller_plant, tool, X_WT_target, q_nominal, start)
    lower = controller_plant.GetPositionLowerLimits()
    upper = controller_plant.GetPositionUpperLimits()
    q_solution = _polish_grasp(controller_plant, tool, X_WT_target, q, lower, upper)
    context = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(context, q_solution)
    X_WT = tool.CalcPoseInWorld(context)
    position_error = float(
        np.linalg.norm(X_WT.translation() - X_WT_target.translation())
    )
    angle_error = float(
        X_WT.rotation().InvertAndCompose(X_WT_target.rotation()).ToAngleAxis().angle()
    )
    solver_note = (
        "" if result.is_success() else f" (SNOPT: {result.get_solution_result()})"
    )
    return _GraspAttempt(q_solution, position_error, angle_error, solver_note)


def reach_sphere(controller_plant, tool_frame) -> tuple[np.ndarray, float]:
    """The arm's reach sphere in W: the center p_WS (m), the origin of its
    first moving joint, and a radius (m) no configuration exceeds, the sum
    of the distances between consecutive joint origins, and from the last
    to the tool frame (at the default configuration: each is fixed)."""
    context = controller_plant.CreateDefaultContext()
    joints = [
        controller_plant.get_joint(index)
        for index in controller_plant.GetJointIndices()
        if controller_plant.get_joint(index).num_velocities() > 0
    ]
    points = [
        joint.frame_on_child().CalcPoseInWorld(context).translation()
        for joint in joints
    ]
    points.append(tool_frame.CalcPoseInWorld(context).translation())
    radius = sum(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(points))
    return points[0], radius


def _reach_note(controller, X_WT_target) -> str:
    """ " (the grasp is 1.2 m from its shoulder, beyond its reach of 0.9 m)",
    or "" within reach."""
    center, radius = reach_sphere(controller.plant, controller.tool_frame)
    distance = float(np.linalg.norm(X_WT_target.translation() - center))
    if distance <= radius:
        return ""
    return (
        f" (the grasp is {distance:.3g} m from its first joint, beyond its reach"
        f" of {radius:.3g} m)"
    )


def _grasp_ik(controller_plant, tool, X_WT_target, q_nominal, start):
    """SNOPT from ``start`` on the grasp as an exact constraint with a
    posture cost toward q_nominal, within the joint limits; (its result,
    its q)."""
    world = controller_plant.world_frame()
    ik = InverseKinematics(controller_plant, with_joint_limits=True)
    q = ik.q()
    p_target = X_WT_target.translation()
    ik.AddPositionConstraint(tool, np.zeros(3), world, p_target, p_target)
    ik.AddOrientationConstraint(
        tool, RigidTransform().rotation(), world, X_WT_target.rotation(), 0.0
    )
    prog = ik.get_mutable_prog()
    prog.AddQuadraticErrorCost(np.eye(q_nominal.size), q_nominal, q)
    prog.SetInitialGuess(q, start)
    solver = SnoptSolver()
    options = SolverOptions()
    options.SetOption(solver.solver_id(), "Major feasibility tolerance", 1e-12)
    options.SetOption(solver.solver_id(), "Major optimality tolerance", 1e-9)
    result = solver.Solve(prog, None, options)
    return result, result.GetSolution(q)


def _joints_at_limits(q, lower, upper, names, tolerance: float = 1e-6) -> str:
    """ ", with joint 7 (panda_joint7) at its upper limit 3.054 rad" (1-based,
    and the model's name), or ""."""
    pinned = [
        f"joint {index + 1} ({name}) at its {side} limit {limit:.4g} rad"
        for index, (value, low, high, name) in enumerate(
            zip(q, lower, upper, names, strict=True)
        )
        for side, limit in (("lower", low), ("upper", high))
        if abs(value - limit) <= tolerance
    ]
    return f", with {', '.join(pinned)}" if pinned else ""


def _polish_grasp(
    controller_plant, tool, X_WT_target, q, lower, upper, iterations: int = 20
):
    """Newton steps on the 6-D pose error from SNOPT's answer, kept in limits.

    The orientation constraint leaves errors near 1e-6 rad (it bounds
    1 - cos(angle)); a few minimum-norm Newton steps bring both errors to
    round-off without moving far from the posture SNOPT chose. Each step is
    projected onto the joint limits, so a grasp reachable only past a limit
    stays unreached (and is reported) instead of being met illegally.
    """
    context = controller_plant.CreateDefaultContext()
    world = controller_plant.world_frame()
    q = np.clip(q, lower, upper)
    for _ in range(iterations):
        controller_plant.SetPositions(context, q)
        X_WT = tool.CalcPoseInWorld(context)
        rotation_error = X_WT_target.rotation().multiply(X_WT.rotation().inverse())
        angle_axis = rotation_error.ToAngleAxis()
        error = np.concatenate(
            (
                angle_axis.angle() * angle_axis.axis(),
                X_WT_target.translation() - X_WT.translation(),
            )
        )
        if np.abs(error).max() < 1e-14:
            break
        J_V_WT_W = controller_plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kQDot, tool, np.zeros(3), world, world
        )
        q = np.clip(q + np.linalg.lstsq(J_V_WT_W, error, rcond=None)[0], lower, upper)
    return q


def grasp_frames(plant, object_instance, arms: list[ArmConfig]) -> list[RigidTransform]:
    """X_OG of each arm's grasp frame on the object (in the arms' order).

    Raises:
        ValueError: for a frame the object does not have, or two grasp
            frames closer than MIN_GRASP_SEPARATION.
    """
    X_OGs = []
    for arm in arms:
        if not plant.HasFrameNamed(arm.grasp_frame, object_instance):
            raise ValueError(
                f"{arm_path(arm.name)}.grasp_frame: the object has no frame"
                f" {arm.grasp_frame!r}"
            )
        frame = plant.GetFrameByName(arm.grasp_frame, object_instance)
        X_OGs.append(frame.GetFixedPoseInBodyFrame())
    for i, j in itertools.combinations(range(len(X_OGs)), 2):
        distance = np.linalg.norm(X_OGs[i].translation() - X_OGs[j].translation())
        if distance < MIN_GRASP_SEPARATION:
            first, second = arms[i], arms[j]
            raise ValueError(
                f"{arm_path(first.name)}.grasp_frame and"
                f" {arm_path(second.name)}.grasp_frame: grasp frames"
                f" {first.grasp_frame!r} and {second.grasp_frame!r} are"
                f" {distance * 100:.3g} cm apart; grasps must be at least"
                f" {MIN_GRASP_SEPARATION * 100:g} cm apart"
            )
    return X_OGs


def parse_object_model(scenario: Scenario) -> ObjectModel:
    """The object of a welded-grasp scenario read from its model alone (no
    arms, no IK): grasp frames, grasp points, true mass and inertia, the
    default gravity; X_WO at t = 0.

    Checks the object model and the grasp frames as
    ``build_cooperative_plant`` does, so a scenario can be planned (its
    zero-offset beta found) and rejected before anything is built, and a
    process without the simulation plant (``coopdrake control``) knows the
    object. Parsed once per model, grasps and mass (a sweep plans
    thousands of cases on one object).
    """
    grasps = tuple((arm.name, arm.grasp_frame) for arm in scenario.arms)
    X_OGs, mass, I_OO_O, gravity_W = _parsed_object(
        scenario.object_model,
        grasps,
        tuple(scenario.package_paths),
        scenario.object_mass,
    )
    return ObjectModel(
        scenario.X_WO.GetDeterministicValue(),
        list(X_OGs),
        mass,
        I_OO_O.copy(),
        gravity_W.copy(),
        np.array([X_OG.translation() for X_OG in X_OGs]),
    )


def object_grasp_points(scenario: Scenario) -> np.ndarray:
    """p_OGs_O (N, 3), m, read from the object model alone
    (``parse_object_model``)."""
    return parse_object_model(scenario).p_OGs_O


def object_mass(scenario: Scenario) -> float:
    """The object's true mass (kg): the model's, or ``object_mass`` when set."""
    return parse_object_model(scenario).mass


@functools.lru_cache(maxsize=32)
def _parsed_object(object_model: str, grasps: tuple, packages: tuple, mass):
    plant = MultibodyPlant(0.0)
    parser = configure_parser(Parser(plant), packages)
    instance = _add_model(parser, object_model, "object_model")
    check_model_inertias(packages, object_model, "object_model")
    body = _object_body(plant, instance, object_model)
    arms = [ArmConfig(name=name, grasp_frame=frame) for name, frame in grasps]
    X_OGs = tuple(grasp_frames(plant, instance, arms))
    true_mass, I_OO_O = _object_inertia(body, mass)
    gravity_W = np.array(plant.gravity_field().gravity_vector())
    return X_OGs, true_mass, I_OO_O, gravity_W


def build_cooperative_plant(
    builder, scenario: Scenario, controller_arms=None
) -> CooperativePlant:
    """Adds the plant, scene graph and wrist sensors of a resolved
    ``scenario`` to builder.

    The plant is ``scenario.plant_config`` (discrete at ``time_step``; SAP's
    lagged approximation for welded grasps). Each arm's default positions
    are an exact grasp configuration (IK on its true model,
    ``controller_arms``: ``make_controller_arms`` when None); the object's
    default pose is ``scenario.X_WO``, at rest. With ``object_mass`` the
    plant's defaults keep the model's mass: ``Stack.create_context`` calls
    ``CooperativePlant.set_object_inertia``.
    """
    require_resolved(scenario, "build_cooperative_plant")
    if controller_arms is None:
        controller_arms = make_controller_arms(scenario)
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    object_body, models = _add_models(plant, scenario)
    X_WO = scenario.X_WO.GetDeterministicValue()
    X_OGs = grasp_frames(plant, object_body.model_instance(), scenario.arms)
    contacts = None
    if scenario.contact is None:
        _weld_grasps(plant, models, object_body, X_OGs)
    else:
        contacts = _fingertip_contacts(X_OGs, scenario.contact, X_WO)
        X_OGs = contacts.X_OFs
        set_friction(plant, scene_graph, scenario.contact.mu)
    plant.Finalize()
    _filter_collisions(
        plant, scene_graph, models, object_body, fingertips=contacts is not None
    )
    object_mass, I_OO_O = _object_inertia(object_body, scenario.object_mass)
    plant.SetDefaultFloatingBaseBodyPose(object_body, X_WO)
    arms = [
        _add_arm_handles(
            builder,
            plant,
            scenario.arms[index],
            (model, controller_arms[index]),
            X_WO @ X_OG,
            object_body,
        )
        for index, (model, X_OG) in enumerate(zip(models, X_OGs, strict=True))
    ]
    return CooperativePlant(
        plant=plant,
        scene_graph=scene_graph,
        arms=arms,
        object_body=object_body,
        X_WO=X_WO,
        X_OGs=X_OGs,
        p_OGs_O=np.array([X_OG.translation() for X_OG in X_OGs]),
        object_mass=object_mass,
        I_OO_O=I_OO_O,
        gravity_W=np.array(plant.gravity_field().gravity_vector()),
        p_OCs_O=None if contacts is None else contacts.p_OCs_O,
        normals_O=None if contacts is None else contacts.normals_O,
    )


def _add_models(plant, scenario: Scenario):
    """The object's body and every arm's ArmModel, added to ``plant``."""
    parser = configure_parser(Parser(plant), scenario.package_paths)
    object_body = _add_object(plant, parser, scenario)
    models = [
        _add_arm_model(
            plant, parser, scenario, index, arm.X_WA.GetDeterministicValue(), True
        )
        for index, arm in enumerate(scenario.arms)
    ]
    return object_body, models


def _add_object(plant, parser, scenario: Scenario):
    """The object's one body, its model instance renamed ``object``."""
    instance = _add_model(parser, scenario.object_model, "object_model")
    body = _object_body(plant, instance, scenario.object_model)
    plant.RenameModelInstance(instance, "object")
    return body


def _object_body(plant, instance, url: str):
    """The one body of the object's model instance; ValueError otherwise."""
    bodies = plant.GetBodyIndices(instance)
    if len(bodies) != 1:
        raise ValueError(f"object_model must hold one body, {url} has {len(bodies)}")
    return plant.get_body(bodies[0])


def _weld_grasps(plant, models, object_body, X_OGs) -> None:
    """Each tool frame welded to its grasp frame by a SAP weld constraint."""
    for model, X_OG in zip(models, X_OGs, strict=True):
        tool = model.tool_frame
        plant.AddWeldConstraint(
            tool.body(), tool.GetFixedPoseInBodyFrame(), object_body, X_OG
        )


@dataclass
class FingertipContacts:
    """Point-contact grasps, from the object's contact frames (origin on the
    face, z along its inner normal): the contact points p_OCs_O (N, 3, m),
    the inner unit normals normals_O (N, 3) and the fingertip centers'
    targets X_OFs (one radius outside, the tool aligned with W at the initial
    pose: a point contact carries no torque, so a turned object leaves the
    fingers as they were)."""

    p_OCs_O: np.ndarray
    normals_O: np.ndarray
    X_OFs: list[RigidTransform]


def _fingertip_contacts(X_OCs, contact, X_WO: RigidTransform) -> FingertipContacts:
    """The contacts of frames X_OCs for ``contact`` (its fingertip radius),
    the object at X_WO."""
    p_OCs_O = np.array([X_OC.translation() for X_OC in X_OCs])
    normals_O = np.array([X_OC.rotation().matrix()[:, 2] for X_OC in X_OCs])
    radius, R_OW = contact.fingertip_radius, X_WO.rotation().inverse()
    X_OFs = [
        RigidTransform(R_OW, p_OC - radius * normal)
        for p_OC, normal in zip(p_OCs_O, normals_O, strict=True)
    ]
    return FingertipContacts(p_OCs_O, normals_O, X_OFs)


def _object_inertia(object_body, mass) -> tuple[float, np.ndarray]:
    """The object's true mass (kg) and rotational inertia I_OO_O (kg m^2):
    the model's, both scaled to ``mass`` (kg) when it is not None.

    Raises:
        ValueError: when the body frame is not at the center of mass.
    """
    inertia = object_body.default_spatial_inertia()
    if np.linalg.norm(inertia.get_com()) > 1e-9:
        raise ValueError(
            f"object_model: the body frame must be at the center of mass, it is"
            f" {inertia.get_com().tolist()} m away"
        )
    mass_scale = 1.0 if mass is None else mass / inertia.get_mass()
    return (
        inertia.get_mass() * mass_scale,
        inertia.CalcRotationalInertia().CopyToFullMatrix3() * mass_scale,
    )


def _add_arm_handles(builder, plant, config_arm, models, X_WG, object_body):
    """One arm's grasp configuration q0 (set as the plant's default) on its
    true controller plant and its ``<arm>.wrist_sensor``, as ArmHandles
    (``models``: its ArmModel in the plant and its ControllerArm)."""
    model, controller = models
    q0, position_error, angle_error = solve_grasp_configuration(
        controller, X_WG, config_arm.q_nominal, arm_path(config_arm.name)
    )
    plant.SetDefaultPositions(model.instance, q0)
    tool_frame = model.tool_frame
    sensor = builder.AddNamedSystem(
        f"{config_arm.name}.wrist_sensor",
        GraspWrenchSensor(plant, model.sensor_joint, tool_frame, object_body),
    )
    builder.Connect(
        plant.get_reaction_forces_output_port(),
        sensor.get_input_port_reaction_forces(),
    )
    builder.Connect(
        plant.get_body_poses_output_port(), sensor.get_input_port_body_poses()
    )
    return ArmHandles(
        name=config_arm.name,
        model_instance=model.instance,
        controller_plant=controller.plant,
        controller_tool_frame=controller.tool_frame,
        tool_frame=tool_frame,
        q0=q0,
        grasp_error_m=position_error,
        grasp_error_rad=angle_error,
        sensor=sensor,
    )


def set_friction(plant, scene_graph, mu: float) -> None:
    """Coulomb friction mu (static = dynamic) on every proximity geometry of
    ``plant``; Drake combines two equal coefficients into the same one."""
    inspector = scene_graph.model_inspector()
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        if inspector.GetOwningSourceName(geometry_id) != plant.get_name():
            continue
        properties = ProximityProperties(inspector.GetProximityProperties(geometry_id))
        properties.UpdateProperty(
            "material", "coulomb_friction", CoulombFriction(mu, mu)
        )
        scene_graph.AssignRole(
            plant.get_source_id(), geometry_id, properties, RoleAssign.kReplace
        )


def _filter_collisions(plant, scene_graph, models, object_body, *, fingertips):
    """No collisions within an arm, nor between the object and the arm's
    bodies, except those that may touch it: ``object_contact_bodies`` when
    the scenario names them, else none for a welded grasp (the tool is
    there by design) and the tool's body for a fingertip. Arm-arm contact
    stays."""
    manager = scene_graph.collision_filter_manager()
    object_geometry = plant.CollectRegisteredGeometries([object_body])
    for model in models:
        manager.Apply(
            CollisionFilterDeclaration().ExcludeWithin(
                plant.CollectRegisteredGeometries(model.bodies)
            )
        )
        touching = model.contact_bodies or (
            [model.tool_frame.body()] if fingertips else []
        )
        kept = {body.index() for body in touching}
        filtered = [body for body in model.bodies if body.index() not in kept]
        manager.Apply(
            CollisionFilterDeclaration().ExcludeBetween(
                plant.CollectRegisteredGeometries(filtered), object_geometry
            )
        )


def holding_torques(arm: ArmHandles, q, h_O, R_WO) -> np.ndarray:
    """Joint torques (N·m) that hold arm at q while it applies h_O to the object.

    tau = -tau_g(q) + J_T(q)^T h_W: gravity compensation of the arm (its
    sensor and gripper included) plus the static torque of the wrench
    h_O = (f; t) at T, expressed in O, rotated into W by R_WO.
    """
    plant = arm.controller_plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    world = plant.world_frame()
    J_V_WT_W = plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        arm.controller_tool_frame,
        np.zeros(3),
        world,
        world,
    )
    return -plant.CalcGravityGeneralizedForces(context) + J_V_WT_W.T @ (
        rotated_to_drake_order(R_WO, h_O)
    )
