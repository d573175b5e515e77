"""Figures of the reproduction in the paper's layout (Fig 7, 9, 10, 11) and the no-yaw-damper
rod-force PSD check, PNG via matplotlib Agg.

Input: the dict of :func:`analysis.reproduce.run_study`. Output: paths of the written files.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from analysis.plot_labels import plain_log_ticks  # noqa: E402

LABELS = {"centre": "floor centre", "front_bogie": "above front bogie", "wall_front_bogie": "near wall, above front bogie"}


def _psd_axes(ax, title):
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD of vertical acceleration (m²/s⁴/Hz)")
    ax.set_yscale("log")
    ax.set_xlim(0, 40)
    ax.set_title(title, y=1.0)
    ax.grid(True, which="both", alpha=0.3)


def fig7(r: dict, path: Path) -> Path:
    c = r["curves"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, station in zip(axes, ("centre", "front_bogie")):
        for key, label, style in (("baseline_300", "linear rod 5.77e6 N/m (EL)", "-"),
                                  ("nonlinear_el_300", "Table 1 rod, equivalent linearisation", "--"),
                                  ("nonlinear_td_300", "Table 1 rod, time domain (Welch)", ":")):
            ax.plot(c[key]["frequency_hz"], c[key][station], style, label=label)
        _psd_axes(ax, f"Fig 7{'ab'[station != 'centre']}: {LABELS[station]}, 300 km/h")
    axes[0].legend(fontsize=8)
    return _save(fig, path)


def fig9(r: dict, path: Path) -> Path:
    g = r["grid"]
    a = np.array(g["a_w"])
    values = np.array(g["values"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    speeds = g["speeds_kmh"]
    shown = [i for i, v in enumerate(speeds) if v in (200, 250, 300, 360) or len(speeds) <= 6]
    for ax, station in zip(axes, ("centre", "front_bogie")):
        k = g["stations"].index(station)
        for i in shown:
            ax.semilogx(values, a[i, :, k], label=f"{speeds[i]:.0f} km/h")
        ax.axvline(5.77e6 if g["design_variable"] == "linear_kt" else 1.0, color="grey", ls=":", lw=1)
        ax.set_xlabel("traction-rod stiffness k_t (N/m)" if g["design_variable"] == "linear_kt" else "curve scale")
        ax.set_ylabel("a_w (m/s²)")
        ax.set_title(f"Fig 9{'ab'[station != 'centre']}: {LABELS[station]}", y=1.0)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    return _save(fig, path)


def fig10(r: dict, path: Path) -> Path:
    s = r["a_w_vs_speed"]
    h = r["at_300kmh"]
    c = r["curves"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    axes[0].plot(s["speeds_kmh"], s["baseline"]["centre"], "o-", label=f"k_t = {h['kt_baseline']:.3g}")
    axes[0].plot(s["speeds_kmh"], s["optimum_300kmh"]["centre"], "s--", label=f"k_t = {h['kt_optimal']:.3g} (optimum at 300)")
    axes[0].set_xlabel("speed (km/h)")
    axes[0].set_ylabel("a_w at floor centre (m/s²)")
    axes[0].set_title("Fig 10a: ride index, baseline and optimum", y=1.0)
    axes[0].grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    for key, label, style in (("baseline_300", "baseline 300 km/h", "-"), ("optimum_300", "optimum 300 km/h", "--"),
                              ("baseline_250", "baseline 250 km/h", "-"), ("optimum_250", "optimum 250 km/h", "--")):
        axes[1].plot(c[key]["frequency_hz"], c[key]["centre"], style, label=label)
    _psd_axes(axes[1], "Fig 10b: floor centre")
    axes[1].legend(fontsize=8)
    return _save(fig, path)


def fig11(r: dict, path: Path) -> Path:
    s = r["a_w_vs_speed"]
    w = r["wall_comparison"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    axes[0].plot(s["speeds_kmh"], s["baseline"]["front_bogie"], "o-", label="baseline")
    axes[0].plot(s["speeds_kmh"], s["optimum_300kmh"]["front_bogie"], "s--", label="optimum at 300 km/h (centre)")
    axes[0].set_xlabel("speed (km/h)")
    axes[0].set_ylabel("a_w above front bogie (m/s²)")
    axes[0].set_title("Fig 11a: above the front bogie", y=1.0)
    axes[0].grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    a = np.array(w["a_w"])
    axes[1].semilogx(w["values"], a[:, 0], color="grey", label="centreline")
    axes[1].semilogx(w["values"], a[:, 1], color="black", lw=2.5, label="near the wall")
    axes[1].set_xlabel("traction-rod stiffness k_t (N/m)" if r["grid"]["design_variable"] == "linear_kt"
                       else "Table 1 curve scale (-)")
    axes[1].set_ylabel("a_w above front bogie (m/s²)")
    axes[1].set_title("Fig 11b: centreline vs wall, 300 km/h, cross-level on", y=1.0)
    axes[1].grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=8)
    return _save(fig, path)


def fig_no_yaw_rod_force(r: dict, path: Path) -> Path:
    """Front rod-force PSD without yaw dampers: equivalent linearisation against the time domain."""
    c = r["no_yaw_damper_validation"]["psd_curves"]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.semilogy(c["frequency_hz_el"], c["force_el"], label="equivalent linearisation, k_eq^2 G_delta")
    ax.semilogy(c["frequency_hz_td"], c["force_td"], "--", label="time domain (Welch)")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("front rod-force PSD (N²/Hz)")
    ax.set_xlim(0, 40)
    ax.set_title("Table 1 rod, no yaw damper, 300 km/h", y=1.0)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    for ax in fig.axes:
        plain_log_ticks(ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: (function, file name) of every figure, in order
FIGURES = ((fig7, "fig7_psd_300kmh.png"), (fig9, "fig9_ride_index_vs_kt.png"),
           (fig10, "fig10_baseline_vs_optimum.png"), (fig11, "fig11_centre_vs_wall.png"),
           (fig_no_yaw_rod_force, "no_yaw_rod_force_psd.png"))


def write_figures(r: dict, out_dir: Path, which: slice = slice(None)) -> list[Path]:
    """Write the figures (``which``: a part of :data:`FIGURES`); returns their paths."""
    return [fn(r, Path(out_dir) / name) for fn, name in FIGURES[which]]
