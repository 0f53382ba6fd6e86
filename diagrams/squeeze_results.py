"""Checks, summary, columns and plot of a point-contact (squeeze) case.

Notation: O object frame, N_i the inner normal of face i (in O), F_i the
fingertip centers; forces in N, lengths in m.

- Slip of contact i: the tangential drift of its fingertip on the face since
  the grasp (the end of the handover), |P_i (p_OF_i(t) - p_OF_i(t_grasp))|
  with P_i = I - N_i N_i^T. For a sphere on a flat face it is the contact
  point's drift.
- Friction usage: |f_t| / (mu f_n) with the plant's mu, over the samples
  after the grasp where the fingertip presses (f_n > CONTACT_FORCE_N).
"""

import numpy as np

from coopdrake.diagrams.checks import Check, non_finite_count, position_errors
from coopdrake.diagrams.squeeze_stack import check_holdable

#: A fingertip presses on its face when its normal force exceeds this (N).
CONTACT_FORCE_N = 0.5


def slips(log: dict, normals_O, after) -> np.ndarray:
    """Slip (T, N) of each contact (m), from the first sample in ``after``."""
    tips = log["contact.fingertip_positions"].reshape(len(log["time"]), -1, 3)
    start = int(np.argmax(after))
    drift = tips - tips[start]
    normals = np.asarray(normals_O)
    tangential = drift - np.einsum("tij,ij->ti", drift, normals)[..., None] * normals
    result = np.linalg.norm(tangential, axis=2)
    result[~after] = 0.0
    return result


def friction_usage(log: dict, mu: float, after) -> np.ndarray:
    """Largest |f_t| / (mu f_n) of each contact while it presses (nan if never)."""
    normal = log["contact.normal_forces"]
    tangential = log["contact.tangential_forces"]
    pressing = (normal > CONTACT_FORCE_N) & after[:, None]
    usage = np.where(pressing, tangential / (mu * np.maximum(normal, 1e-12)), 0.0)
    return np.where(pressing.any(axis=0), usage.max(axis=0), np.nan)


def squeeze_summary(stack, log: dict, windows) -> tuple[list[Check], dict]:
    """The squeeze case's checks and its summary fields (module docstring)."""
    scenario, cooperative = stack.scenario, stack.cooperative
    contact = scenario.contact
    normals = cooperative.normals_O
    count = len(normals)
    after_grasp = windows.stepped & (log["time"] >= contact.handover_s)
    slip = slips(log, normals, after_grasp)
    rest = windows.at_rest
    allocated = log["allocated_forces"][rest].mean(axis=0).reshape(count, 3)
    desired_normal = np.einsum("ij,ij->i", allocated, normals)
    measured_normal = log["contact.normal_forces"][rest].mean(axis=0)
    hold = log["hold_forces"][rest].mean(axis=0).reshape(count, 3)
    usage = friction_usage(log, contact.mu, after_grasp)
    checks = [
        Check("finite", non_finite_count(log), 0),
        Check("held.max_slip_m", float(slip.max()), contact.slip_limit_m),
        Check(
            "held.object_position_error_m",
            float(position_errors(log)[windows.stepped].max()),
            scenario.checks.position_error_m,
        ),
    ]
    for index in range(count):
        error = abs(measured_normal[index] - desired_normal[index]) / max(
            desired_normal[index], 1e-9
        )
        checks.append(
            Check(
                f"contact{index + 1}.normal_force_rel_error",
                float(error),
                contact.normal_force_tolerance,
            )
        )
    fields = {
        "method": contact.method,
        "mu": contact.mu,
        "allocator_mu": contact.believed_mu,
        "hold_margin": contact.hold_margin,
        "max_slip_m": float(slip.max()),
        "squeeze_N": float(np.einsum("ij,ij->", hold, normals)),
        "least_squeeze_by_method_N": check_holdable(scenario, cooperative),
        "contacts": [
            {
                "desired_normal_N": float(desired_normal[i]),
                "measured_normal_N": float(measured_normal[i]),
                "max_slip_m": float(slip[:, i].max()),
                "max_friction_usage": None if np.isnan(usage[i]) else float(usage[i]),
            }
            for i in range(count)
        ],
    }
    return checks, fields


def squeeze_columns(stack) -> dict:
    """Column names with units and frames of the squeeze stack's logs."""
    arms = stack.cooperative.arms
    count = len(arms)
    xyz = "xyz"

    def per_contact(what: str, unit: str) -> list[str]:
        return [
            f"contact{i + 1}.{what}_{c} ({unit}, in O)"
            for i in range(count)
            for c in xyz
        ]

    pose = [f"q_WO_{c} (quaternion)" for c in "wxyz"] + [
        f"p_WO_{c} (m, in W)" for c in xyz
    ]
    columns = {
        "time": ["t (s)"],
        "desired_object_wrench": [
            f"{axis} ({unit}, at O, in O)"
            for axis, unit in zip(
                ("f_x", "f_y", "f_z", "t_x", "t_y", "t_z"),
                ["N"] * 3 + ["N·m"] * 3,
                strict=True,
            )
        ],
        "allocated_forces": per_contact("f", "N"),
        "hold_forces": per_contact("f_hold", "N"),
        "allocator.feasible": ["feasible (0/1)"],
        "object.state": pose
        + [f"w_WO_{c} (rad/s, in W)" for c in xyz]
        + [f"v_WO_{c} (m/s, in W)" for c in xyz],
        "object.desired_pose": pose,
        "contact.forces": per_contact("f", "N"),
        "contact.normal_forces": [f"contact{i + 1}.f_n (N)" for i in range(count)],
        "contact.tangential_forces": [
            f"contact{i + 1}.|f_t| (N)" for i in range(count)
        ],
        "contact.fingertip_positions": per_contact("p_OF", "m"),
    }
    for arm in arms:
        joints = range(1, arm.num_joints + 1)
        columns[f"{arm.name}.state"] = [f"q{j} (rad)" for j in joints] + [
            f"v{j} (rad/s)" for j in joints
        ]
        columns[f"{arm.name}.desired_wrench"] = [
            f"{axis} ({unit}, at the fingertip, in O)"
            for axis, unit in zip(
                ("f_x", "f_y", "f_z", "t_x", "t_y", "t_z"),
                ["N"] * 3 + ["N·m"] * 3,
                strict=True,
            )
        ]
        columns[f"{arm.name}.joint_torques"] = [f"tau{j} (N·m)" for j in joints]
        columns[f"{arm.name}.torque_saturated"] = [f"clipped{j} (0/1)" for j in joints]
    return columns


def plot_squeeze(result, path, stack) -> None:
    """Rows: desired vs measured normal force, friction usage with the 1.0
    line, slip (mm); one column per contact."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    log = result.log
    scenario = stack.scenario
    contact = scenario.contact
    normals = stack.cooperative.normals_O
    count = len(normals)
    times = log["time"]
    stepped = times >= scenario.time_step * (1.0 - 1e-9)
    after = stepped & (times >= contact.handover_s)
    allocated = log["allocated_forces"].reshape(len(times), count, 3)
    slip = slips(log, normals, after)
    figure, axes = plt.subplots(3, count, figsize=(5 * count, 8), sharex=True)
    for i in range(count):
        ax = axes[0, i]
        ax.plot(
            times[stepped], log["contact.normal_forces"][stepped, i], label="measured"
        )
        ax.plot(times, allocated[:, i] @ normals[i], "--", label="allocated")
        ax.set_title(f"contact {i + 1}: normal force")
        ax.set_ylabel("f_n (N)")
        ax.legend(loc="best", fontsize=8)
        normal = log["contact.normal_forces"][:, i]
        usage = np.where(
            normal > CONTACT_FORCE_N,
            log["contact.tangential_forces"][:, i]
            / (contact.mu * np.maximum(normal, 1e-12)),
            np.nan,
        )
        ax = axes[1, i]
        ax.plot(times[stepped], usage[stepped])
        ax.axhline(1.0, color="red", lw=0.8)
        ax.set_ylabel("|f_t| / (mu f_n)")
        ax.set_ylim(0.0, 1.2)
        ax = axes[2, i]
        ax.plot(times, 1000.0 * slip[:, i])
        ax.axhline(1000.0 * contact.slip_limit_m, color="red", lw=0.8)
        ax.set_ylabel("slip (mm)")
        ax.set_xlabel("time (s)")
        for row in range(3):
            axes[row, i].grid(True, alpha=0.3)
    figure.suptitle(
        f"{result.name}: {contact.method}, hold margin {contact.hold_margin:g},"
        f" mu {contact.mu:g} (allocator {contact.believed_mu:g})"
    )
    figure.tight_layout()
    figure.savefig(path, dpi=110, format="png")
    plt.close(figure)
