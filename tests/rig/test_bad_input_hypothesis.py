"""Bad input everywhere (hypothesis): malformed configs given to `rig run`, truncated, corrupt
and foreign HDF5 files given to `rig analyze`. Every rejected input gets exit status 2, one
line on stderr, no traceback and no output at all; an input that happens to be valid runs
to completion. The CLI entry point `rig.cli.main` is called in-process (same code path as
the `rig` command, minus the interpreter start); a few cases also go through a real process.

Each test prints how many inputs it tried and how they ended (``pytest -s`` shows it)."""
from __future__ import annotations

import collections
import json
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tomllib
from rig.cli import main
from rig.config import default_path

MAX_EXAMPLES = 60
HDF5_EXAMPLES = 40  # each bad file costs rig analyze's HDF5 probe child (~0.5 s); the campaign script runs more
SETTINGS = dict(max_examples=MAX_EXAMPLES, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

BASE_SESSION = """
[session]
duration_s = 1.0
sample_rate_hz = 2000.0
block_size = 200
seed = 2
ramp_s = 0.2

[excitation]
track_class = 6
speed_kmh = 300.0
"""


def call(argv, capsys) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, err


def assert_clean_rejection(code: int, err: str, outputs: list[Path]) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].strip()
    for p in outputs:
        assert not p.exists(), f"partial output {p}"


# -- malformed configs ----------------------------------------------------------------------------------------------
def toml_value():
    scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                        st.booleans(), st.text(max_size=12), st.just(0), st.just(-1.0), st.just(1e308))
    return st.one_of(scalars, st.lists(scalars, max_size=4), st.dictionaries(st.text("abc_", min_size=1, max_size=5),
                                                                              scalars, max_size=3))


def dump(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if value != value else ("inf" if value == float("inf") else "-inf" if value == -float("inf")
                                             else repr(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(dump(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {dump(v)}" for k, v in value.items()) + "}"


def to_toml(data: dict) -> str:
    out = []
    for table, body in data.items():
        if table == "channels":
            for ch in body:
                out.append("[[channels]]")
                out += [f"{k} = {dump(v)}" for k, v in ch.items()]
        elif isinstance(body, dict) and all(isinstance(v, dict) for v in body.values()) and table == "backend":
            for name, opts in body.items():
                out.append(f"[backend.{name}]")
                out += [f"{k} = {dump(v)}" for k, v in opts.items()]
        elif isinstance(body, dict):
            out.append(f"[{table}]")
            out += [f"{k} = {dump(v)}" for k, v in body.items()]
        else:
            out.insert(0, f"{table} = {dump(body)}")
    return "\n".join(out) + "\n"


# every safety-relevant number of the configs (rig.config_limits), with values that used to
# switch a limit off or overflow: nan, inf, zero, negative, absurdly large or small
SAFETY_KEYS = [("rig", t, k) for t, k in (("amplifier", "load_resistance_ohm"), ("amplifier", "gain_a_per_v"),
                                          ("amplifier", "max_current_a"), ("amplifier", "max_output_voltage_v"),
                                          ("shakers", "force_constant_n_per_a"), ("shakers", "max_force_n"),
                                          ("shakers", "max_stroke_m"), ("shakers", "metres_per_volt"),
                                          ("daq", "ao_range_v"), ("rig", "scale_factor"),
                                          ("model", "extra_mode_damping"), ("model", "n_bending_modes"))] + \
    [("session", t, k) for t, k in (("session", "ramp_down_max_s"), ("session", "ramp_s"),
                                    ("session", "block_size"), ("session", "sample_rate_hz"),
                                    ("session", "duration_s"), ("excitation", "speed_kmh"),
                                    ("excitation", "highpass_hz"), ("excitation", "fra_k"))] + \
    [("channel", None, k) for k in ("abort_peak_units", "abort_rms_units", "range_v", "sensitivity_v_per_unit")]
SAFETY_VALUES = st.one_of(st.sampled_from([float("nan"), float("inf"), -float("inf"), 0, 0.0, -1.0, 1e300, 1e-300,
                                           1000.0, 2e8, 2**63, -2**63, 5e-324]),
                          st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70))


@st.composite
def config_case(draw):
    rig = tomllib.loads(default_path("sim-rig.toml").read_text())
    session = tomllib.loads(BASE_SESSION)
    which = draw(st.sampled_from(["rig", "session", "both", "garbage", "channel", "faults", "safety", "safety",
                                  "deep", "huge-int"]))
    rig_text = session_text = None
    if which == "safety":
        file, table, key = draw(st.sampled_from(SAFETY_KEYS))
        if file == "channel":
            rig["channels"][draw(st.integers(0, len(rig["channels"]) - 1))][key] = draw(SAFETY_VALUES)
        else:
            (rig if file == "rig" else session).setdefault(table, {})[key] = draw(SAFETY_VALUES)
    elif which == "deep":  # arrays or inline tables nested far beyond any real config (RecursionError)
        depth = draw(st.sampled_from([33, 200, 999, 1500, 5000]))
        value = ("[" * depth + "1" + "]" * depth) if draw(st.booleans()) else ("{a = " * depth + "1" + "}" * depth)
        text = f"deep = {value}\n"
        if draw(st.booleans()):
            rig_text = (text + to_toml(rig)).encode()
        else:
            session_text = (text + to_toml(session)).encode()
    elif which == "huge-int":  # more digits than Python converts between int and str (4,300)
        digits = draw(st.sampled_from([25, 4300, 4301, 6000, 20000]))
        table, key = draw(st.sampled_from([("session", "seed"), ("session", "block_size"),
                                           ("excitation", "track_class"), ("session", "duration_s")]))
        session.setdefault(table, {}).pop(key, None)
        session_text = (to_toml(session) + f"\n[{table}]\n{key} = {'9' * digits}\n"
                        if table not in session else
                        to_toml(session).replace(f"[{table}]\n", f"[{table}]\n{key} = {'9' * digits}\n")).encode()
    elif which == "garbage":
        junk = draw(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
        if draw(st.booleans()):
            rig_text = junk
        else:
            session_text = junk
    elif which == "channel":
        ch = draw(st.integers(0, len(rig["channels"]) - 1))
        key = draw(st.sampled_from(list(rig["channels"][ch]) + ["bogus_key"]))
        if draw(st.booleans()) and key in rig["channels"][ch]:
            del rig["channels"][ch][key]
        else:
            rig["channels"][ch][key] = draw(toml_value())
    elif which == "faults":
        rig.setdefault("backend", {}).setdefault("sim", {})["faults"] = draw(st.one_of(
            toml_value(), st.lists(st.dictionaries(st.sampled_from(["kind", "at_s", "channel", "duration_s", "x"]),
                                                   toml_value(), max_size=3), min_size=1, max_size=2)))
    else:
        for target in (["rig"] if which == "rig" else ["session"] if which == "session" else ["rig", "session"]):
            data = rig if target == "rig" else session
            tables = [t for t in data if isinstance(data[t], dict)] + ["bogus_table"]
            table = draw(st.sampled_from(tables))
            body = data.setdefault(table, {})
            key = draw(st.sampled_from(list(body) + ["bogus_key"]) if body else st.just("bogus_key"))
            body[key] = draw(toml_value())
    return (rig_text if rig_text is not None else to_toml(rig).encode(),
            session_text if session_text is not None else to_toml(session).encode(), which)


def test_malformed_configs_get_one_clean_line(capsys):
    outcomes = collections.Counter()
    kinds = collections.Counter()  # rejections per kind of mutation

    @settings(**SETTINGS)
    @given(case=config_case())
    def check(case):
        rig_bytes, session_bytes, which = case
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            (d / "rig.toml").write_bytes(rig_bytes)
            (d / "session.toml").write_bytes(session_bytes)
            out = d / "out" / "s.h5"
            code, err = call(["run", d / "session.toml", "--rig", d / "rig.toml", "--out", out, "--no-plot"], capsys)
            assert "Traceback" not in err
            if code == 2:
                assert_clean_rejection(code, err, [out, d / "out"])
                outcomes["rejected (exit 2)"] += 1
                kinds[which] += 1
            else:  # the mutation happened to leave a valid config: the session ran to its end
                assert code in (0, 1), err
                with h5py.File(out, "r") as f:
                    assert f.attrs["status"] in ("completed", "aborted")
                outcomes[f"valid, ran (exit {code})"] += 1

    check()
    print(f"\nmalformed configs tried: {sum(outcomes.values())}: {dict(outcomes)}; rejected by kind {dict(kinds)}")
    assert sum(outcomes.values()) >= MAX_EXAMPLES // 2
    assert outcomes["rejected (exit 2)"] >= MAX_EXAMPLES // 3
    assert kinds["safety"] >= 5 and kinds["deep"] >= 2 and kinds["huge-int"] >= 2


# -- bad HDF5 files for rig analyze -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_file(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("good")
    (d / "session.toml").write_text(BASE_SESSION.replace("duration_s = 1.0", "duration_s = 3.0"))
    code = main(["run", str(d / "session.toml"), "--out", str(d / "s.h5"), "--no-plot"])
    assert code == 0
    return d / "s.h5"


def foreign_file(path: Path, draw) -> None:
    """A valid HDF5 file that is not (quite) a session file."""
    with h5py.File(path, "w") as f:
        if draw(st.booleans()):
            f.attrs["format"] = draw(st.sampled_from(["rig-session", "other", ""]))
        for key in draw(st.lists(st.sampled_from(["format_version", "status", "sample_rate_hz", "scale_factor",
                                                  "speed_kmh_full_scale", "track_class", "seed", "config_toml",
                                                  "backend"]), max_size=9, unique=True)):
            f.attrs[key] = draw(st.one_of(st.floats(allow_nan=True), st.integers(-5, 5), st.text(max_size=5)))
        for name in draw(st.lists(st.sampled_from(["ai", "ao", "excitation", "events"]), max_size=4, unique=True)):
            shape = tuple(draw(st.lists(st.integers(0, 40), min_size=1, max_size=3)))
            ds = f.create_dataset(name, data=np.full(shape, draw(st.floats(allow_nan=True, width=32)), dtype="f4"))
            if name == "ai" and draw(st.booleans()):
                n = draw(st.integers(0, 4))
                ds.attrs["names"] = [f"c{i}" for i in range(n)]
                ds.attrs["units"] = ["V"] * n
                ds.attrs["locations"] = [draw(st.sampled_from(["carbody_centre_z", "loopback:shaker_front", "x"]))
                                         for _ in range(n)]
                ds.attrs["sensitivity_v_per_unit"] = [draw(st.floats(allow_nan=True)) for _ in range(n)]


@st.composite
def bad_file_case(draw):
    return draw(st.sampled_from(["truncate", "flip", "foreign", "junk", "attr"])), draw


@pytest.fixture
def memory_cap():
    """A corrupt file must never make the reader allocate without bound: cap the address space
    (a MemoryError then fails the test instead of the machine's OOM killer ending it)."""
    resource = pytest.importorskip("resource")
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (8 * 1024**3, hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def test_bad_hdf5_files_get_one_clean_line(good_file, capsys, memory_cap):
    data = good_file.read_bytes()
    outcomes = collections.Counter()

    @settings(**dict(SETTINGS, max_examples=HDF5_EXAMPLES))
    @given(case=bad_file_case())
    def check(case):
        kind, draw = case
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            path = d / "bad.h5"
            if kind == "truncate":
                path.write_bytes(data[:draw(st.integers(0, len(data) - 1))])
            elif kind == "flip":
                buf = bytearray(data)
                for _ in range(draw(st.integers(1, 16))):
                    buf[draw(st.integers(0, len(buf) - 1))] ^= draw(st.integers(1, 255))
                path.write_bytes(bytes(buf))
            elif kind == "junk":
                path.write_bytes(draw(st.one_of(st.binary(max_size=2000), st.just(data[:8] + b"\0" * 600))))
            elif kind == "attr":  # a real session file with one attribute made wrong
                path.write_bytes(data)
                with h5py.File(path, "r+") as f:
                    target = draw(st.sampled_from(["root", "ai"]))
                    obj = f if target == "root" else f["ai"]
                    key = draw(st.sampled_from(sorted(obj.attrs.keys())))
                    if draw(st.booleans()):
                        del obj.attrs[key]
                    else:
                        obj.attrs[key] = draw(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                                        st.integers(-3, 3), st.text(max_size=8),
                                                        st.lists(st.integers(-1, 1), max_size=3)))
            else:
                foreign_file(path, draw)
            out = d / "analysis"
            t0 = time.monotonic()
            code, err = call(["analyze", path, "--out", out], capsys)
            if "hangs" in err:
                outcomes[f"{kind}: libhdf5 hung (timed out after {time.monotonic() - t0:.0f} s)"] += 1
            assert "Traceback" not in err
            if code == 2:
                assert_clean_rejection(code, err, [out])
                outcomes[f"{kind}: rejected (exit 2)"] += 1
            else:  # damage the file could not show (free space, a harmless attribute): a complete analysis
                assert code == 0, err
                summary = json.loads((out / "summary.json").read_text())
                assert summary["n_samples"] > 0 and summary["channels"]
                outcomes[f"{kind}: still valid (exit 0)"] += 1

    check()
    total = sum(outcomes.values())
    print(f"\nbad HDF5 files tried: {total}: {dict(sorted(outcomes.items()))}")
    assert total >= MAX_EXAMPLES // 2
    for kind in ("truncate", "junk"):  # these can never be a valid session file
        assert outcomes[f"{kind}: still valid (exit 0)"] == 0


REAL_PROCESS_FILES = [b"", b"not hdf5 at all\n", b"\x89HDF\r\n\x1a\n" + b"\0" * 100]


@pytest.fixture(scope="module", autouse=True)
def real_processes(tmp_path_factory):
    """`rig analyze` of each of REAL_PROCESS_FILES as its own real process, started with the
    module's first test (tests/prestart.py): they run on the second core while the in-process
    tests above take the first. ``(started, {case: (the bad file, the output folder)})``."""
    from tests.prestart import Prestarted

    cases = {}
    for i, content in enumerate(REAL_PROCESS_FILES):
        d = tmp_path_factory.mktemp(f"bad-file-{i}")
        (d / "bad.h5").write_bytes(content)
        cases[i] = (d / "bad.h5", d / "a")
    with Prestarted({i: ("analyze", path, "--out", out) for i, (path, out) in cases.items()}, workers=1) as started:
        yield started, cases


@pytest.mark.parametrize("case", range(len(REAL_PROCESS_FILES)), ids=["content0", "content1", "content2"])
def test_bad_file_through_a_real_process(real_processes, case):
    started, cases = real_processes
    proc, (path, out) = started[case], cases[case]
    assert path.read_bytes() == REAL_PROCESS_FILES[case]
    assert_clean_rejection(proc.returncode, proc.stderr, [out])
    assert str(path) in proc.stderr
