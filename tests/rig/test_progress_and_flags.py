"""Progress on long work and the flags every command shares, through real processes:
plain lines when stderr is a pipe, the live rich table on a pseudo-terminal, --quiet and
--verbose, a closed stdout pipe, the old --no-plot spelling."""
from __future__ import annotations

import os
import re
import select
import subprocess
import sys
import time

from tests.conftest import rig_env, run_rig


def test_realtime_session_prints_progress_lines_when_not_on_a_terminal(tmp_path):
    out = tmp_path / "s.h5"
    proc = run_rig("run", "--realtime", "--duration", "8", "--out", out, "--no-figures", timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("rig run:")]
    assert len(lines) >= 2, proc.stderr  # every 5 s of an 8 s session (at 5 s), and the last one
    elapsed = [float(re.match(r"rig run:\s+([\d.]+)/8.0 s", ln).group(1)) for ln in lines]
    assert elapsed == sorted(elapsed) and elapsed[0] < 8.0 and elapsed[-1] == 8.0
    last = lines[-1]
    assert " done " in last and "level" in last
    # each limited channel with rms and peak against its limit (the packaged rig: 0.9 and 1.9 m/s^2)
    assert re.search(r"carbody_centre_z rms [\d.e-]+ peak [\d.e-]+/0\.9 m/s\^2", last), last
    assert re.search(r"bogie_front_z rms [\d.e-]+ peak [\d.e-]+/1\.9 m/s\^2", last), last
    assert "nearest limit: " in last
    assert "\r" not in proc.stderr  # no carriage-return animation in a log


def test_session_on_a_terminal_shows_the_live_table(tmp_path):
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "rig", "run", "--duration", "4", "--out", str(tmp_path / "s.h5"),
                             "--no-figures"], stdin=slave, stdout=slave, stderr=slave, env=rig_env(), close_fds=True)
    os.close(slave)
    chunks, deadline = [], time.monotonic() + 120
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    os.close(master)
    assert proc.wait(30) == 0
    text = b"".join(chunks).decode("utf-8", "replace")
    assert "peak lim" in text and "% lim" in text and "carbody_centre_z" in text, text[-2000:]
    assert "rig run:" not in text  # the plain lines are for logs only


def test_quiet_prints_nothing_and_verbose_prints_the_events(tmp_path):
    quiet = run_rig("run", "--quiet", "--duration", "4", "--out", tmp_path / "q.h5", "--no-figures")
    assert quiet.returncode == 0 and quiet.stdout == "" and quiet.stderr == "", (quiet.stdout, quiet.stderr)
    assert (tmp_path / "q.h5").exists()
    loud = run_rig("run", "--verbose", "--duration", "4", "--out", tmp_path / "v.h5", "--no-figures")
    assert loud.returncode == 0, loud.stderr
    assert re.search(r"event\s+0\.000 s\s+start:", loud.stdout) and "stop: completed" in loud.stdout
    both = run_rig("run", "--quiet", "--verbose", "--out", tmp_path / "x.h5")
    assert both.returncode == 2 and "not allowed with argument" in both.stderr and not (tmp_path / "x.h5").exists()


def test_old_no_plot_spelling_still_skips_the_analysis(tmp_path):
    proc = run_rig("run", "--duration", "4", "--out", tmp_path / "s.h5", "--no-plot")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "s-analysis").exists() and "report:" not in proc.stdout


def test_closed_stdout_pipe_is_a_clean_exit(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "rig", "excitation", "--duration", "20", "--out",
                             str(tmp_path / "x")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=rig_env())
    proc.stdout.close()  # the reader is gone before the first line (as `rig excitation | head -0`)
    err = proc.stderr.read().decode()
    assert proc.wait(120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_command_line_overrides_are_named_as_flags_in_errors(tmp_path):
    out = tmp_path / "s.h5"
    speed = run_rig("run", "--speed-kmh", "-5", "--out", out)
    assert speed.returncode == 2 and not out.exists()
    assert speed.stderr.strip().splitlines() == [
        "rig run: --speed-kmh -5: must be a finite number in (0, 1000] km/h (it sets [excitation] speed_kmh of "
        "session.toml)"]
    short = run_rig("run", "--duration", "1", "--out", out)
    assert short.returncode == 2 and not out.exists()
    assert "--duration 1: must be >= 2 x ramp_s = 4 s" in short.stderr and len(short.stderr.splitlines()) == 1


def test_missing_driver_gives_the_same_exit_status_from_check_and_run(tmp_path):
    env_out = tmp_path / "s.h5"
    run = run_rig("run", "--backend", "bmcm", "--skip-pretest", "--out", env_out, "--no-figures")
    check = run_rig("check", "--backend", "bmcm", "--out", tmp_path / "chk")
    assert run.returncode == check.returncode == 2, (run.stderr, check.stderr)
    for proc in (run, check):
        assert len(proc.stderr.strip().splitlines()) == 1 and "LIBAD4" in proc.stderr
    assert not env_out.exists()


def test_every_command_takes_quiet_and_verbose_and_says_what_out_is():
    from rig.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        flags = {o for a in p._actions for o in a.option_strings}
        assert {"--quiet", "--verbose"} <= flags, name
        out = next((a for a in p._actions if "--out" in a.option_strings), None)
        if out is not None:  # a file for `run` (the session) and `check` (its report), a folder elsewhere
            assert out.metavar == {"run": "FILE.h5", "check": "FILE.json"}.get(name, "DIR"), (name, out.metavar)


def test_analysis_of_a_large_file_reports_progress(default_session_file):
    import io

    from rig.analyze_session import AnalysisOptions, compute
    from rig.session_file import open_session

    err = io.StringIO()  # not a terminal: plain lines
    with open_session(default_session_file) as sf:
        import contextlib

        with contextlib.redirect_stderr(err):
            compute(sf, AnalysisOptions(chunk_samples=4000))  # 120000 samples: 30 chunks, over the threshold
            compute(sf, AnalysisOptions())  # one chunk: nothing to report
    lines = err.getvalue().splitlines()
    assert lines and all(ln.startswith(f"rig analyze {default_session_file.name}: ") for ln in lines), lines
    assert re.match(r".*: 30/30 \(60 s of 60 s\)", lines[-1]), lines
