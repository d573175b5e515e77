"""Writing the pages of one analysed session: the PNG figures and ``report.pdf``, quickly.

The pages (:func:`rig.report.session_pages`) are painted one after the other on one reused
figure per layout (:class:`Painter`, :func:`rig.report.blank` between pages): the axes and
their ticks, the renderer and its text-layout cache are built once per layout instead of once
per page. The PNGs are drawn with Agg, the PDF pages as vectors (text kept as text): each page
is drawn once for each file it goes to.

With both asked for, a forked child writes ``report.pdf`` (the summary page, then the figure
pages) while this process writes the PNGs from the first page on; when the child has closed
the PDF it takes the PNGs still left from the last page backwards
(:class:`rig.forked.Claims`), so the two halves end together whatever each costs on the
machine of the day. The files are the same as written one after the other in one process.

:func:`warm` does beforehand, before the data exist, what the first pages would otherwise
pay: the imports, the reused figures (drawn once on sample data, then blanked), the font and
text caches.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from rig.out_paths import safe_name

PNG_DPI = 110
#: zlib level of the PNGs: 1 instead of Pillow's 6 costs ~15 % more bytes, saves ~15 ms a page
#: (the pixels are the same: PNG is lossless)
PNG_COMPRESS_LEVEL = 1

#: figures built by :func:`warm`, by layout: the next :class:`Painter` takes them
_WARM: dict = {}


class Painter:
    """Paints pages (``(stem, layout, paint)`` of :func:`rig.report.session_pages`) on one
    reused figure per layout; the figures :func:`warm` built are taken first."""

    def __init__(self, title: str):
        self.title = title
        self.figures: dict = {}

    def paint(self, page):
        """The figure of ``page``'s layout with ``page`` painted and dressed on it."""
        from rig.report import blank, dress, new_figure

        _, layout, paint = page
        fig = self.figures.get(layout)
        if fig is None:
            fig = self.figures[layout] = _WARM.pop(layout, None) or new_figure(layout)
        else:
            blank(fig)
        paint(fig)
        dress(fig, self.title)
        return fig

    def close(self) -> None:
        from rig.mpl import pyplot

        for fig in self.figures.values():
            pyplot().close(fig)
        self.figures.clear()


def png_path(folder: Path, stem: str) -> Path:
    return Path(folder) / f"{safe_name(stem, 'figure')}.png"  # stems hold channel names


def _save_png(fig, folder: Path, stem: str) -> str:
    path = png_path(folder, stem)
    fig.savefig(path, dpi=PNG_DPI, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return str(path)


def write_pngs(pages, folder: Path, title: str) -> list[str]:
    painter = Painter(title)
    try:
        return [_save_png(painter.paint(page), folder, page[0]) for page in pages]
    finally:
        painter.close()


def _pdf_pages(pdf: Path, title: str):
    from matplotlib.backends.backend_pdf import PdfPages

    return PdfPages(pdf, metadata={"Title": title.replace("\n", " - "), "Creator": "rig analyze"})


def write_pdf(pages, pdf: Path, title: str, summary: dict | None, with_png_in: Path | None = None,
              painter: Painter | None = None) -> list[str]:
    """``pdf``: the summary page of ``summary`` (if given), then one page per entry of ``pages``.
    ``with_png_in``: also save each page there as PNG (the one-process path). ``painter``: paint
    on its figures (left open), else on figures of its own."""
    from rig.mpl import pyplot

    own = painter is None
    painter = painter or Painter(title)
    written = []
    try:
        with _pdf_pages(pdf, title) as doc:
            if summary is not None:  # one session: its numbers come first
                from rig.report_summary import summary_page

                page = summary_page(summary)
                doc.savefig(page)
                pyplot().close(page)
            for stem, layout, paint in pages:
                fig = painter.paint((stem, layout, paint))
                if with_png_in is not None:
                    written.append(_save_png(fig, with_png_in, stem))
                doc.savefig(fig)
    finally:
        if own:
            painter.close()
    return written


def write_pages(pages, folder: Path, summary: dict | None, title: str, png: bool = True, pdf: Path | None = None,
                parallel: bool = True, also_here: Callable[[], None] | None = None) -> dict:
    """Save each page as ``folder/<stem>.png`` and/or as a page of ``pdf`` (after the summary
    page of ``summary``). ``parallel``: the PDF in a forked child when both are written
    (:func:`rig.forked.in_two_processes`), the PNGs shared between the two. ``also_here``: other
    work of this process (e.g. the exports), done here while the child starts on the PDF (the
    PNG sharing evens it out), or first of all when there is no child; it must not change
    ``summary``'s content that the summary page shows. Returns {"png": [paths], "pdf": path or
    None}."""
    from rig.forked import Claims, in_two_processes
    from rig.mpl import pyplot

    pages = list(pages)
    pyplot()  # matplotlib imported and set up before any fork: the child inherits it
    also_here = also_here or (lambda: None)
    if not (png and pdf is not None):
        also_here()
        written = write_pngs(pages, folder, title) if png else []
        if pdf is not None:
            write_pdf(pages, pdf, title, summary)
        return {"png": written, "pdf": str(pdf) if pdf is not None else None}
    claims = Claims.if_possible(len(pages)) if parallel else None
    if claims is None:
        also_here()
        return {"png": write_pdf(pages, pdf, title, summary, with_png_in=folder), "pdf": str(pdf)}

    def pngs_from_the_front():
        also_here()
        painter = Painter(title)
        try:
            while (k := claims.take_front()) is not None:
                _save_png(painter.paint(pages[k]), folder, pages[k][0])
        finally:
            painter.close()

    def pdf_then_pngs_from_the_back():
        painter = Painter(title)
        try:
            write_pdf(pages, pdf, title, summary, painter=painter)
            while (k := claims.take_back()) is not None:
                _save_png(painter.paint(pages[k]), folder, pages[k][0])
        finally:
            painter.close()

    in_two_processes(pngs_from_the_front, pdf_then_pngs_from_the_back, str(pdf))
    return {"png": [str(png_path(folder, stem)) for stem, _, _ in pages], "pdf": str(pdf)}


def warm(draw: bool = True) -> None:
    """Do ahead what writing the pages would pay first, so that :func:`write_pages` afterwards
    pays only the drawing: import pyplot (Agg), the PDF backend (and fontTools where the PDF
    fonts are TrueType) and the report modules; load the font list and the fonts of the pages
    and of the summary page (regular, bold, monospaced); build the reused figure of each layout
    and (``draw``) paint it once with sample data through the report's own page code and draw
    it once at the PNG resolution (renderer, tick objects, text-layout cache), then blank it
    for the first real page (the next :class:`Painter` takes it). For a process that will write
    pages later (e.g. one started alongside a session): it needs no data and starts no thread.

    Cost on this 2-core machine at load ~2 (CPU): ~0.8 s the imports (after numpy, scipy,
    h5py), ~0.3 s the sample drawing; the first page of each layout is then ~25 ms cheaper in
    each process than with the figures alone (``draw=False``). A second call only re-makes the
    figures a write has taken since; :func:`discard_warm` closes them if no pages are written
    after all."""
    import io

    import matplotlib

    from rig.mpl import pyplot
    from rig.report import SINGLE, STACK, blank, new_figure, session_pages

    plt = pyplot()
    import matplotlib.backends.backend_agg  # noqa: F401 - imported here rather than at the first page
    import matplotlib.backends.backend_pdf  # noqa: F401

    import multiprocessing.synchronize  # noqa: F401 - the lock of rig.forked.Claims (~20 ms)

    import rig.report_summary  # noqa: F401
    if matplotlib.rcParams["pdf.fonttype"] == 42:
        import fontTools.subset  # noqa: F401 - TrueType subsets when the PDF closes
    todo = [layout for layout in (SINGLE, STACK) if layout not in _WARM]
    if not todo:
        return
    # the PDF path once, with the fonts of the summary page
    fonts = plt.figure(figsize=(2, 1))
    fonts.text(0.1, 0.6, "Session 0.5 m/s^2", weight="bold")
    fonts.text(0.1, 0.2, "channel 0.5 m/s^2", family="monospace", fontsize=7.2)
    with _pdf_pages(io.BytesIO(), "warm-up") as doc:
        doc.savefig(fonts)
    plt.close(fonts)
    painter = Painter("warm-up\nwarm-up")
    for stem, layout, paint in session_pages(_sample_result()) if draw else []:
        if layout in todo and layout not in painter.figures:
            fig = painter.paint((stem, layout, paint))
            fig.savefig(io.BytesIO(), dpi=PNG_DPI, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    for layout, fig in painter.figures.items():
        blank(fig)
        _WARM[layout] = fig
    painter.figures.clear()
    for layout in todo:  # a layout the sample had no page of: at least the figure
        if layout not in _WARM:
            _WARM[layout] = new_figure(layout)


def warmed_layouts() -> list[str]:
    """The layouts whose figure :func:`warm` built and no write has taken yet."""
    return sorted(_WARM)


def discard_warm() -> None:
    """Close the figures :func:`warm` built (a process that will write no pages after all)."""
    from rig.mpl import pyplot

    while _WARM:
        pyplot().close(_WARM.popitem()[1])


def _sample_result():
    """A small stand-in for :class:`rig.analyze_session.SessionResult` with one response, one
    drive loopback and their FRF: what :func:`rig.report.session_pages` reads, nothing more."""
    from types import SimpleNamespace

    import numpy as np

    from drivers.interfaces import LOOPBACK_PREFIX

    f = np.linspace(0.0, 120.0, 241)
    psd = 1e-4 / (1.0 + (f / 5.0) ** 4) + 1e-12
    coh = np.clip(1.0 - f / 150.0, 0.0, 1.0)
    H = (1.0 / (1.0 + 1j * f / 10.0)) * 3.0
    channels = {"warm_response": {"unit": "m/s^2", "location": "carbody_centre", "rms": 0.1, "peak_abs": 0.3},
                "warm_drive": {"unit": "V", "location": f"{LOOPBACK_PREFIX}shaker_front", "rms": 1.0, "peak_abs": 2.0}}
    summary = {"file": "warm-up.h5", "session": {"backend": "-", "track_class": 6, "speed_kmh_full_scale": 300.0,
                                                 "seed": 1, "created_utc": "-"},
               "duration_s": 1.0, "sample_rate_hz": 2000.0, "status": "completed", "channels": channels,
               "bogie_base_anti_peaks_hz": [2.4, 7.0],
               "model_comparison": {"warm_response": {"band_hz": [3.0, 20.0], "mean_abs_db_error": 1.0,
                                                      "mean_db_error": -1.0}},
               "frf": {"warm_response/warm_drive": {"unit": "(m/s^2)/V"}}}
    return SimpleNamespace(summary=summary, f=f, psd={"warm_response": psd, "warm_drive": psd * 10.0},
                           predicted={"warm_response": psd * 1.2}, drive_coherence={"warm_response": coh},
                           frf={("warm_response", "warm_drive"): (H, coh)})
