"""ContactForceSensor: each fingertip's force on the object, from ContactResults.

Notation:
    O    object frame (center of mass); W world.
    F_i  fingertip i: the center of its sphere, on the tool body B_i.
    N_i  the inner unit normal of the face fingertip i touches, in O.
    Forces in N; positions in m.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.argument_checks import as_float_array, as_points


def split_force(f_O, N_O) -> tuple[float, float]:
    """(f . N, |f - (f . N) N|): normal and tangential parts of a force, N."""
    normal = float(f_O @ N_O)
    return normal, float(np.linalg.norm(f_O - normal * N_O))


def forces_on_object_O(pairs, object_index: int, slots: dict, R_WO) -> np.ndarray:
    """Each fingertip's force on the object, (N, 3), N, expressed in O.

    Args:
        pairs: (body A index, body B index, f_B_W) per point contact, with
            f_B_W the force on body B in W (Drake's ``contact_force()``).
        object_index: the object's body index.
        slots: fingertip body index -> its row (contacts between other
            bodies are ignored).
        R_WO: the object's orientation in W.
    """
    forces_W = np.zeros((len(slots), 3))
    for a, b, f_B_W in pairs:
        # f_B_W acts on body B; the object gets -f_B_W when it is body A.
        if b == object_index and a in slots:
            forces_W[slots[a]] += f_B_W
        elif a == object_index and b in slots:
            forces_W[slots[b]] -= f_B_W
    return forces_W @ np.asarray(R_WO)  # rows f_W^T R_WO = (R_OW f_W)^T


class ContactForceSensor(LeafSystem):
    """Contact forces per fingertip-object pair, split at the face normal.

    .. pydrake_system::

        name: ContactForceSensor
        input_ports:
        - contact_results
        - body_poses
        output_ports:
        - contact_forces
        - normal_forces
        - tangential_forces
        - fingertip_positions

    - ``contact_results``: the plant's ContactResults (point contacts).
    - ``body_poses``: the plant's body poses.
    - ``contact_forces`` (3N): the force fingertip i applies to the object,
      the sum over its contact points, in O, N.
    - ``normal_forces`` (N): f_i . N_i (> 0 pushing), N.
    - ``tangential_forces`` (N): |f_i - (f_i . N_i) N_i|, N.
    - ``fingertip_positions`` (3N): p_OF_i, each fingertip's center in O, m
      (its tangential drift is the contact's slip on the face).

    Drake's ContactResults are empty before the plant's first step.

    Args:
        plant: the finalized simulation plant.
        object_body: the object's body.
        fingertip_bodies: the tool body of each fingertip.
        p_BF_Bs: each fingertip center in its body frame, (N, 3), m.
        normals_O: the inner face normals N_i, (N, 3), in O.
    """

    def __init__(self, plant, object_body, fingertip_bodies, p_BF_Bs, normals_O):
        super().__init__()
        count = len(fingertip_bodies)
        self._object = int(object_body.index())
        self._fingertips = [int(body.index()) for body in fingertip_bodies]
        self._slot = {index: slot for slot, index in enumerate(self._fingertips)}
        self._p_BF_Bs = as_float_array(p_BF_Bs, "p_BF_Bs").reshape(count, 3)
        normals = as_points(normals_O, "normals_O", min_count=1)
        self._normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate()
        )
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        reads = {self._contact_results.ticket(), self._body_poses.ticket()}
        self._contact_forces = self.DeclareVectorOutputPort(
            "contact_forces",
            3 * count,
            self._calc_contact_forces,
            prerequisites_of_calc=reads,
        )
        split = {self._contact_forces.cache_entry().ticket()}
        self._normal_forces = self.DeclareVectorOutputPort(
            "normal_forces",
            count,
            lambda context, output: output.set_value(self._split(context)[0]),
            prerequisites_of_calc=split,
        )
        self._tangential_forces = self.DeclareVectorOutputPort(
            "tangential_forces",
            count,
            lambda context, output: output.set_value(self._split(context)[1]),
            prerequisites_of_calc=split,
        )
        self._fingertip_positions = self.DeclareVectorOutputPort(
            "fingertip_positions",
            3 * count,
            self._calc_fingertip_positions,
            prerequisites_of_calc={self._body_poses.ticket()},
        )

    def get_input_port_contact_results(self):
        return self._contact_results

    def get_input_port_body_poses(self):
        return self._body_poses

    def get_output_port_contact_forces(self):
        return self._contact_forces

    def get_output_port_normal_forces(self):
        return self._normal_forces

    def get_output_port_tangential_forces(self):
        return self._tangential_forces

    def get_output_port_fingertip_positions(self):
        return self._fingertip_positions

    def _calc_contact_forces(self, context, output: BasicVector):
        results = self._contact_results.Eval(context)
        pairs = [
            (int(info.bodyA_index()), int(info.bodyB_index()), info.contact_force())
            for info in map(
                results.point_pair_contact_info,
                range(results.num_point_pair_contacts()),
            )
        ]
        R_WO = self._body_poses.Eval(context)[self._object].rotation().matrix()
        output.set_value(
            forces_on_object_O(pairs, self._object, self._slot, R_WO).ravel()
        )

    def _split(self, context):
        forces = self._contact_forces.Eval(context).reshape(-1, 3)
        parts = np.array(
            [split_force(f, n) for f, n in zip(forces, self._normals, strict=True)]
        )
        return parts[:, 0], parts[:, 1]

    def _calc_fingertip_positions(self, context, output: BasicVector):
        poses = self._body_poses.Eval(context)
        X_OW = poses[self._object].inverse()
        output.set_value(
            np.concatenate(
                [
                    X_OW @ (poses[index] @ p_BF)
                    for index, p_BF in zip(self._fingertips, self._p_BF_Bs, strict=True)
                ]
            )
        )
