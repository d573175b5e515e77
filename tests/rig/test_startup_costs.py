"""Start-up and fixed costs (issue #20): commands that draw nothing import no plotting or Qt
(checked in real `rig` processes), and the fast report path writes the same pages as the
straightforward one: reused figures against one new figure per page, the PDF in a forked
child against written in this process, plain-text log tick labels against matplotlib's."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import rig_env

HEAVY = ("matplotlib", "PySide6", "pyqtgraph", "scipy.signal")

_PROBE = """
import json, sys
from rig.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
heavy = [m for m in sys.modules if m.split(".")[0] in ("matplotlib", "PySide6", "pyqtgraph", "h5py", "scipy")
         or m.startswith("scipy.signal")]
print(json.dumps({"code": code, "modules": sorted(heavy)}), file=sys.stderr)
"""


def _imports_of(*argv: str, cwd=None) -> tuple[int, set[str], str]:
    proc = subprocess.run([sys.executable, "-c", _PROBE, *argv], env=rig_env(), capture_output=True, text=True,
                          timeout=120, cwd=cwd)
    report = json.loads(proc.stderr.strip().splitlines()[-1])
    return report["code"], set(report["modules"]), proc.stdout


@pytest.mark.parametrize("argv", [("--help",), ("sim", "truth", "--unit", "3"), ("recover", "--help")])
def test_commands_that_draw_nothing_import_no_plotting_qt_or_signal_processing(argv):
    code, modules, out = _imports_of(*argv)
    assert code == 0
    assert not [m for m in modules if m.split(".")[0] in HEAVY or m.startswith("scipy.signal")], sorted(modules)
    if argv == ("--help",):  # the command list needs no model, no HDF5
        assert not [m for m in modules if m.split(".")[0] in ("scipy", "h5py")], sorted(modules)
        from rig.cli import COMMAND_MODULES

        for name in COMMAND_MODULES:  # every command still listed with its help
            assert name.split("cmd_")[1] in out
    if argv[0] == "sim":
        assert json.loads(out)["unit"] == 3


def test_rig_recover_of_a_file_imports_no_plotting_or_qt(tmp_path, default_session_file):
    import shutil

    copy = tmp_path / "s.h5"
    shutil.copy(default_session_file, copy)
    code, modules, _ = _imports_of("recover", str(copy))
    assert code in (0, 2)  # a closed file: nothing to recover is still an answer, not a traceback
    assert "h5py" in modules  # it did open the file
    assert not [m for m in modules if m.split(".")[0] in HEAVY or m.startswith("scipy.signal")], sorted(modules)


def test_lazy_parser_still_builds_every_commands_arguments():
    from rig.cli import build_parser

    full = build_parser()
    identify = build_parser(["identify", "--help"])
    run = build_parser(["run"])
    sub_full = next(a for a in full._actions if a.dest == "command").choices
    sub_id = next(a for a in identify._actions if a.dest == "command").choices
    sub_run = next(a for a in run._actions if a.dest == "command").choices
    assert set(sub_full) == set(sub_id) == set(sub_run)
    assert [a.dest for a in sub_id["identify"]._actions] == [a.dest for a in sub_full["identify"]._actions]
    assert [a.dest for a in sub_run["run"]._actions] == [a.dest for a in sub_full["run"]._actions]
    assert len(sub_run["identify"]._actions) == 1  # only -h: not the invoked command
    args = run.parse_args(["run", "--duration", "2", "--quiet"])
    assert args.duration == 2.0 and args.quiet and args.command == "run"


def test_plain_log_labels_are_matplotlibs_labels_as_text():
    from matplotlib.ticker import LogFormatterSciNotation

    from rig.mpl import plain_log_label

    fmt = LogFormatterSciNotation()
    assert plain_log_label(fmt(1e-3)) == "10⁻³"
    assert plain_log_label(fmt(100.0)) == "10²"
    assert plain_log_label(fmt(1.0)) == "10⁰"
    assert plain_log_label(r"$\mathdefault{2\times10^{-12}}$") == "2×10⁻¹²"
    assert plain_log_label("") == "" and plain_log_label("5 Hz") == "5 Hz"
    assert plain_log_label(r"$\mathdefault{\alpha}$") == r"$\mathdefault{\alpha}$"  # not ours: left as mathtext


def test_plain_log_axis_has_the_same_ticks_and_labels_as_the_default(tmp_path):
    from rig.mpl import plain_log_label, plain_log_ticks, pyplot

    plt = pyplot()
    labels = []
    for plain in (False, True):
        fig, ax = plt.subplots()
        ax.loglog([0.7, 3.0], [2e-7, 4e-6])  # less than two decades on x: minor ticks get labels too
        if plain:
            plain_log_ticks(ax)
        fig.canvas.draw()
        labels.append([(t.get_position(), t.get_text()) for axis in (ax.xaxis, ax.yaxis)
                       for t in axis.get_ticklabels(which="both")])
        plt.close(fig)
    default, plain = labels
    assert [p for p, _ in plain] == [p for p, _ in default]
    assert [t for _, t in plain] == [plain_log_label(t) for _, t in default]
    assert any("×" in t for _, t in plain) and not any("$" in t for _, t in plain)


@pytest.fixture(scope="module")
def analysed_result(default_session_file):
    from rig.analyze_session import AnalysisOptions, compute
    from rig.session_file import open_session

    with open_session(default_session_file) as sf:
        return compute(sf, AnalysisOptions())


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def _pdf_text(path) -> list[str]:
    from pypdf import PdfReader

    return [page.extract_text() for page in PdfReader(str(path)).pages]


def test_reused_figures_and_the_forked_report_write_the_same_pages(analysed_result, tmp_path):
    from rig.report import session_figures, session_pages, session_title, write_figures
    from rig.report_pages import write_pages

    from rig.forked import can_fork

    assert can_fork()  # this test checks the forked path (2 cores here, no other thread)
    r = analysed_result
    title = session_title(r.summary)
    one_by_one, parallel, serial = tmp_path / "new-figure-each", tmp_path / "parallel", tmp_path / "serial"
    for d in (one_by_one, parallel, serial):
        d.mkdir()
    ref = write_figures(session_figures(r), one_by_one, r.summary, pdf=one_by_one / "report.pdf")
    par = write_pages(session_pages(r), parallel, r.summary, title, pdf=parallel / "report.pdf", parallel=True)
    ser = write_pages(session_pages(r), serial, r.summary, title, pdf=serial / "report.pdf", parallel=False)
    names = [p.rsplit("/", 1)[1] for p in ref["png"]]
    assert len(names) == 7 and [p.rsplit("/", 1)[1] for p in par["png"]] == names
    assert [p.rsplit("/", 1)[1] for p in ser["png"]] == names
    for name in names:  # the same pixels: reusing a figure leaves nothing of the previous page
        a = _pixels(one_by_one / name)
        assert np.array_equal(a, _pixels(parallel / name)), name
        assert np.array_equal(a, _pixels(serial / name)), name
    text = _pdf_text(one_by_one / "report.pdf")
    assert len(text) == 8 and "Session summary" in text[0] and "PSD of" in text[1]
    assert _pdf_text(parallel / "report.pdf") == text == _pdf_text(serial / "report.pdf")


def test_a_failing_forked_report_is_an_error_naming_the_report(analysed_result, tmp_path):
    from rig.report import session_pages, session_title
    from rig.report_pages import write_pages

    r = analysed_result
    pdf = tmp_path / "no-such-folder" / "report.pdf"
    with pytest.raises(OSError, match="report.pdf: writing it failed.*No such file"):
        write_pages(session_pages(r)[:1], tmp_path, r.summary, session_title(r.summary), pdf=pdf, parallel=True)
    assert not pdf.exists()
