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


# The forked paths run in a fresh process: this one may hold threads of earlier tests, and
# then (rightly) does not fork.
_PAGES = """
import json, sys
from pathlib import Path
from rig.analyze_session import AnalysisOptions, compute
from rig.forked import can_fork
from rig.report import session_figures, session_pages, session_title, write_figures
from rig.report_pages import write_pages
from rig.session_file import open_session

with open_session(sys.argv[1]) as sf:
    r = compute(sf, AnalysisOptions())
out = Path(sys.argv[2])
title = session_title(r.summary)
done = {"can_fork": can_fork()}
d = out / "new-figure-each"; d.mkdir()
done["one_by_one"] = write_figures(session_figures(r), d, r.summary, pdf=d / "report.pdf")["png"]
for name, parallel in (("parallel", True), ("serial", False), ("warm", True)):
    if name == "warm":
        from rig.report_pages import warm, warmed_layouts
        warm()
        done["warmed"] = warmed_layouts()
    d = out / name; d.mkdir()
    done[name] = write_pages(session_pages(r), d, r.summary, title, pdf=d / "report.pdf", parallel=parallel)["png"]
try:
    write_pages(session_pages(r)[:1], out, r.summary, title, pdf=out / "no-such-folder" / "report.pdf")
except OSError as exc:
    done["failure"] = str(exc)
print(json.dumps(done))
"""


@pytest.fixture(scope="module")
def written_pages(default_session_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("pages")
    proc = subprocess.run([sys.executable, "-c", _PAGES, str(default_session_file), str(out)], env=rig_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, json.loads(proc.stdout.strip().splitlines()[-1])


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def _pdf_text(path) -> list[str]:
    from pypdf import PdfReader

    return [page.extract_text() for page in PdfReader(str(path)).pages]


def test_reused_figures_and_the_forked_report_write_the_same_pages(written_pages):
    out, done = written_pages
    assert done["can_fork"]  # the forked path was the one taken (2 cores, one thread)
    names = [p.rsplit("/", 1)[1] for p in done["one_by_one"]]
    assert len(names) == 7
    assert done["warmed"] == ["single", "stack"]
    for path in ("parallel", "serial", "warm"):
        assert [p.rsplit("/", 1)[1] for p in done[path]] == names
    for name in names:  # the same pixels: reusing a figure (or a warmed one) leaves nothing of the previous page
        a = _pixels(out / "new-figure-each" / name)
        for path in ("parallel", "serial", "warm"):
            assert np.array_equal(a, _pixels(out / path / name)), (path, name)
    text = _pdf_text(out / "new-figure-each" / "report.pdf")
    assert len(text) == 8 and "Session summary" in text[0] and "PSD of" in text[1]
    for path in ("parallel", "serial", "warm"):
        assert _pdf_text(out / path / "report.pdf") == text, path
    # the page text is text, the tick labels' superscripts and the symbols included (Type 3 fonts
    # of matplotlib >= 3.11 map each glyph back to Unicode, as TrueType does)
    assert "10⁻" in text[1] and "≥ 0.5" in text[1] and "(m/s²)" in text[1]
    assert "frequency (Hz)" in text[5] and "phase (°)" in text[5]


def test_a_failing_forked_report_is_an_error_naming_the_report(written_pages):
    out, done = written_pages
    assert "report.pdf: writing it failed" in done["failure"] and "No such file" in done["failure"]
    assert not (out / "no-such-folder").exists()


_TWO = """
import json, os, sys, time
from pathlib import Path
from rig.forked import can_fork, in_two_processes

tmp = Path(sys.argv[1])
there_file, late = tmp / "there.txt", tmp / "late.txt"
result = in_two_processes(lambda: "here", lambda: there_file.write_text(str(os.getpid())), "there.txt")

def there():
    time.sleep(1.5)
    late.write_text("the child outlived a failed parent")

def here():
    raise ValueError("this side failed")

try:
    in_two_processes(here, there, "late.txt")
    raised = ""
except ValueError as exc:
    raised = str(exc)
time.sleep(2.5)
print(json.dumps({"can_fork": can_fork(), "result": result, "pid": os.getpid(), "there_pid": int(there_file.read_text()),
                  "raised": raised, "late_written": late.exists()}))
"""


def test_two_processes_do_both_parts_and_a_failing_parent_kills_the_child(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _TWO, str(tmp_path)], env=rig_env(), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    done = json.loads(proc.stdout.strip().splitlines()[-1])
    assert done["can_fork"] and done["result"] == "here"
    assert done["there_pid"] != done["pid"]  # written by another process
    assert done["raised"] == "this side failed" and not done["late_written"]
