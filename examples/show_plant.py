"""Builds the cooperative plant, holds the beam for 1 s, and writes a check.

Both arms are held at their inverse-kinematics grasp configuration by joint
PD plus gravity compensation and the static share (beta = (0.5, 0.5)) of the
beam's weight, fed forward through J^T. Writes into DIR:

- plant.html: Meshcat replay (self-contained, offline);
- plant_diagram.svg (and .dot): the diagram graph;
- plant_check.json: grasp_error_m, grasp_error_rad (initial configuration),
  beam_drift_m (largest over the hold), beam_mass_kg, measured_wrenches (per
  arm, (f; t) applied to the beam at its grasp, in the beam frame, mean over
  the last 0.2 s), real_time_factor.

Run: python examples/show_plant.py --out DIR
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from coopdrake.diagrams.graphviz import export_graph
from coopdrake.diagrams.joint_hold import build_joint_hold_diagram
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import Scenario
from coopdrake.diagrams.visualization import start_meshcat, write_replay

HOLD_SECONDS = 1.0
AVERAGE_SECONDS = 0.2
SAMPLE_PERIOD = 0.01


def run(out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)  # fail before any work
    meshcat = start_meshcat()
    hold = build_joint_hold_diagram(resolve_scenario(Scenario()), meshcat=meshcat)
    cooperative = hold.cooperative
    plant = cooperative.plant
    simulator = Simulator(hold.diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    hold.visualizer.StartRecording()

    times, positions, wrenches = [], [], []
    start = time.perf_counter()
    for now in np.arange(0.0, HOLD_SECONDS + 1e-9, SAMPLE_PERIOD):
        simulator.AdvanceTo(now)
        times.append(now)
        pose = plant.EvalBodyPoseInWorld(plant_context, cooperative.object_body)
        positions.append(pose.translation().copy())
        wrenches.append(
            [
                hold.diagram.GetOutputPort(f"{arm.name}.measured_wrench").Eval(context)
                for arm in cooperative.arms
            ]
        )
    wall = time.perf_counter() - start

    times = np.array(times)
    drift = np.linalg.norm(np.array(positions) - cooperative.X_WO.translation(), axis=1)
    last = times >= HOLD_SECONDS - AVERAGE_SECONDS - 1e-9
    measured = np.array(wrenches)[last].mean(axis=0)
    write_replay(hold.visualizer, meshcat, out / "plant.html")
    graph = export_graph(hold.diagram, out / "plant_diagram", max_depth=1)
    check = {
        "grasp_error_m": max(arm.grasp_error_m for arm in cooperative.arms),
        "grasp_error_rad": max(arm.grasp_error_rad for arm in cooperative.arms),
        "beam_drift_m": float(drift.max()),
        "beam_mass_kg": cooperative.object_mass,
        "measured_wrenches": measured.round(6).tolist(),
        "real_time_factor": HOLD_SECONDS / wall,
    }
    (out / "plant_check.json").write_text(json.dumps(check, indent=2) + "\n")
    if graph["note"]:
        print(graph["note"])
    return check


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    arguments = parser.parse_args(argv)
    try:
        check = run(arguments.out)
    except (OSError, ValueError) as error:
        print(f"show_plant: error: {error}", file=sys.stderr)
        return 2
    for key, value in check.items():
        print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
