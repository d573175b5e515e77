"""Reading ``/ai`` in large channel-major blocks, straight into reused buffers (the analyzer's reader).

:func:`iter_channel_blocks` is :meth:`rig.session_file.SessionFile.iter_chunks` for the
streaming analysis: the same rows, the same values (float32 volts -> float64 / SI
sensitivity), but each read goes with ``Dataset.read_direct`` into one preallocated float32
buffer of whole HDF5 chunks, and the conversion writes channel-major ``(n_cols, n)`` into one
preallocated float64 buffer: no allocation per block, and every channel is a contiguous row
(what the segment FFTs want). The yielded block is a view of that buffer, **overwritten by the
next block**: use it (or copy it) before advancing the iterator. :class:`BlockReader` is that
read-and-convert step on its own: :meth:`BlockReader.fetch` reads a block, and
:meth:`BlockReader.convert` writes any rows of it into a caller's buffer (the analyzer converts
cache-sized pieces straight into its Welch accumulator's buffer).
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
    reader = BlockReader(sf, columns, block_samples)
    out = reader.new_buffer()
    for start in range(0, sf.n_samples, reader.rows):
        yield start, reader.read(start, out)


def _uncached(ai):
    """``ai`` opened again without a chunk cache: every chunk is read once, in whole, so caching
    it buys nothing and costs a copy (~10 % of the read time); ``ai`` itself if that fails."""
    import h5py

    try:
        dapl = h5py.h5p.create(h5py.h5p.DATASET_ACCESS)
        dapl.set_chunk_cache(0, 0, 1.0)
        return h5py.Dataset(h5py.h5d.open(ai.file.id, ai.name.encode(), dapl))
    except Exception:  # noqa: BLE001 - an optimisation only
        return ai


class BlockReader:
    """Reads the rows ``[start, start + rows)`` of ``/ai`` into a caller's channel-major buffer:
    the one read-and-convert step of :func:`iter_channel_blocks` (and of
    :mod:`rig.block_pipeline`). ``rows``: rows per block (whole HDF5 chunks, at most the
    recorded samples); ``piece_rows``: rows per ``read_direct`` call (the whole block by default;
    smaller pieces hold h5py's lock for shorter spans)."""

    def __init__(self, sf: SessionFile, columns: list[int] | None = None,
                 block_samples: int = DEFAULT_BLOCK_SAMPLES, piece_rows: int | None = None):
        self.sf = sf
        self.ai = _uncached(sf.h5["ai"])
        self.cols = list(range(self.ai.shape[1])) if columns is None else list(columns)
        self.rows = min(block_rows(sf, block_samples), max(1, sf.n_samples))
        self.piece_rows = self.rows if piece_rows is None else max(1, min(int(piece_rows), self.rows))
        self._raw = np.empty((self.rows, self.ai.shape[1]), dtype=np.float32)  # one per reader (one thread)
        self._sens = np.asarray(sf.sensitivity, dtype=float)[self.cols][:, None]
        self._all_cols = self.cols == list(range(self.ai.shape[1]))
        self._got = self._raw[:0]

    def new_buffer(self) -> np.ndarray:
        """An output buffer (n_cols, rows) float64 for :meth:`read`."""
        return np.empty((len(self.cols), self.rows))

    def read(self, start: int, out: np.ndarray) -> np.ndarray:
        """The block at ``start`` in SI units into ``out`` (from :meth:`new_buffer`); returns the
        view ``out[:, :n]`` (n = rows, fewer at the end). A read failure raises
        :class:`SessionFileError` naming the file and the rows."""
        return self.convert(0, self.fetch(start), out)

    def fetch(self, start: int) -> int:
        """Read the block at ``start`` (raw volts, kept in the reader); returns its row count n.
        :meth:`convert` then gives its rows in SI units, all at once or piece by piece."""
        stop = min(start + self.rows, self.sf.n_samples)
        n = stop - start
        try:
            if self.ai.dtype == np.float32:
                for a in range(0, n, self.piece_rows):
                    b = min(a + self.piece_rows, n)
                    self.ai.read_direct(self._raw, np.s_[start + a:start + b], np.s_[a:b])
                self._got = self._raw[:n]
            else:  # not the recorder's dtype: the ordinary (allocating) read
                self._got = np.asarray(self.ai[start:stop], dtype=float)
        except Exception as exc:  # noqa: BLE001 - h5py raises OSError/RuntimeError/KeyError on damage
            raise SessionFileError(f"{self.sf.path}: cannot read /ai rows {start}-{stop} "
                                   f"({type(exc).__name__}: {str(exc)[:100]})") from None
        return n

    def convert(self, a: int, b: int, out: np.ndarray) -> np.ndarray:
        """Rows ``[a, b)`` of the fetched block in SI units, channel-major into ``out`` (n_cols, >= b - a)
        float64; returns the view ``out[:, :b - a]``."""
        src = self._got[a:b] if self._all_cols else self._got[a:b, self.cols]
        np.divide(src.T, self._sens, out=out[:, :b - a])
        return out[:, :b - a]
