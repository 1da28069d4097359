"""Publication output of a figure: a PNG of ``DPI`` dots per inch beside vector PDF and SVG files
of the same name, each written atomically and byte-for-byte reproducible (no dates, a fixed SVG
id salt), so a figure cache can compare them.

A figure is laid out once (its layout engine run, then removed: ``savefig`` would otherwise lay
it out again before each file) and drawn once per file: the PNG from one Agg draw at ``DPI``,
stored as RGB when the figure is opaque (the same pixels as Matplotlib's RGBA PNG, a tenth
smaller and quicker to compress), the PDF with one TrueType subset per font, made without the
font's OpenType layout tables (:func:`lean_font_subsets`).
"""

from __future__ import annotations

import contextlib
import inspect
import io
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from toolkit.io.atomic import write_atomic

if TYPE_CHECKING:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

DPI = 300
"""Resolution of the PNG."""
FORMATS = ("png", "pdf", "svg")
"""The files written per figure, ``<stem>.<format>``; the PNG is the one a report embeds."""
_METADATA = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}


def figure_paths(path: str | Path) -> dict[str, Path]:
    """``{format: file}`` of the figure whose PNG is ``path``."""
    path = Path(path)
    return {fmt: path.with_suffix(f".{fmt}") for fmt in FORMATS}


def lay_out(fig: Figure) -> None:
    """Run ``fig``'s layout engine once and remove it, keeping the positions it set (in inches
    and points, the same at every dpi)."""
    import matplotlib

    engine = fig.get_layout_engine()
    if engine is None:
        return
    engine.execute(fig)
    with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)


def png_bytes(fig: Figure, canvas: FigureCanvasAgg) -> bytes:
    """``fig`` (laid out) as a PNG of ``DPI`` dots per inch, from one draw of its Agg ``canvas``."""
    import matplotlib
    from PIL import Image, PngImagePlugin

    dpi = fig.dpi
    fig.set_dpi(DPI)
    try:
        canvas.draw()
        image = Image.fromarray(np.asarray(canvas.buffer_rgba()))  # the canvas' memory
        image = image.convert("RGB") if image.getchannel("A").getextrema() == (255, 255) else image.copy()
    finally:
        fig.set_dpi(dpi)
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    buf = io.BytesIO()
    image.save(buf, format="png", dpi=(DPI, DPI), pnginfo=info)
    return buf.getvalue()


@contextlib.contextmanager
def lean_font_subsets() -> Iterator[None]:
    """Matplotlib's TrueType subsetting for a PDF (``pdf.fonttype`` 42) without the font's
    OpenType layout tables (GSUB, GPOS, GDEF, kern) and the glyphs they would reach: a PDF places
    every glyph itself (kerning included) and never reads them, and their closure was a third to
    half of a small figure's PDF time. The same glyph outlines and widths are embedded. Used only
    where Matplotlib's subsetting function is the one this was written against (3.11's
    ``get_glyphs_subset(fontfile, glyphs)``); elsewhere Matplotlib's own runs."""
    from matplotlib.backends import _backend_pdf_ps as pdf_ps

    original = getattr(pdf_ps, "get_glyphs_subset", None)
    if (original is None or not hasattr(pdf_ps, "SubsetResults")
            or list(inspect.signature(original).parameters) != ["fontfile", "glyphs"]):
        yield
        return

    def subset_glyphs(fontfile, glyphs):
        from fontTools import subset

        options = subset.Options(glyph_names=True, recommended_glyphs=True, layout_closure=False)
        options.drop_tables += ["FFTM", "PfEd", "BDF", "meta", "MERG", "GSUB", "GPOS", "GDEF", "kern"]
        options.font_number = fontfile.face_index
        font = subset.load_font(fontfile, options)
        subsetter = subset.Subsetter(options=options)
        subsetter.populate(gids=glyphs)
        subsetter.subset(font)
        return pdf_ps.SubsetResults(font, subsetter.glyph_index_map)._as_cm()

    pdf_ps.get_glyphs_subset = subset_glyphs
    try:
        yield
    finally:
        pdf_ps.get_glyphs_subset = original


def save_figure(fig: Figure, path: str | Path, force: bool = False) -> Path:
    """Write ``fig`` as every format of ``FORMATS`` beside ``path`` (the PNG); ``OutputExistsError``
    on an existing file unless ``force``. Returns the PNG's path."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    out = figure_paths(path)
    lay_out(fig)
    write_atomic(out["png"], png_bytes(fig, canvas), force=force)
    # ps.fonttype: Matplotlib sizes the PDF's font subsets by it; under its default (3) a glyph
    # beyond the first 256 code points (the minus sign of a negative tick) starts a second subset
    # of the same font, which costs a second TrueType subsetting.
    with matplotlib.rc_context({"svg.hashsalt": "synergy", "svg.fonttype": "none", "pdf.fonttype": 42,
                                "ps.fonttype": 42}):
        for fmt in ("pdf", "svg"):
            buf = io.BytesIO()
            with lean_font_subsets() if fmt == "pdf" else contextlib.nullcontext():
                fig.savefig(buf, format=fmt, dpi=DPI, metadata=_METADATA[fmt])
            write_atomic(out[fmt], buf.getvalue(), force=force)
    return out["png"]
