"""The one output pipeline of the reproduction: run -> table -> csv -> figure.

Each chapter (and the parameter studies) runs its scenarios through :func:`pivot_gym.runner.run`,
turns the runs into rows named with the :mod:`pivot_gym.metrics` vocabulary, and hands a
:class:`Report` to :func:`publish`, which writes every file the same way: ``<name>.md``, one CSV
per table, optionally ``<name>.json``, and the figures (only when asked, so a light install
without matplotlib writes the tables). Files are atomic (:mod:`pivot_gym.io`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pivot_gym.io import atomic_write, write_csv, write_json, write_text

__all__ = ["Report", "publish", "save_figure"]

Rows = Sequence[Mapping[str, Any]]


@dataclass
class Report:
    """A result ready to write: ``markdown`` goes to ``<name>.md``, each ``tables[stem]`` to
    ``<stem>.csv``, ``data`` (if any) to ``<name>.json``; ``figures(out_dir)`` draws the PNGs."""

    name: str
    markdown: str
    tables: dict[str, Rows] = field(default_factory=dict)
    data: Mapping[str, Any] | None = None
    figures: Callable[[Path], None] | None = None


def publish(report: Report, out_dir: Path, *, plots: bool = True) -> list[Path]:
    """Write ``report`` into ``out_dir``; returns the files written (figures not listed)."""
    out_dir = Path(out_dir)
    written = [write_text(out_dir / f"{report.name}.md", report.markdown)]
    written += [write_csv(out_dir / f"{stem}.csv", rows) for stem, rows in report.tables.items()]
    if report.data is not None:
        written.append(write_json(out_dir / f"{report.name}.json", report.data))
    if plots and report.figures is not None:
        report.figures(out_dir)
    return written


def save_figure(fig: Any, path: Path, dpi: int = 100) -> None:
    """Save a matplotlib figure atomically as PNG and close it."""
    import matplotlib.pyplot as plt

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    plt.close(fig)
