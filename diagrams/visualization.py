"""Meshcat on localhost, and offline replays of a simulation.

``Meshcat.StaticHtml()`` returns a self-contained page (no external scripts),
so a recorded run can be replayed without a server or network.
"""

from pathlib import Path

from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)


def start_meshcat() -> Meshcat:
    """A Meshcat server on localhost (the machines have no other network)."""
    return Meshcat(MeshcatParams(host="localhost"))


def add_recording_visualizer(builder, scene_graph, meshcat: Meshcat):
    """Adds an illustration-role MeshcatVisualizer publishing at 32 Hz."""
    params = MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / 32)
    return MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)


def write_replay(visualizer, meshcat: Meshcat, path) -> Path:
    """Publishes the visualizer's recording and writes it as one HTML file."""
    visualizer.StopRecording()
    visualizer.PublishRecording()
    path = Path(path)
    path.write_text(meshcat.StaticHtml())
    return path
