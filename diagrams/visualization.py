"""Meshcat on localhost, and offline replays of a simulation.

``Meshcat.StaticHtml()`` returns a self-contained page (no external scripts),
so a recorded run can be replayed without a server or network.
"""

from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)

from coopdrake.diagrams.files import write_text


def start_meshcat() -> Meshcat:
    """A Meshcat server on localhost (the machines have no other network)."""
    return Meshcat(MeshcatParams(host="localhost"))


def add_recording_visualizer(builder, scene_graph, meshcat: Meshcat):
    """Adds an illustration-role MeshcatVisualizer publishing at 32 Hz."""
    params = MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / 32)
    return MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)


def write_replay(visualizer, meshcat: Meshcat, path) -> Path:
    """Publishes the visualizer's recording and writes it as one HTML file
    (atomically)."""
    visualizer.StopRecording()
    visualizer.PublishRecording()
    path = Path(path)
    write_text(path, meshcat.StaticHtml())
    return path


#: Direction from the scene toward the camera of the three-quarter view: in
#: front of the arms (+x), to one side (-y) and above (+z), so that no arm
#: hides another and the object shows its length.
THREE_QUARTER_DIRECTION = np.array([1.0, -0.7, 0.6])


def set_three_quarter_view(meshcat: Meshcat, p_WPs_W) -> None:
    """Points the camera at the centre of points p_WPs_W (K, 3), m, from the
    three-quarter direction, far enough to frame them all."""
    points = np.asarray(p_WPs_W, dtype=float)
    target = 0.5 * (points.min(axis=0) + points.max(axis=0))
    extent = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    direction = THREE_QUARTER_DIRECTION / np.linalg.norm(THREE_QUARTER_DIRECTION)
    meshcat.SetCameraPose(target + (extent + 0.6) * direction, target)
