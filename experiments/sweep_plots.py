"""Plots of a sweep: measured - desired f_z and t_x of each arm at rest.

For each grid parameter, one figure with every case's errors against that
parameter's value (values that are lists, such as beta, are shown as
categories); with random draws, box plots of the same errors over the draws
of each grid point. Units: N and N·m.
"""

import json
from pathlib import Path

from coopdrake.experiments.figures import pyplot, save_figure

AXES = ((2, "f_z error (N)"), (3, "t_x error (N·m)"))


def rest_errors(record: dict) -> dict:
    """{arm name: (f_z error, t_x error)} of a finished case, measured - desired."""
    return {
        arm["name"]: tuple(arm["measured"][i] - arm["desired"][i] for i, _ in AXES)
        for arm in record["summary"]["arms"]
    }


def _label(value) -> str:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f"{value:g}"
    return value if isinstance(value, str) else json.dumps(value)


def plot_sweep(sweep, records: list[dict], folder: Path) -> list[Path]:
    """Writes the sweep's figures into ``folder``; returns their paths."""
    finished = [record for record in records if record["summary"]]
    if not finished:
        return []
    folder.mkdir(parents=True, exist_ok=True)
    errors = [rest_errors(record) for record in finished]
    written = [
        _plot_grid_path(sweep, finished, errors, path, folder)
        for path in sweep.grid_paths
    ]
    if sweep.random_paths:
        written.append(_plot_random_draws(sweep, finished, errors, folder))
    return written


def _plot_grid_path(sweep, finished, errors, path: str, folder: Path) -> Path:
    """Every case's errors against the value of grid parameter ``path``."""
    plt = pyplot()
    arms = list(errors[0])
    labels = list(dict.fromkeys(_label(r["values"][path]) for r in finished))
    figure, axes = plt.subplots(
        len(AXES), len(arms), figsize=(4.5 * len(arms), 6), squeeze=False
    )
    for column, arm in enumerate(arms):
        for row, (_, name) in enumerate(AXES):
            ax = axes[row, column]
            x = [labels.index(_label(r["values"][path])) for r in finished]
            ax.plot(x, [error[arm][row] for error in errors], "o", alpha=0.7)
            ax.set_xticks(range(len(labels)), labels, rotation=30, fontsize=8)
            ax.set_title(f"{arm}: {name}")
            ax.set_ylabel(name)
            ax.axhline(0.0, color="gray", lw=0.8)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel(path)
    figure.suptitle(f"{sweep.command} sweep: measured - desired at rest vs {path}")
    return save_figure(plt, figure, folder / f"grid_{path.replace('.', '_')}.png")


def _plot_random_draws(sweep, finished, errors, folder: Path) -> Path:
    """Box plots of the errors over the random draws of each grid point."""
    plt = pyplot()
    arms = list(errors[0])
    groups = {}
    for record, error in zip(finished, errors, strict=True):
        key = ", ".join(_label(record["values"][p]) for p in sweep.grid_paths)
        groups.setdefault(key or "all", []).append(error)
    figure, axes = plt.subplots(
        len(AXES), len(arms), figsize=(4.5 * len(arms), 6), squeeze=False
    )
    for column, arm in enumerate(arms):
        for row, (_, name) in enumerate(AXES):
            ax = axes[row, column]
            ax.boxplot([[e[arm][row] for e in group] for group in groups.values()])
            ax.set_xticks(
                range(1, len(groups) + 1), list(groups), rotation=30, fontsize=8
            )
            ax.set_title(f"{arm}: {name}")
            ax.set_ylabel(name)
            ax.grid(True, alpha=0.3)
    figure.suptitle(
        f"{sweep.command} sweep: random draws ({', '.join(sweep.random_paths)})"
    )
    return save_figure(plt, figure, folder / "random_draws.png")
