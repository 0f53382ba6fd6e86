"""Graph exports of diagrams: always a .dot file, an .svg when Graphviz is found.

Graphviz's ``dot`` program is not on every machine (``apt-get install
graphviz``); without it the .dot file is still written, with a note on how to
render it.
"""

import shutil
import subprocess
from pathlib import Path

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
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    dot_path = stem.with_suffix(".dot")
    svg_path = stem.with_suffix(".svg")
    options = {} if max_depth is None else {"max_depth": max_depth}
    dot_path.write_text(system.GetGraphvizString(**options))
    renderer = shutil.which("dot")
    if renderer is not None:
        result = subprocess.run(
            [renderer, "-Tsvg", str(dot_path), "-o", str(svg_path)],
            capture_output=True,
            text=True,
        )
        if result.returncode == 0:
            return {"dot": dot_path, "svg": svg_path, "note": None}
    note = RENDER_NOTE.format(dot=dot_path, svg=svg_path)
    if renderer is None:
        note = f"Graphviz's dot is not installed; {note}"
    return {"dot": dot_path, "svg": None, "note": note}
