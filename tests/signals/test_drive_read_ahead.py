"""DriveSource's read-ahead span and the drive kept from its drive-limit pass give, bit for bit,
the samples of plain block-by-block synthesis (DriveSource._synthesise, the drive law and fades
applied to the kind's own block) for every registered kind, whatever the block sizes asked;
the arrays handed out are the caller's own."""
from __future__ import annotations

import numpy as np
import pytest

from signals import drive_source
from signals.calibration import DriveCalibration
from signals.drive_source import DriveSource
from signals.excitations import registry
from tests.signals.test_excitation_conformance import build, files  # noqa: F401 - the kinds' files fixture


def _source(kind, files) -> DriveSource:
    law = DriveCalibration(force_per_metre_n_per_m=1339.0, damping_per_metre_n_s_per_m=4.0)  # base law: the rate too
    return DriveSource(build(kind, files), law, ramp_s=1.0)


def _walk(source: DriveSource, seed: int) -> tuple[list, list]:
    """Blocks of random sizes (1 sample to past a read-ahead span) from 0 to past the end."""
    rng = np.random.default_rng(seed)
    asked, got, start = [], [], 0
    while start < source.n_samples + 300:
        n = int(rng.choice([1, 7, 200, 333, drive_source.READ_AHEAD_SAMPLES - 1, drive_source.READ_AHEAD_SAMPLES + 5]))
        asked.append((start, n))
        got.append(source.block(start, n))
        start += n
    return asked, got


@pytest.mark.parametrize("kind", sorted(registry.KINDS))
@pytest.mark.parametrize("scanned", [False, True])
def test_cut_blocks_equal_block_by_block_synthesis(kind, scanned, files):  # noqa: F811
    source, reference = _source(kind, files), _source(kind, files)
    if scanned:
        stats = source.scan()
        assert source._ahead is not None and len(source._ahead[1]) == source.n_samples  # the pass was kept
        assert stats == reference.scan()  # keeping it changes nothing the check sees
    asked, got = _walk(source, seed=len(kind))
    for (start, n), (z0, volts) in zip(asked, got):
        z_ref, v_ref = reference._synthesise(start, n)
        np.testing.assert_array_equal(z0, z_ref)
        np.testing.assert_array_equal(volts, v_ref)
    z0, volts = source.block(0, 50)
    z0[:], volts[:] = np.nan, np.nan  # the caller's own arrays: scribbling on them spoils nothing
    np.testing.assert_array_equal(source.block(0, 50)[1], reference._synthesise(0, 50)[1])


def test_a_long_session_keeps_no_drive_from_its_scan(files, monkeypatch):  # noqa: F811
    monkeypatch.setattr(drive_source, "KEEP_SCAN_SAMPLES", 1000)  # the 24 s test session is 12,000 samples
    source = _source("fra", files)
    source.scan()
    assert source._ahead is None
    np.testing.assert_array_equal(source.block(5000, 200)[1], _source("fra", files)._synthesise(5000, 200)[1])
