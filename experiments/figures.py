"""Matplotlib for the application's plots: its Agg backend (no display),
and figures saved whole or not at all."""

from pathlib import Path

from coopdrake.experiments.outputs import atomic_write


def pyplot():
    """matplotlib.pyplot on the Agg backend (imported on first use: the
    commands that plot nothing never load matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    return plt


def write_figure(plt, figure, path: Path, *, dpi: int = 100) -> None:
    """Lays ``figure`` out (a measured layout: tick labels' widths follow the
    data), writes it to ``path`` as PNG and closes it."""
    figure.tight_layout()
    figure.savefig(path, dpi=dpi, format="png")
    plt.close(figure)


def save_figure(plt, figure, path: Path, *, dpi: int = 100) -> Path:
    """``write_figure`` to ``path`` atomically (whole or not at all)."""
    atomic_write(path, lambda temporary: write_figure(plt, figure, temporary, dpi=dpi))
    return path
