"""matplotlib for files only: the non-interactive Agg backend, imported on first use (so
commands that draw nothing never pay for it); the PDF text kept as text (TrueType), so a
report can be searched and its words extracted."""
from __future__ import annotations

from analysis.plot_labels import plain_log_label, plain_log_ticks  # noqa: F401 - the report's helpers


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["pdf.fonttype"] = 42
    import matplotlib.pyplot as plt

    return plt
