"""The report's publication figures: every figure a 300-dpi PNG beside vector PDF and SVG, no
caption in the image, no two texts overlapping (the renderer's bounding box of every drawn
``Text``), mean +- sd bands on the hand and joint paths, the box plots' Tukey marks, the
representative subject and the case study's figures, the learning figures' regression lines."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.text import Text
from PIL import Image

from toolkit.protocol import MODALITIES, TARGETS
from toolkit.report.document import build_report
from toolkit.report.figure_set import representative_subject
from toolkit.viz.figures import first_set_slopes, plot_learning
from toolkit.viz.publication import DPI, FORMATS

SMALL = Path(__file__).resolve().parent / "data" / "vrproep"


def _renderer(fig):
    """``fig`` laid out and drawn (no pixels) by an Agg canvas at its dpi, and that renderer: a
    figure drawn on a worker process comes back pickled with a bare canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.draw_without_rendering()  # every artist placed as a draw would place it
    return canvas.get_renderer()


def _drawn_texts(fig) -> list[Text]:
    """Every non-empty visible text the renderer draws: tick labels only of the ticks drawn."""
    ticks = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            ticks |= {label for tick in axis.get_major_ticks() + axis.get_minor_ticks()
                      for label in (tick.label1, tick.label2)}
    drawn = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for axis in (ax.xaxis, ax.yaxis):
            drawn += [label for tick in axis._update_ticks() for label in (tick.label1, tick.label2)
                      if label.get_visible()]
    others = [t for t in fig.findobj(Text) if t not in ticks and (t.axes is None or t.axes.get_visible())]
    return [t for t in drawn + others if t.get_visible() and t.get_text().strip()]


def overlapping_texts(fig) -> list[tuple[str, str]]:
    """Pairs of drawn texts whose window extents intersect by more than a pixel."""
    renderer = _renderer(fig)
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in _drawn_texts(fig)]
    out = []
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            w = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
            h = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
            if w > 1 and h > 1:
                out.append((a, b))
    return out


def _tree(tmp_path: Path, subjects: dict[str, int]) -> Path:
    """The small S1 copy under several subject names, without its one EP log (alone at Mid: no
    comparison, two path figures more to draw); each log also as two perturbed repetitions (other
    iteration numbers of its set), so every cell has a spread."""
    root = tmp_path / "data"
    for n, (name, kind) in enumerate(subjects.items()):
        dst = root / "Raw" / name
        shutil.copytree(SMALL / "Raw" / "S1", dst, ignore=lambda folder, names: ["EMG"] if "EMG" in names else [])
        info = json.loads((dst / "userInfo.json").read_text())
        info["type"] = kind
        (dst / "userInfo.json").write_text(json.dumps(info))
        for log in sorted(dst.rglob("i_*.csv")):
            table = pd.read_csv(log)
            index = int(log.stem[2:])
            bump = np.sin(np.linspace(0, np.pi, len(table)))
            for k in (1, 2):
                copy = table.copy()
                copy["yHand"] += 0.01 * (k + n) * bump
                copy["gUA"] += 0.02 * (k + n) * bump
                copy.to_csv(log.with_name(f"i_{(index + 4 * k - 1) % 40 + 1}.csv"), index=False)
    return root


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The figures drawn on two worker processes (their Matplotlib figures sent back)."""
    tmp = tmp_path_factory.mktemp("figures")
    return build_report(_tree(tmp, {"S1": 2, "S2": 2, "S9": 0}), tmp / "rep", workers=2, use_cache=False)


def test_every_figure_is_a_300_dpi_png_beside_pdf_and_svg_without_caption_text(report):
    fig_dir = report.out_dir / "figures"
    assert len(report.figures) > 10
    for name, info in report.figures.items():
        for fmt in FORMATS:
            assert (fig_dir / f"{name}.{fmt}").stat().st_size > 0, (name, fmt)
        with Image.open(fig_dir / f"{name}.png") as im:
            assert min(im.info["dpi"]) >= DPI - 0.01, name
        assert (fig_dir / f"{name}.pdf").read_bytes().startswith(b"%PDF")
        assert b"<svg" in (fig_dir / f"{name}.svg").read_bytes()[:2000]
        caption = info["caption"]
        assert caption and caption in (report.out_dir / "report.md").read_text(), name
        texts = " ".join(t.get_text() for t in info["figure"].findobj(Text))
        assert caption[:40] not in texts, name


def test_no_two_texts_of_any_figure_overlap(report):
    for name, info in report.figures.items():
        assert overlapping_texts(info["figure"]) == [], name


def test_the_overlap_check_finds_overlapping_text():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.text(0.5, 0.5, "first label")
    ax.text(0.52, 0.5, "second label")
    assert overlapping_texts(fig) == [("first label", "second label")]


def test_hand_and_joint_paths_carry_mean_and_sd_bands(report):
    for kind, bands in (("hand", {"band:TS"}), ("joint", {"band:TS:shoulder", "band:TS:elbow"})):
        info = report.figures[f"{kind}_paths_far"]
        gids = {c.get_gid() for ax in info["figure"].axes for c in ax.collections}
        assert bands <= gids, kind
        data = info["data"]["TS"]
        assert data["std"] == pytest.approx(data["paths"].std(axis=0, ddof=1))
        band = next(c for ax in info["figure"].axes for c in ax.collections if c.get_gid() == sorted(bands)[0])
        ys = band.get_paths()[0].vertices[:, 1]
        # column 1: the largest deviation of the hand, the elbow angle (the first band sorted) of the joints
        scale = 1.0 if kind == "hand" else np.degrees(1.0)
        assert ys.max() == pytest.approx(((data["mean"][:, 1] + data["std"][:, 1]) * scale).max(), rel=1e-6)


def test_representative_subject_and_case_study_figures_beside_the_population(report):
    chosen = representative_subject(report.result)
    assert chosen in report.result.population
    for kind in ("hand", "joint"):
        assert f"{kind}_paths_far_{chosen}" in report.figures
        assert "nearest the population" in report.figures[f"{kind}_paths_far_{chosen}"]["caption"]
        case = report.figures[f"{kind}_paths_far_case_S9"]
        refs = {line.get_gid() for ax in case["figure"].axes for line in ax.lines}
        assert {f"reference:{m}" for m in case["data"]} <= refs and case["data"]
    md = (report.out_dir / "report.md").read_text()
    assert md.index("## Case study S9") < md.index("hand_paths_far_case_S9.png")


def test_box_plots_mark_exactly_the_significant_pairs_in_the_papers_order(report):
    stats = report.stats
    for name in ("completion_time", "trunk_displacement", "hand_path_variability"):
        info = report.figures[name]
        fig = info["figure"]
        boxes = [p.get_gid() for p in fig.axes[0].patches if (p.get_gid() or "").startswith("box:")]
        order = [tuple(g.split(":")[1:]) for g in boxes]
        assert order == sorted(order, key=lambda mt: (MODALITIES.index(mt[0]), TARGETS.index(mt[1])))
        xs = {tuple(p.get_gid().split(":")[1:]): p.get_path().vertices[:, 0].mean() for p in fig.axes[0].patches
              if (p.get_gid() or "").startswith("box:")}
        for t in TARGETS:
            row = [xs[(m, t)] for m in MODALITIES if (m, t) in xs]
            assert row == sorted(row)  # AB, EP, TS, JS left to right
        tukey = stats[(stats["metric"] == info["column"]) & (stats["test"] == "tukey")]
        sig = tukey[tukey["significant"].astype(bool)]
        marks = {tuple(line.get_gid().split(":")[1:]) for line in fig.axes[0].lines
                 if (line.get_gid() or "").startswith("tukey:")}
        assert marks == {(r.target, r.group1, r.group2) for r in sig.itertuples()}
        key = next(iter(info["values"]))
        q1, q3 = np.percentile(info["values"][key], [25, 75])
        ab = next(p for p in fig.axes[0].patches if p.get_gid() == f"box:{key[0]}:{key[1]}")
        assert sorted(set(np.round(ab.get_path().vertices[:, 1], 12)))[:1] == [pytest.approx(q1)]
        assert max(ab.get_path().vertices[:, 1]) == pytest.approx(q3)


def test_learning_figure_draws_the_first_set_regression(tmp_path):
    rows = []
    for s, shift in (("S1", 0.0), ("S2", 0.4)):
        for m, slope in zip(MODALITIES, (-0.01, -0.2, -0.1, 0.05), strict=True):
            for k in (1, 2, 3):
                for j, t in enumerate(TARGETS):
                    for rank in range(1, 11):
                        rows.append({"subject": s, "modality": m, "target": t, "group": "population", "session": k,
                                     "iteration": (rank - 1) * 4 + j + 1,
                                     "completion_time_s": 5.0 + shift + slope * rank / k})
    trials = pd.DataFrame(rows)
    info = plot_learning(trials, "completion_time_s", tmp_path / "learning.png")
    lines = {line.get_gid(): line for ax in info["figure"].axes for line in ax.lines if line.get_gid()}
    fits, _ = first_set_slopes(trials, "completion_time_s")
    for r in fits.itertuples():
        line = lines[f"regression:{r.modality}:{r.target}:{r.slope:.6g}"]
        assert r.slope == pytest.approx({"AB": -0.01, "EP": -0.2, "TS": -0.1, "JS": 0.05}[r.modality])
        assert line.get_ydata()[0] == pytest.approx(5.2 + r.slope)  # mean of 5.0 and 5.4 at iteration 1
    assert overlapping_texts(info["figure"]) == []
    for fmt in FORMATS:
        assert (tmp_path / f"learning.{fmt}").is_file()
