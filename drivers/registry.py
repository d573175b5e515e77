"""Backend registry: the only way the application reaches a backend implementation.

Each entry maps a backend name to ``"module:function"``; the function takes a
:class:`drivers.interfaces.BackendSpec` and returns an opened
:class:`drivers.interfaces.Backend`. Modules are imported lazily, so a missing
vendor library only matters when that backend is asked for.
"""
from __future__ import annotations

import importlib

from drivers.interfaces import Backend, BackendSpec

BACKENDS: dict[str, str] = {
    "sim": "sim_backend.backend:create",
    "bmcm": "drivers.bmcm.backend:create",
    "nidaqmx": "drivers.ni.backend:create",
}


DEFAULT_BACKEND = "sim"
SIM_BACKEND = "sim"  # the rig's digital twin: its [backend.<name>] table holds the unit and faults


class UnknownBackendError(ValueError):
    pass


def backend_factory(name: str):
    try:
        target = BACKENDS[name]
    except KeyError:
        raise UnknownBackendError(f"unknown backend {name!r}; choose one of {sorted(BACKENDS)}") from None
    module_name, func = target.split(":")
    module = importlib.import_module(module_name)
    return getattr(module, func)


def option_ranges(name: str) -> dict:
    """The backend's numeric options as ``{key: (low, high, low_inclusive, unit)}`` (its module's
    ``OPTION_RANGES``; empty if it declares none). Imports the backend module, not its vendor library."""
    module_name = backend_factory(name).__module__
    return dict(getattr(importlib.import_module(module_name), "OPTION_RANGES", {}))


def open_backend(spec: BackendSpec) -> Backend:
    """Open the backend named by ``spec.name``."""
    return backend_factory(spec.name)(spec)


SIMULATED: frozenset[str] = frozenset({"sim"})  # backends that are a digital twin, not hardware


def is_simulated(name: str) -> bool:
    """True for a simulated backend (no pre-test gate; the twin takes the drive law's gain)."""
    return name in SIMULATED
