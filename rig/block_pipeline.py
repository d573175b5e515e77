"""Reading ``/ai`` ahead on a thread of its own, while the caller transforms the previous block.

:class:`ReadAhead` yields the same ``(start, block)`` pairs as
:func:`rig.session_blocks.iter_channel_blocks` (same rows, same values: the same
:class:`rig.session_blocks.BlockReader`), but a reader thread reads and converts the next
blocks into a small ring of reused buffers (``depth`` blocks) while the caller works on the
current one, and runs ``side(start, block)`` on each block there first (the analyzer's
moments and W_b series: per-block work that need not wait for the FFTs). The caller's
segment FFTs and Gram products release the GIL, so on a machine with a free core the
reading, conversion and side work cost the caller almost nothing; h5py holds the GIL during
a read, so the reads go in pieces of ``piece_rows`` rows (short holds).

Contract: a yielded block stays valid until the caller asks for the next one (then its buffer
goes back to the reader); memory is ``depth`` blocks whatever the file size. An exception in
the reader thread (a :class:`rig.session_file.SessionFileError` for a damaged read, or one
raised by ``side``) is raised in the caller at the block where it happened, after every
earlier block. Leaving the ``with`` block (normally, by an exception or by ``break``) stops
the thread and waits for it: no thread outlives the iteration.
"""
from __future__ import annotations

import queue
import threading
from typing import Callable, Iterator

import numpy as np

from rig.session_blocks import DEFAULT_BLOCK_SAMPLES, BlockReader
from rig.session_file import SessionFile

READ_PIECE_ROWS = 1 << 15  # rows per read_direct call (~0.6 MB of float32 for 5 channels)
_END = object()


class ReadAhead:
    """``with ReadAhead(sf, cols, block_samples, side) as blocks: for start, block in blocks: ...``

    ``block``: (n_cols, n) float64 SI units, valid until the next iteration step (see the
    module docstring). ``side``: called as ``side(start, block)`` on the reader thread, in
    file order, before the block is yielded."""

    def __init__(self, sf: SessionFile, columns: list[int] | None = None,
                 block_samples: int = DEFAULT_BLOCK_SAMPLES,
                 side: Callable[[int, np.ndarray], None] | None = None, depth: int = 3,
                 piece_rows: int = READ_PIECE_ROWS):
        self._reader = BlockReader(sf, columns, block_samples, piece_rows)
        self.rows = self._reader.rows
        self._n_samples = sf.n_samples
        self._side = side
        self._buffers = [self._reader.new_buffer() for _ in range(max(2, int(depth)))]
        self._free: queue.Queue = queue.Queue()
        self._ready: queue.Queue = queue.Queue()
        for k in range(len(self._buffers)):
            self._free.put(k)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._produce, name="rig-read-ahead", daemon=True)
        self._started = False

    def __enter__(self) -> "ReadAhead":
        self._thread.start()
        self._started = True
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the reader thread and wait for it (it finishes the block it is reading)."""
        self._stop.set()
        self._free.put(None)  # wakes a reader waiting for a buffer
        if self._started:
            self._thread.join()

    def _produce(self) -> None:
        try:
            for start in range(0, self._n_samples, self.rows):
                k = self._free.get()
                if k is None or self._stop.is_set():
                    return
                block = self._reader.read(start, self._buffers[k])
                if self._side is not None:
                    self._side(start, block)
                self._ready.put((start, k, block.shape[1]))
            self._ready.put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller, raised there
            self._ready.put(exc)

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        if not self._started:
            raise RuntimeError("ReadAhead: iterate inside its `with` block")
        held = None
        while True:
            if held is not None:
                self._free.put(held)  # the caller is done with the previous block
                held = None
            item = self._ready.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            start, held, n = item
            yield start, self._buffers[held][:, :n]
