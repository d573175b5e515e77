from __future__ import annotations

import tomllib

import pytest

from rig.config import ConfigError, load_config, to_toml


def test_defaults_load_and_are_frozen():
    cfg = load_config()
    assert cfg.session.sample_rate_hz == 2000.0 and cfg.session.duration_s == 60.0
    assert cfg.excitation.track_class == 6 and cfg.excitation.speed_kmh == 300.0
    assert {c.location for c in cfg.loopback_channels} == {"loopback:shaker_front", "loopback:shaker_rear"}
    with pytest.raises(Exception):
        cfg.session.seed = 3  # frozen


def test_resolved_toml_round_trips(tmp_path):
    cfg = load_config(overrides={"session.seed": 7, "excitation.speed_kmh": 250.0})
    text = to_toml(cfg)
    data = tomllib.loads(text)
    rig = {k: v for k, v in data.items() if k in ("rig", "model", "shakers", "amplifier", "daq", "channels", "backend")}
    ses = {k: v for k, v in data.items() if k in ("session", "excitation")}
    import tomllib as _t  # noqa: F401

    (tmp_path / "r.toml").write_text(_dump(rig))
    (tmp_path / "s.toml").write_text(_dump(ses))
    again = load_config(tmp_path / "r.toml", tmp_path / "s.toml")
    for section in ("rig", "model", "shakers", "amplifier", "daq", "session", "excitation", "channels"):
        assert getattr(again, section) == getattr(cfg, section), section


def _dump(data: dict) -> str:
    # tiny TOML writer for the round trip (tables, arrays of tables, scalars, arrays)
    lines = []
    for key, value in data.items():
        if isinstance(value, list):
            for item in value:
                lines.append(f"[[{key}]]")
                lines += [f"{k} = {_v(v)}" for k, v in item.items()]
        elif isinstance(value, dict) and all(isinstance(v, dict) for v in value.values()) and value:
            for sub, table in value.items():
                lines.append(f"[{key}.{sub}]")
                lines += [f"{k} = {_v(v)}" for k, v in table.items()]
        else:
            lines.append(f"[{key}]")
            lines += [f"{k} = {_v(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


def _v(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_v(x) for x in v) + "]"
    return repr(v)


def test_override_is_validated():
    with pytest.raises(ConfigError, match="track_class"):
        load_config(overrides={"excitation.track_class": 0})


@pytest.mark.parametrize("name", ["sim-rig.toml", "bmcm-rig.toml", "ni-rig.toml"])
def test_example_rigs_load(name):
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "examples"
    cfg = load_config(root / name, root / "session.toml")
    assert cfg.rig.backend == {"sim-rig.toml": "sim", "bmcm-rig.toml": "bmcm", "ni-rig.toml": "nidaqmx"}[name]
    assert len(cfg.loopback_channels) == 2 and cfg.response_channels
