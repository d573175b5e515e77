"""Log-axis tick labels as plain text, for figures written to files (the report of
``rig analyze`` and the reproduction's figures): the same ticks and labels as matplotlib's,
with Unicode superscripts instead of mathtext, which matplotlib parses again for every label
of every PNG and PDF page (about 10 ms a label). matplotlib is imported on first use.
"""
from __future__ import annotations

import functools

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def plain_log_label(label: str) -> str:
    """A log-axis tick label of matplotlib (``$\\mathdefault{10^{-3}}$``,
    ``$\\mathdefault{2\\times10^{0}}$``) as plain text with Unicode superscripts (``10⁻³``,
    ``2×10⁰``); anything else is returned as it is."""
    import re

    m = re.fullmatch(r"\$\\mathdefault\{(.*)\}\$", label)
    if not m:
        return label
    text = re.sub(r"\^\{(-?\d+)\}", lambda e: e.group(1).translate(_SUPERSCRIPT), m.group(1).replace(r"\times", "×"))
    return label if "\\" in text or "{" in text else text


def plain_log_ticks(ax) -> None:
    """Label the log axes of ``ax`` as :func:`plain_log_label` does: the same ticks and labels as
    matplotlib's, drawn as text rather than parsed as mathtext (which costs ~10 ms a label, for
    each PNG and each PDF page again)."""
    from matplotlib.ticker import LogFormatterSciNotation

    for axis in (ax.xaxis, ax.yaxis):
        for get, put in ((axis.get_major_formatter, axis.set_major_formatter),
                         (axis.get_minor_formatter, axis.set_minor_formatter)):
            fmt = get()
            if type(fmt) is LogFormatterSciNotation:  # the log scale's default
                put(_plain_formatter_class()(base=fmt._base, labelOnlyBase=fmt.labelOnlyBase,
                                             minor_thresholds=fmt.minor_thresholds, linthresh=fmt._linthresh))


@functools.cache
def _plain_formatter_class():
    from matplotlib.ticker import LogFormatterSciNotation

    class PlainLogFormatter(LogFormatterSciNotation):
        """matplotlib's log-axis labels, as plain text (:func:`plain_log_label`)."""

        def __call__(self, x, pos=None):
            return plain_log_label(super().__call__(x, pos))

    return PlainLogFormatter
