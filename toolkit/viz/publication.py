"""Publication output of a figure: a PNG of ``DPI`` dots per inch beside vector PDF and SVG files
of the same name, each written atomically and byte-for-byte reproducible (no dates, a fixed SVG
id salt), so a figure cache can compare them.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

from toolkit.io.atomic import write_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 300
"""Resolution of the PNG."""
FORMATS = ("png", "pdf", "svg")
"""The files written per figure, ``<stem>.<format>``; the PNG is the one a report embeds."""
_METADATA = {"pdf": {"CreationDate": None}, "svg": {"Date": None}, "png": {}}


def figure_paths(path: str | Path) -> dict[str, Path]:
    """``{format: file}`` of the figure whose PNG is ``path``."""
    path = Path(path)
    return {fmt: path.with_suffix(f".{fmt}") for fmt in FORMATS}


def save_figure(fig: Figure, path: str | Path, force: bool = False) -> Path:
    """Write ``fig`` as every format of ``FORMATS`` beside ``path`` (the PNG); ``OutputExistsError``
    on an existing file unless ``force``. Returns the PNG's path."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    out = figure_paths(path)
    if fig.get_layout_engine() is not None:
        # Lay the figure out once (in inches and points, the same at every dpi) and keep it: each
        # savefig would otherwise run the constrained layout again.
        fig.draw_without_rendering()
        fig.set_layout_engine("none")
    with matplotlib.rc_context({"svg.hashsalt": "synergy", "svg.fonttype": "none", "pdf.fonttype": 42}):
        for fmt, file in out.items():
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=DPI, metadata=_METADATA[fmt])
            write_atomic(file, buf.getvalue(), force=force)
    return out["png"]
