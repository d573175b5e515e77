"""matplotlib for files only: the non-interactive Agg backend, imported on first use (so
commands that draw nothing never pay for it); the PDF text kept as text, so a report can be
searched and its words extracted.

PDF fonts: from matplotlib 3.11 on, Type 3 fonts (glyph outlines written by matplotlib
itself) carry a ToUnicode map for every character, superscripts and symbols included, so
their text extracts as well as TrueType's; they cost a few ms a page where TrueType (Type 42)
costs a fontTools subset of each font when the file closes (~0.15 s a font, four fonts a
report). Older matplotlib draws characters beyond Latin-1 of a Type 3 font as pictures: there
TrueType stays.
"""
from __future__ import annotations

from analysis.plot_labels import plain_log_label, plain_log_ticks  # noqa: F401 - the report's helpers

#: the first matplotlib whose Type 3 PDF fonts map every glyph back to its Unicode text
TYPE3_TEXT_FROM = (3, 11)


def pdf_fonttype(version: str) -> int:
    """The ``pdf.fonttype`` for matplotlib ``version`` ("3.11.2"): 3 where its Type 3 fonts keep
    the text extractable, else 42 (TrueType)."""
    parts = []
    for piece in version.split(".")[:2]:
        digits = "".join(c for c in piece if c.isdigit())
        parts.append(int(digits or 0))
    return 3 if tuple(parts) >= TYPE3_TEXT_FROM else 42


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["pdf.fonttype"] = pdf_fonttype(matplotlib.__version__)
    import matplotlib.pyplot as plt

    return plt
