"""Graph exports of diagrams: always a .dot file, an .svg when Graphviz is found.

Graphviz's ``dot`` program is not on every machine (``apt-get install
graphviz``); without it the .dot file is still written, with a note on how to
render it.
"""

import html
import shutil
import subprocess
from pathlib import Path

from pydrake.systems.framework import InputPortIndex, OutputPortIndex

from coopdrake.diagrams.files import atomic_write, write_text

RENDER_NOTE = "render it with: dot -Tsvg {dot} -o {svg} (Graphviz)"


def export_graph(system, path_stem, *, max_depth: int | None = None) -> dict:
    """Writes ``<path_stem>.dot`` and, if ``dot`` is installed, ``.svg``.

    Args:
        system: a Drake System (usually a Diagram).
        path_stem: output path without suffix.
        max_depth: how many levels of nested diagrams to expand (None: all).

    Returns:
        {"dot": Path, "svg": Path or None, "note": str or None}; the note
        says how to render the graph when no SVG could be made.
    """
    options = {} if max_depth is None else {"max_depth": max_depth}
    return write_graph(system.GetGraphvizString(**options), Path(path_stem))


class _RenderError(Exception):
    """Graphviz's dot failed on a graph."""


def _render(renderer: str, dot_path: Path, svg_path: Path) -> None:
    result = subprocess.run(
        [renderer, "-Tsvg", str(dot_path), "-o", str(svg_path)],
        capture_output=True,
        text=True,
    )
    if result.returncode != 0:
        raise _RenderError(result.stderr)


def write_graph(dot_text: str, stem: Path) -> dict:
    stem.parent.mkdir(parents=True, exist_ok=True)
    dot_path = stem.with_suffix(".dot")
    svg_path = stem.with_suffix(".svg")
    write_text(dot_path, dot_text)
    renderer = shutil.which("dot")
    if renderer is not None:
        try:
            atomic_write(svg_path, lambda path: _render(renderer, dot_path, path))
            return {"dot": dot_path, "svg": svg_path, "note": None}
        except _RenderError:
            pass
    note = RENDER_NOTE.format(dot=dot_path, svg=svg_path)
    if renderer is None:
        note = f"Graphviz's dot is not installed; {note}"
    return {"dot": dot_path, "svg": None, "note": note}


#: System types left out of the control graph: signal logging, visualization
#: and the geometry engine, none of which is part of the control loop.
NOT_CONTROL = ("VectorLogSink", "MeshcatVisualizer", "SceneGraph")


def _is_control(system) -> bool:
    kind = type(system).__name__
    return not any(hidden in kind for hidden in NOT_CONTROL)


def _node_label(name: str, inputs: list, outputs: list) -> str:
    """An HTML-like table: the name on top, inputs left, outputs right."""
    rows = [f'<TR><TD COLSPAN="2"><B>{html.escape(name)}</B></TD></TR>']
    for row in range(max(len(inputs), len(outputs))):
        cells = []
        for ports, side, align in ((inputs, "i", "LEFT"), (outputs, "o", "RIGHT")):
            if row < len(ports):
                index, port = ports[row]
                cells.append(
                    f'<TD PORT="{side}{index}" ALIGN="{align}">{html.escape(port)}</TD>'
                )
            else:
                cells.append("<TD></TD>")
        rows.append(f"<TR>{''.join(cells)}</TR>")
    return (
        '<<TABLE BORDER="0" CELLBORDER="1" CELLSPACING="0" CELLPADDING="3">'
        + "".join(rows)
        + "</TABLE>>"
    )


def control_graph_dot(diagram, boundary_outputs=()) -> str:
    """DOT text of ``diagram``'s control architecture, one level deep.

    Every subsystem but loggers, visualizers and the scene graph, and of each
    only the ports connected to another shown subsystem: the control loop as
    a block diagram (object trajectory -> inverse dynamics -> allocator ->
    impedance controllers). The diagram's exported inputs are one node,
    ``inputs``; the exported outputs named in ``boundary_outputs`` another,
    ``outputs`` (the control diagram's joint torques, say).
    """
    edges, used_inputs, used_outputs = [], {}, {}

    def connect(source: str, output: int, sink: str, input_: int) -> None:
        used_outputs.setdefault(source, set()).add(output)
        used_inputs.setdefault(sink, set()).add(input_)
        edges.append((source, output, sink, input_))

    for (sink, input_index), (source, output_index) in diagram.connection_map().items():
        if _is_control(sink) and _is_control(source):
            connect(
                source.get_name(), int(output_index), sink.get_name(), int(input_index)
            )
    boundary = _boundary_nodes(diagram, boundary_outputs, connect)
    lines = [
        f'digraph "{diagram.get_name()}_control" {{',
        "  rankdir=LR; node [shape=plain, fontsize=10];",
        *boundary,
    ]
    for system in diagram.GetSystems():
        name = system.get_name()
        if not _is_control(system) or (
            name not in used_inputs and name not in used_outputs
        ):
            continue
        inputs = [
            (index, system.get_input_port(index).get_name())
            for index in sorted(used_inputs.get(name, ()))
        ]
        outputs = [
            (index, system.get_output_port(index).get_name())
            for index in sorted(used_outputs.get(name, ()))
        ]
        lines.append(f'  "{name}" [label={_node_label(name, inputs, outputs)}];')
    for source, output_index, sink, input_index in edges:
        lines.append(f'  "{source}":o{output_index}:e -> "{sink}":i{input_index}:w;')
    lines.append("}")
    return "\n".join(lines) + "\n"


def _boundary_nodes(diagram, boundary_outputs, connect) -> list[str]:
    """The ``inputs`` and ``outputs`` nodes of ``control_graph_dot`` (DOT
    lines), their edges given to ``connect``."""
    lines = []
    inputs = []
    for index in range(diagram.num_input_ports()):
        inputs.append((index, diagram.get_input_port(index).get_name()))
        for sink, input_index in diagram.GetInputPortLocators(InputPortIndex(index)):
            connect("inputs", index, sink.get_name(), int(input_index))
    if inputs:
        lines.append(f'  "inputs" [label={_node_label("inputs", [], inputs)}];')
    outputs = []
    for index, name in enumerate(boundary_outputs):
        port = diagram.GetOutputPort(name)
        source, output_index = diagram.get_output_port_locator(
            OutputPortIndex(port.get_index())
        )
        outputs.append((index, name))
        connect(source.get_name(), int(output_index), "outputs", index)
    if outputs:
        lines.append(f'  "outputs" [label={_node_label("outputs", outputs, [])}];')
    return lines


def export_control_graph(diagram, path_stem, boundary_outputs=()) -> dict:
    """Writes ``control_graph_dot(diagram, boundary_outputs)`` as .dot and,
    with Graphviz, .svg.

    Returns the same dict as ``export_graph``.
    """
    return write_graph(control_graph_dot(diagram, boundary_outputs), Path(path_stem))
