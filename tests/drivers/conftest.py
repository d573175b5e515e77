"""Fixtures for the driver tests: the compiled LIBAD4 stand-in, the NI-DAQmx stand-in."""
from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).parent
STANDIN_SOURCE = HERE / "libad4_standin.c"


def compile_standin(out_dir: Path) -> Path:
    """Compile the LIBAD4 stand-in with the system C compiler; returns the .so path."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.fail("no C compiler (cc) on PATH: the LIBAD4 stand-in must be compiled (CI installs one)")
    out = out_dir / "libad4.so"
    proc = subprocess.run([cc, "-O2", "-Wall", "-Werror", "-shared", "-fPIC", "-o", str(out), str(STANDIN_SOURCE),
                           "-lpthread", "-lm"], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"compiling the LIBAD4 stand-in failed:\n{proc.stderr}")
    return out


@pytest.fixture(scope="session")
def libad4_build(tmp_path_factory) -> Path:
    return compile_standin(tmp_path_factory.mktemp("libad4"))


@pytest.fixture
def libad4_path(libad4_build, tmp_path) -> Path:
    """A private copy of the stand-in: each test loads a fresh library instance (own state)."""
    dst = tmp_path / "libad4.so"
    shutil.copy(libad4_build, dst)
    return dst


@pytest.fixture
def standin(libad4_path):
    """The stand-in's control side (same library instance as the driver will load)."""
    lib = ctypes.CDLL(str(libad4_path))
    lib.standin_inject.argtypes = [ctypes.c_char_p, ctypes.c_int32]
    lib.standin_tone.argtypes = [ctypes.c_int32, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    lib.standin_ao_value.argtypes = [ctypes.c_int32, ctypes.c_int32]
    lib.standin_ao_value.restype = ctypes.c_float
    lib.standin_dio2.restype = ctypes.c_uint32
    lib.standin_ao_calls.restype = ctypes.c_long
    lib.standin_offsetof.argtypes = [ctypes.c_char_p]
    return lib
