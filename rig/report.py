"""Figures of an analysed session (PNG) and the PDF report: one page per figure.

Every figure carries the session's metadata as its super-title (file, backend, track
class, speed, seed, duration, status, creation time), on the PNG and on the PDF page alike.
Multi-session figures overlay the sessions (e.g. with and without the traction rod, as the
paper's Figure 8b) and end with a table of their key figures.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from drivers.interfaces import is_loopback
from rig.labels import pretty_unit, psd_label
from rig.mpl import plain_log_ticks
from rig.out_paths import safe_name

F_PLOT_HZ = (0.5, 100.0)


def _plt():
    from rig.mpl import pyplot

    return pyplot()


def session_title(summary: dict) -> str:
    s = summary["session"]
    rod = summary.get("model", {}).get("options", {}).get("traction_rod")
    rod_txt = "" if rod is None else (", traction rod" if rod else ", no traction rod")
    return (f"{Path(summary['file']).name}: {s.get('backend', '?')} rig, FRA class {s.get('track_class')}, "
            f"{s.get('speed_kmh_full_scale', float('nan')):g} km/h full scale, seed {s.get('seed')}{rod_txt}\n"
            f"{summary['duration_s']:.1f} s at {summary['sample_rate_hz']:g} Hz, status {summary['status']}, "
            f"recorded {s.get('created_utc', '?')}")


def _label(summary: dict) -> str:
    s = summary["session"]
    rod = summary.get("model", {}).get("options", {}).get("traction_rod")
    rod_txt = "" if rod is None else (" rod" if rod else " no rod")
    return f"{Path(summary['file']).stem} (class {s.get('track_class')}, {s.get('speed_kmh_full_scale', 0):g} km/h{rod_txt})"


def _sel(f: np.ndarray) -> np.ndarray:
    return (f >= F_PLOT_HZ[0]) & (f <= F_PLOT_HZ[1])


#: FRF lines and predictions are drawn only where the (multiple) coherence reaches this
COHERENCE_MIN = 0.5


def masked(y: np.ndarray, coherence: np.ndarray | None, threshold: float = COHERENCE_MIN) -> np.ndarray:
    """``y`` with NaN where ``coherence`` is below ``threshold`` (matplotlib leaves a gap)."""
    if coherence is None:
        return y
    out = np.array(y, dtype=float if not np.iscomplexobj(y) else complex)
    out[np.asarray(coherence) < threshold] = np.nan
    return out


#: figure layouts: a single axes, or the FRF's magnitude/phase/coherence stack
SINGLE, STACK = "single", "stack"


def new_figure(layout: str):
    """An empty Figure of ``layout`` (:data:`SINGLE` 8.27 x 5.5 in, :data:`STACK` 8.27 x 7.5 in)."""
    plt = _plt()
    if layout == STACK:
        fig, _ = plt.subplots(3, 1, figsize=(8.27, 7.5), sharex=True, gridspec_kw={"height_ratios": [2, 1, 1]})
    else:
        fig, _ = plt.subplots(figsize=(8.27, 5.5))
    return fig


def dress(fig, title: str) -> None:
    """The session metadata as super-title and the page margins (legend room on the right);
    the log axes' minor ticks bundled (:func:`rig.minor_ticks.bundle`: the same marks, drawn
    for a fraction of the cost). Call it when the page's data are drawn."""
    from rig.minor_ticks import bundle

    fig.suptitle(title, fontsize=7.5)
    fig.subplots_adjust(left=0.1, right=getattr(fig, "rig_right_margin", 0.97), bottom=0.1, top=0.86, hspace=0.12)
    bundle(fig)


def blank(fig) -> None:
    """Take the data off a painted figure so that the next page can be painted on it: its lines,
    spans, texts and legends go, the axes with their ticks (costly to build) stay."""
    from rig.minor_ticks import unbundle

    unbundle(fig)
    for ax in fig.axes:
        for artist in [*ax.lines, *ax.patches, *ax.collections, *ax.texts]:
            artist.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.relim()  # no data left: the limits come from the next page's data alone
        ax.set_prop_cycle(None)  # colours start again at C0, as on a new axes


def vlines(ax, xs, label: str | None = None, **style) -> None:
    """Full-height vertical lines at ``xs`` (data units), as ``ax.axvline`` draws one each (the
    same pixels, the same data limits, one legend entry ``label``), as one broken line: one
    artist to lay out and draw instead of one per line (~5 ms each on a page)."""
    from matplotlib.lines import Line2D

    xs = np.asarray(xs, dtype=float)
    if xs.size == 0:
        return
    x = np.repeat(xs, 3)
    x[2::3] = np.nan
    y = np.tile([0.0, 1.0, np.nan], xs.size)
    ax.add_line(Line2D(x, y, transform=ax.get_xaxis_transform(), label=label, **style))


def _psd_figure(result, name: str, fig=None):
    s, f = result.summary, result.f
    sel = _sel(f)
    fig = fig or new_figure(SINGLE)
    ax = fig.axes[0]
    ax.loglog(f[sel], result.psd[name][sel], label="measured (Welch)", color="C0")
    unit = s["channels"][name]["unit"]
    title = f"PSD of {name}"
    if name in result.predicted:
        coh = result.drive_coherence.get(name)
        pred = masked(result.predicted[name], coh)
        ax.loglog(f[sel], pred[sel], label=f"scale model from the\nmeasured drive (drawn where\ndrive coherence ≥ {COHERENCE_MIN:g})",
                  color="C3", lw=1.2)
        cmp = s["model_comparison"][name]
        ax.axvspan(*cmp["band_hz"], color="C2", alpha=0.06, label="comparison band")
        bias = cmp.get("mean_db_error")
        title += (f": mean |error| {cmp['mean_abs_db_error']:.2f} dB"
                  + ("" if bias is None else f", mean error {bias:+.2f} dB")
                  + f" over {cmp['band_hz'][0]:g}-{cmp['band_hz'][1]:g} Hz")
    vlines(ax, s["bogie_base_anti_peaks_hz"], color="0.55", ls=":", lw=0.8, label="bogie-base anti-peaks")
    ax.set_title(title, fontsize=9, y=1.0)  # y given: no search for overlaps above the axes (there are none)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(psd_label(unit))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    fig.rig_right_margin = 0.74  # the legend sits right of the axes, off the data
    plain_log_ticks(ax)
    return fig


def _drives_figure(result, drives: list[str], fig=None):
    f = result.f
    sel = _sel(f)
    fig = fig or new_figure(SINGLE)
    ax = fig.axes[0]
    for n in drives:
        ax.loglog(f[sel], result.psd[n][sel], label=n, lw=1)
    ax.set_title("PSD of the drive loopbacks", fontsize=9, y=1.0)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(psd_label(result.summary["channels"][drives[0]]["unit"]))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.rig_right_margin = 0.97
    plain_log_ticks(ax)
    return fig


def _frf_figure(result, resp: str, fig=None):
    f = result.f
    sel = _sel(f)
    fig = fig or new_figure(STACK)
    ax1, ax2, ax3 = fig.axes
    unit = None
    for k, ((r, d), (H, coh)) in enumerate((key, v) for key, v in result.frf.items() if key[0] == resp):
        unit = result.summary["frf"][f"{r}/{d}"]["unit"]
        Hm = masked(H, coh)
        ax1.loglog(f[sel], np.abs(Hm[sel]), label=f"from {d}", lw=1, color=f"C{k}")
        ax2.semilogx(f[sel], np.degrees(np.angle(Hm[sel])), lw=0.8, color=f"C{k}")
        ax3.semilogx(f[sel], coh[sel], lw=1, color=f"C{k}")
    vlines(ax1, result.summary["bogie_base_anti_peaks_hz"], color="0.55", ls=":", lw=0.8)
    ax1.set_title(f"H1 FRF: {resp} from each drive loopback (single input; drawn where coherence "
                  f"≥ {COHERENCE_MIN:g})", fontsize=9, y=1.0)
    ax1.set_ylabel(f"|H1| ({pretty_unit(unit or '').replace('(V)', 'V')})")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.set_ylabel("phase (°)")
    ax2.set_ylim(-180, 180)
    ax2.set_yticks([-180, -90, 0, 90, 180])
    ax2.grid(True, which="both", alpha=0.3)
    ax3.axhline(COHERENCE_MIN, color="0.5", ls="--", lw=0.8)
    ax3.set_ylim(0, 1.02)
    ax3.set_ylabel("coherence (-)")
    ax3.set_xlabel("frequency (Hz)")
    ax3.grid(True, which="both", alpha=0.3)
    fig.rig_right_margin = 0.97
    for ax in fig.axes:
        plain_log_ticks(ax)
    return fig


def session_pages(result) -> list[tuple[str, str, object]]:
    """[(file stem, layout, paint)] for one :class:`rig.analyze_session.SessionResult`:
    ``paint(fig)`` draws the page on a blank figure of ``layout`` and returns it."""
    ch = result.summary["channels"]
    responses = [n for n in result.psd if not is_loopback(ch[n]["location"])]
    drives = [n for n in result.psd if is_loopback(ch[n]["location"])]
    pages = [(f"psd_{n}", SINGLE, lambda fig, n=n: _psd_figure(result, n, fig)) for n in responses]
    if drives:
        pages.append(("psd_drives", SINGLE, lambda fig: _drives_figure(result, drives, fig)))
    for n in responses:
        if any(r == n for r, _ in result.frf):
            pages.append((f"frf_{n}", STACK, lambda fig, n=n: _frf_figure(result, n, fig)))
    return pages


def session_figures(result) -> list[tuple[str, object]]:
    """[(file stem, matplotlib Figure)] for one :class:`rig.analyze_session.SessionResult`,
    one new figure each (``rig.report_pages.write_pages`` paints them on two reused ones)."""
    return [(stem, paint(new_figure(layout))) for stem, layout, paint in session_pages(result)]


def comparison_figures(results: list, stems: list[str], rows: list[dict]) -> list[tuple[str, object]]:
    """Overlays of the sessions' PSDs per common response channel and the key-figure table
    (``rows``: one ``rig.analyze_session.key_figures`` row per session)."""
    plt = _plt()
    common = [n for n in results[0].psd if all(n in r.psd for r in results)
              and not is_loopback(results[0].summary["channels"][n]["location"])]
    figs = []
    for n in common:
        fig, ax = plt.subplots(figsize=(8.27, 5.5))
        for k, r in enumerate(results):
            sel = _sel(r.f)
            ax.loglog(r.f[sel], r.psd[n][sel], color=f"C{k}", lw=1, label=_label(r.summary))
            if n in r.predicted:
                ax.loglog(r.f[sel], r.predicted[n][sel], color=f"C{k}", lw=0.8, ls="--")
        ax.set_title(f"PSD of {n}: measured (solid), scale model from measured drive (dashed)", fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD ({results[0].summary['channels'][n]['unit']})²/Hz")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        plain_log_ticks(ax)
        figs.append((f"overlay_psd_{n}", fig))
    unit = pretty_unit(results[0].summary["channels"].get(rows[0]["comfort_channel"] or "", {}).get("unit", ""))
    cols = ["session", "rod", "class", "speed (km/h)", f"rms ({unit or '-'})", "a_w (m/s²)", "N_MVz (-)",
            "mean |err| (dB)", "peaks (Hz)"]

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    cells = [[stem, {True: "yes", False: "no"}.get(r["traction_rod"], "-"), fmt(r["track_class"], "d"),
              fmt(r["speed_kmh_full_scale"], "g"), fmt(r["rms"], ".4g"), fmt(r["a_w"], ".4f"),
              fmt(r["N_MVz"], ".3f"), fmt(r["mean_abs_db_error"], ".2f"),
              " ".join(f"{p:.2f}" for p in (r["peak_frequencies_hz"] or []))] for stem, r in zip(stems, rows)]
    fig, ax = plt.subplots(figsize=(8.27, 1.3 + 0.3 * len(rows)))
    ax.axis("off")
    widths = [0.16, 0.05, 0.05, 0.09, 0.1, 0.09, 0.08, 0.1, 0.2]
    table = ax.table(cellText=cells, colLabels=cols, loc="upper center", cellLoc="center", colWidths=widths)
    table.auto_set_font_size(False)
    table.set_fontsize(7)
    table.scale(1, 1.4)
    ax.set_title(f"Key figures ({rows[0]['comfort_channel'] or 'no comfort channel'}; a_w, N_MVz at full scale)",
                 fontsize=9)
    caveat = (results[0].summary.get("comfort_full_scale") or {}).get("full_scale_caveat")
    if caveat:
        import textwrap

        fig.text(0.5, 0.02, "\n".join(textwrap.wrap(caveat, 130)), ha="center", va="bottom", fontsize=6.5)
    figs.append(("comparison_table", fig))
    return figs


def comparison_title(results: list) -> str:
    names = ", ".join(Path(r.summary["file"]).name for r in results)
    return f"Comparison of {len(results)} sessions: {names}"[:200]


def write_figures(figs: list[tuple[str, object]], folder: Path, summary: dict | None, png: bool = True,
                  pdf: Path | None = None, title: str | None = None) -> dict:
    """Save each figure as ``folder/<stem>.png`` and/or as one page of ``pdf``; closes them.

    The super-title is the session metadata (``summary``) or, for comparisons, a list of
    the sessions. Returns {"png": [paths], "pdf": path or None}."""
    plt = _plt()
    from matplotlib.backends.backend_pdf import PdfPages

    title = title or (session_title(summary) if summary else "Comparison of sessions")
    written = []
    pages = PdfPages(pdf, metadata={"Title": title.replace("\n", " - "), "Creator": "rig analyze"}) if pdf else None
    try:
        if pages is not None and summary is not None:  # one session: its numbers come first
            from rig.report_summary import summary_page

            page = summary_page(summary)
            pages.savefig(page)
            plt.close(page)
        for stem, fig in figs:
            dress(fig, title)
            if png:
                path = Path(folder) / f"{safe_name(stem, 'figure')}.png"  # stems hold channel names
                fig.savefig(path, dpi=110)
                written.append(str(path))
            if pages is not None:
                pages.savefig(fig)
            plt.close(fig)
    finally:
        if pages is not None:
            pages.close()
    return {"png": written, "pdf": str(pdf) if pdf else None}
