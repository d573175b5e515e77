"""The cheaper drawing of the report's pages draws what matplotlib draws; the warm-up and the
two-process sharing of the pages (the files themselves: tests/rig/test_startup_costs.py)."""
from __future__ import annotations

import io
import json
import subprocess
import sys

import numpy as np
import pytest

from rig.mpl import pdf_fonttype, pyplot
from tests.conftest import rig_env


def _png(fig) -> np.ndarray:
    from PIL import Image

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return np.asarray(Image.open(buffer).convert("RGB")).astype(int)


def test_pdf_fonttype_is_type3_only_where_matplotlib_maps_type3_glyphs_to_text():
    assert pdf_fonttype("3.11.2") == 3 and pdf_fonttype("3.12.0rc1") == 3 and pdf_fonttype("4.0") == 3
    assert pdf_fonttype("3.10.7") == 42 and pdf_fonttype("3.8.0") == 42


def _log_page(bundled: bool, x=(0.5, 100.0), y=(1e-12, 1e-2), minor: bool = True):
    from matplotlib.ticker import NullLocator

    from rig.minor_ticks import bundle
    from rig.mpl import plain_log_ticks

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    f = np.geomspace(*x, 300)
    ax.loglog(f, np.geomspace(*y, 300) * (1 + 0.5 * np.sin(f)), label="data")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    plain_log_ticks(ax)
    if bundled:
        bundle(fig)
    if not minor:
        ax.xaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_minor_locator(NullLocator())
    return fig, ax


def test_bundled_minor_ticks_draw_the_marks_and_gridlines_matplotlib_draws():
    from matplotlib.ticker import LogLocator, NullLocator

    from rig.minor_ticks import unbundle

    plt = pyplot()
    fig, ax = _log_page(False)
    reference = _png(fig)
    plt.close(fig)
    fig, ax = _log_page(False, minor=False)
    without_minor = _png(fig)
    plt.close(fig)
    fig, ax = _log_page(True)
    assert isinstance(ax.xaxis.get_minor_locator(), NullLocator)  # matplotlib's own minor ticks are off
    bundled = _png(fig)
    drawn = np.abs(reference - without_minor).max(axis=2) > 0
    assert drawn.sum() > 2000  # the minor ticks are a good part of the page: the comparison means something
    diff = np.abs(reference - bundled).max(axis=2)
    # the same marks: where gridlines of both kinds cross, the two alpha blends come in the other
    # order (each rounded to 1/255), nowhere else a difference
    assert diff.max() <= 3 and (diff > 0).sum() < 0.05 * drawn.sum(), (diff.max(), (diff > 0).sum())
    unbundle(fig)
    assert isinstance(ax.xaxis.get_minor_locator(), LogLocator) and ax.xaxis.isDefault_minloc
    assert not [a for a in ax.get_children() if getattr(a, "rig_minor_bundle", False)]
    assert np.array_equal(_png(fig), reference)  # back as matplotlib draws it
    plt.close(fig)


def test_labelled_minor_ticks_stay_matplotlibs():
    from matplotlib.ticker import LogLocator

    plt = pyplot()
    fig, ax = _log_page(False, x=(0.7, 3.0), y=(2e-7, 4e-6))  # under two decades: minor ticks get labels
    reference = _png(fig)
    plt.close(fig)
    fig, ax = _log_page(True, x=(0.7, 3.0), y=(2e-7, 4e-6))
    assert isinstance(ax.xaxis.get_minor_locator(), LogLocator)
    assert any(t.get_text() for t in ax.xaxis.get_ticklabels(which="minor"))
    assert np.array_equal(_png(fig), reference)
    plt.close(fig)


def test_vlines_draw_what_axvline_draws():
    from rig.report import vlines

    plt = pyplot()
    xs = [2.4, 7.0, 12.1, 30.8, 40.2]
    images, limits, labels = [], [], []
    for one_artist in (False, True):
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.loglog([0.5, 100.0], [1e-6, 1e-2], label="data")
        if one_artist:
            vlines(ax, xs, color="0.55", ls=":", lw=0.8, label="anti-peaks")
        else:
            for k, x in enumerate(xs):
                ax.axvline(x, color="0.55", ls=":", lw=0.8, label="anti-peaks" if k == 0 else None)
        legend = ax.legend()
        labels.append([t.get_text() for t in legend.get_texts()])
        images.append(_png(fig))
        limits.append(ax.get_xlim())
        plt.close(fig)
    assert labels[0] == labels[1] == ["data", "anti-peaks"]
    assert np.array_equal(images[0], images[1])
    np.testing.assert_allclose(limits[0], limits[1], rtol=1e-12)


@pytest.mark.parametrize("draw", [True, False])
def test_warm_leaves_blank_figures_for_the_first_pages(draw):
    from rig.report import SINGLE, STACK
    from rig.report_pages import Painter, discard_warm, warm, warmed_layouts

    plt = pyplot()
    before = set(plt.get_fignums())
    warm(draw=draw)
    try:
        assert warmed_layouts() == [SINGLE, STACK]
        warmed = [plt.figure(n) for n in set(plt.get_fignums()) - before]
        assert sorted(len(fig.axes) for fig in warmed) == [1, 3]  # the two layouts, nothing else left open
        for fig in warmed:
            for ax in fig.axes:  # painted once on sample data, then blanked: nothing of it is left
                assert not ax.lines and not ax.patches and not ax.texts and ax.get_legend() is None
        stack = next(fig for fig in warmed if len(fig.axes) == 3)
        painter = Painter("title")
        assert painter.paint(("x", STACK, lambda fig: fig)) is stack  # the first page takes the warmed figure
        assert warmed_layouts() == [SINGLE]  # once
        painter.close()
    finally:
        discard_warm()
    assert warmed_layouts() == [] and set(plt.get_fignums()) == before


# forks: a fresh process (this one may hold threads of other tests)
_CLAIMS = """
import json, os, sys, time
from rig.forked import Claims, in_two_processes

n = int(sys.argv[2])
claims = Claims(n)
child_file = sys.argv[1]

def there():
    taken = []
    while (k := claims.take_back()) is not None:
        taken.append(k)
        time.sleep(0.002)
    with open(child_file, "w") as f:
        json.dump(taken, f)

def here():
    taken = []
    while (k := claims.take_front()) is not None:
        taken.append(k)
        time.sleep(0.01)  # slower: the child should take more
    return taken

mine = in_two_processes(here, there, child_file)
after = [claims.take_front(), claims.take_back()]
print(json.dumps({"here": mine, "there": json.load(open(child_file)), "after": after}))
"""


@pytest.mark.parametrize("n", [0, 1, 40])
def test_claims_hand_each_item_to_exactly_one_of_two_processes(tmp_path, n):
    proc = subprocess.run([sys.executable, "-c", _CLAIMS, str(tmp_path / "child.json"), str(n)], env=rig_env(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    done = json.loads(proc.stdout.strip().splitlines()[-1])
    here, there = done["here"], done["there"]
    assert sorted(here + there) == list(range(n))  # each item once, none lost
    assert here == sorted(here) and there == sorted(there, reverse=True)  # from the front / from the back
    if here and there:
        assert max(here) < min(there)
    if n == 40:
        assert len(there) > len(here)  # the faster process took more
    assert done["after"] == [None, None]


# the PNG side made slow in this process only: the PDF child, done first, takes PNGs from the back
_SHARED = """
import json, os, sys, time
from pathlib import Path
import rig.report_pages as pages
from rig.analyze_session import AnalysisOptions, compute
from rig.report import session_pages, session_title
from rig.session_file import open_session

with open_session(sys.argv[1], probe=False) as sf:
    r = compute(sf, AnalysisOptions())
out = Path(sys.argv[2])
parent = os.getpid()
save = pages._save_png

def slow_here(fig, folder, stem):
    if os.getpid() == parent and slow:
        time.sleep(1.0)
    path = save(fig, folder, stem)
    with open(out / "writers.txt", "a") as f:
        f.write(f"{stem} {'parent' if os.getpid() == parent else 'child'}\\n")
    return path

pages._save_png = slow_here
title = session_title(r.summary)
for name, parallel in (("shared", True), ("serial", False)):
    slow = parallel
    d = out / name
    d.mkdir()
    also = lambda: (d / "also.txt").write_text("parent" if os.getpid() == parent else "child")
    written = pages.write_pages(session_pages(r), d, r.summary, title, pdf=d / "report.pdf", parallel=parallel,
                                also_here=also)
print(json.dumps({"pngs": [Path(p).name for p in written["png"]]}))
"""


def test_the_pdf_child_takes_the_pngs_left_and_the_files_are_the_same(default_session_file, tmp_path):
    from pypdf import PdfReader

    proc = subprocess.run([sys.executable, "-c", _SHARED, str(default_session_file), str(tmp_path)], env=rig_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = json.loads(proc.stdout.strip().splitlines()[-1])["pngs"]
    lines = (tmp_path / "writers.txt").read_text().split("\n")
    shared = [line.split() for line in lines[:len(names)]]  # the shared run's lines come first
    by_child = [stem for stem, who in shared if who == "child"]
    assert sorted(stem for stem, _ in shared) == sorted(n[:-4] for n in names)  # each PNG written once
    assert by_child and len(by_child) < len(names)  # both processes wrote some
    assert by_child == [n[:-4] for n in names][::-1][:len(by_child)]  # the child from the last page backwards
    for name in names:
        a = _png_file(tmp_path / "shared" / name)
        assert np.array_equal(a, _png_file(tmp_path / "serial" / name)), name
    text = [[p.extract_text() for p in PdfReader(str(tmp_path / d / "report.pdf")).pages] for d in ("shared", "serial")]
    assert len(text[0]) == 8 and text[0] == text[1]
    for d in ("shared", "serial"):  # the other work of this process, done once, here
        assert (tmp_path / d / "also.txt").read_text() == "parent"


def _png_file(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))
