"""Reading ``/ai`` in large channel-major blocks, straight into reused buffers (the analyzer's reader).

:func:`iter_channel_blocks` is :meth:`rig.session_file.SessionFile.iter_chunks` for the
streaming analysis: the same rows, the same values (float32 volts -> float64 / SI
sensitivity), but each read goes with ``Dataset.read_direct`` into one preallocated float32
buffer of whole HDF5 chunks, and the conversion writes channel-major ``(n_cols, n)`` into one
preallocated float64 buffer: no allocation per block, and every channel is a contiguous row
(what the segment FFTs want). The yielded block is a view of that buffer, **overwritten by the
next block**: use it (or copy it) before advancing the iterator.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from rig.session_file import SessionFile, SessionFileError

DEFAULT_BLOCK_SAMPLES = 1 << 18  # ~5 MB of float32 /ai per read for 5 channels; 10 MB float64 channel-major


def block_rows(sf: SessionFile, block_samples: int) -> int:
    """``block_samples`` rounded down to whole HDF5 chunks of ``/ai`` (at least one chunk)."""
    ai = sf.h5["ai"]
    rows = max(1, int(block_samples))
    if ai.chunks:
        rows = max(ai.chunks[0], rows // ai.chunks[0] * ai.chunks[0])
    return rows


def iter_channel_blocks(sf: SessionFile, columns: list[int] | None = None,
                        block_samples: int = DEFAULT_BLOCK_SAMPLES) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(start, block)`` over the recorded samples; ``block`` (n_cols, n) float64 in SI
    engineering units of ``columns`` (default: all), a view of a reused buffer (see the module
    docstring). A read failure raises :class:`SessionFileError` naming the file and the rows."""
    ai = sf.h5["ai"]
    cols = list(range(ai.shape[1])) if columns is None else list(columns)
    rows = block_rows(sf, block_samples)
    rows = min(rows, max(1, sf.n_samples))
    raw = np.empty((rows, ai.shape[1]), dtype=np.float32)
    out = np.empty((len(cols), rows))
    sens = np.asarray(sf.sensitivity, dtype=float)[cols][:, None]
    all_cols = cols == list(range(ai.shape[1]))
    for start in range(0, sf.n_samples, rows):
        stop = min(start + rows, sf.n_samples)
        n = stop - start
        try:
            if ai.dtype == np.float32:
                ai.read_direct(raw, np.s_[start:stop], np.s_[0:n])
                got = raw[:n]
            else:  # not the recorder's dtype: the ordinary (allocating) read
                got = np.asarray(ai[start:stop], dtype=float)
        except Exception as exc:  # noqa: BLE001 - h5py raises OSError/RuntimeError/KeyError on damage
            raise SessionFileError(f"{sf.path}: cannot read /ai rows {start}-{stop} "
                                   f"({type(exc).__name__}: {str(exc)[:100]})") from None
        src = got if all_cols else got[:, cols]
        np.divide(src.T, sens, out=out[:, :n])
        yield start, out[:, :n]
