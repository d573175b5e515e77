"""The minor ticks and gridlines of a log axis drawn as one line each, not one Tick per position.

matplotlib draws every tick as its own group of artists (a tick mark, an unused second mark,
a gridline, two labels), and a log axis has 20-40 minor ticks: on the report's pages they were
about half of each page's drawing. When none of an axis's minor ticks carries a label (a log
axis spanning two decades or more, as every page of the report), :func:`bundle` draws the
same marks and gridlines at the same positions with the same properties as two
:class:`~matplotlib.lines.Line2D` (tick marks as markers, gridlines as one broken line), and
turns the axis's own minor ticks off; :func:`unbundle` puts the figure back as it was. An axis
whose minor ticks have labels keeps matplotlib's ticks.
"""
from __future__ import annotations

import numpy as np

#: relative tolerance of matplotlib's "tick inside the view interval" test
_RTOL = 1e-10


def _drawn_minor_locs(axis) -> np.ndarray:
    """The minor tick positions matplotlib would draw on ``axis`` (data units, shape (n,)):
    its minor locator's, less those on a major tick, inside the view interval."""
    locs = np.asarray(axis.get_minorticklocs(), dtype=float)
    low, high = sorted(axis.get_view_interval())
    transform = axis.get_transform()
    lo_t, hi_t = transform.transform(np.array([low, high]))
    with np.errstate(invalid="ignore", divide="ignore"):
        locs_t = transform.transform(locs) if locs.size else locs
    margin = _RTOL * (hi_t - lo_t)
    return locs[(locs_t >= lo_t - margin) & (locs_t <= hi_t + margin)]


def _bundled_lines(axis, locs: np.ndarray) -> list:
    """Line2D copies of a minor tick's visible mark(s) and gridline, at all of ``locs``."""
    from matplotlib.lines import Line2D

    proto = axis.get_minor_ticks(1)[0]  # carries the axis's minor tick parameters (grid on, sizes)
    is_x = axis.axis_name == "x"
    lines = []
    for part, across in ((proto.gridline, None), (proto.tick1line, 0.0), (proto.tick2line, 1.0)):
        if not part.get_visible():
            continue
        if across is None:  # gridline: from one side of the axes to the other, one piece a position
            along = np.repeat(locs, 3)
            along[2::3] = np.nan
            other = np.tile([0.0, 1.0, np.nan], locs.size)
        else:  # tick marks: a marker at each position on the spine
            along, other = locs, np.full(locs.size, across)
        line = Line2D(along, other) if is_x else Line2D(other, along)
        line.update_from(part)
        line.set_zorder(axis.get_zorder())
        line.rig_minor_bundle = True
        lines.append(line)
    return lines


def bundle(fig) -> None:
    """Draw the unlabelled minor ticks of every log axis of ``fig`` as bundled lines (call when
    the page's data are all drawn: the positions depend on the view limits)."""
    from matplotlib.ticker import NullLocator

    todo = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() != "log" or getattr(axis, "rig_minor_locator", None) is not None:
                continue
            locs = _drawn_minor_locs(axis)
            if any(axis.get_minor_formatter().format_ticks(list(locs))):
                continue  # labelled minor ticks: matplotlib's own
            todo.append((ax, axis, locs))
    # shared axes share their locators: read all positions first, then turn the ticks off
    for ax, axis, locs in todo:
        for line in _bundled_lines(axis, locs):
            ax.add_artist(line)  # not add_line: these must not count as data for the limits
            line.set_clip_on(False)  # as a tick's: not clipped to the axes (the marks are outside)
    for ax, axis, _ in todo:
        axis.rig_minor_locator = (axis.get_minor_locator(), axis.isDefault_minloc)
    for ax, axis, _ in todo:
        axis.set_minor_locator(NullLocator())


def unbundle(fig) -> None:
    """Undo :func:`bundle`: the bundled lines go, the axes get their minor locators back."""
    for ax in fig.axes:
        for line in [a for a in ax.get_children() if getattr(a, "rig_minor_bundle", False)]:
            line.remove()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            saved = getattr(axis, "rig_minor_locator", None)
            if saved is not None:
                axis.set_minor_locator(saved[0])
                axis.isDefault_minloc = saved[1]
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            axis.rig_minor_locator = None
