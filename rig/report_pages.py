"""Writing the pages of one analysed session: the PNG figures and ``report.pdf``, quickly.

The pages (:func:`rig.report.session_pages`) are painted one after the other on one reused
figure per layout (:func:`rig.report.blank` between pages): the axes and their ticks, the
renderer and its text-layout cache are built once per layout instead of once per page. The
PNGs are drawn with Agg, the PDF pages as vectors (text kept as text): each page is drawn
once for each file it goes to. With both asked for, a forked child writes ``report.pdf``
while this process writes the PNGs, so on a machine with two cores the report costs about
the time of the slower half; the output is the same as written one after the other.
"""
from __future__ import annotations

from pathlib import Path

from rig.out_paths import safe_name

PNG_DPI = 110


def _painted(pages, title: str):
    """Yield (stem, figure) with each page painted on the reused figure of its layout."""
    from rig.report import blank, dress, new_figure

    figures = {}
    try:
        for stem, layout, paint in pages:
            fig = figures.get(layout)
            if fig is None:
                fig = figures[layout] = new_figure(layout)
            else:
                blank(fig)
            paint(fig)
            dress(fig, title)
            yield stem, fig
    finally:
        from rig.mpl import pyplot

        for fig in figures.values():
            pyplot().close(fig)


def png_path(folder: Path, stem: str) -> Path:
    return Path(folder) / f"{safe_name(stem, 'figure')}.png"  # stems hold channel names


def write_pngs(pages, folder: Path, title: str) -> list[str]:
    written = []
    for stem, fig in _painted(pages, title):
        path = png_path(folder, stem)
        fig.savefig(path, dpi=PNG_DPI)
        written.append(str(path))
    return written


def write_pdf(pages, pdf: Path, title: str, summary: dict | None, with_png_in: Path | None = None) -> list[str]:
    """``pdf``: the summary page of ``summary`` (if given), then one page per entry of ``pages``.
    ``with_png_in``: also save each page there as PNG (the one-process path)."""
    from matplotlib.backends.backend_pdf import PdfPages

    from rig.mpl import pyplot

    written = []
    with PdfPages(pdf, metadata={"Title": title.replace("\n", " - "), "Creator": "rig analyze"}) as doc:
        if summary is not None:  # one session: its numbers come first
            from rig.report_summary import summary_page

            page = summary_page(summary)
            doc.savefig(page)
            pyplot().close(page)
        for stem, fig in _painted(pages, title):
            if with_png_in is not None:
                path = png_path(with_png_in, stem)
                fig.savefig(path, dpi=PNG_DPI)
                written.append(str(path))
            doc.savefig(fig)
    return written


def write_pages(pages, folder: Path, summary: dict | None, title: str, png: bool = True, pdf: Path | None = None,
                parallel: bool = True) -> dict:
    """Save each page as ``folder/<stem>.png`` and/or as a page of ``pdf`` (after the summary
    page of ``summary``). ``parallel``: the PDF in a forked child when both are written
    (:func:`rig.forked.in_two_processes`). Returns {"png": [paths], "pdf": path or None}."""
    from rig.forked import can_fork, in_two_processes
    from rig.mpl import pyplot

    pyplot()  # matplotlib imported and set up before any fork: the child inherits it
    if not (png and pdf is not None):
        written = write_pngs(pages, folder, title) if png else []
        if pdf is not None:
            write_pdf(pages, pdf, title, summary)
        return {"png": written, "pdf": str(pdf) if pdf is not None else None}
    if not (parallel and can_fork()):
        return {"png": write_pdf(pages, pdf, title, summary, with_png_in=folder), "pdf": str(pdf)}
    written = in_two_processes(lambda: write_pngs(pages, folder, title), lambda: write_pdf(pages, pdf, title, summary),
                               str(pdf))
    return {"png": written, "pdf": str(pdf)}
