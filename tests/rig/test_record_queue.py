"""rig.record_queue.RecordQueue: the queue.Queue contract the session relies on (bounded, FIFO,
Full / Empty after their timeouts, the end marker at once) and the batched wake-up of the
recorder, with real threads: fewer wake-ups than items, no item left waiting much past wake_s."""
from __future__ import annotations

import queue
import threading
import time

import pytest

from rig.record_queue import RecordQueue


def test_bounded_fifo_with_the_timeouts_of_queue_queue():
    q = RecordQueue(4)
    for i in range(4):
        q.put(i, timeout=0.01)
    assert q.qsize() == 4 and q.maxsize == 4
    t0 = time.monotonic()
    with pytest.raises(queue.Full):
        q.put(99, timeout=0.1)
    assert time.monotonic() - t0 >= 0.09  # it waited for room before giving up
    assert [q.get(timeout=0.01) for _ in range(4)] == [0, 1, 2, 3]
    t0 = time.monotonic()
    with pytest.raises(queue.Empty):
        q.get(timeout=0.1)
    assert time.monotonic() - t0 >= 0.09


def test_a_full_queue_makes_room_as_soon_as_the_consumer_takes_one():
    q = RecordQueue(4)
    for i in range(4):
        q.put(i)
    taken = []
    consumer = threading.Timer(0.1, lambda: taken.append(q.get(timeout=1.0)))
    consumer.start()
    t0 = time.monotonic()
    q.put(4, timeout=5.0)  # waits for the consumer, not for the timeout
    assert 0.05 < time.monotonic() - t0 < 2.0 and taken == [0]
    consumer.join()
    assert [q.get(timeout=0.01) for _ in range(4)] == [1, 2, 3, 4]


def _consume(q: RecordQueue, got: list, wakes: list) -> None:
    """A recorder-like consumer: counts the times it found the queue empty and had to wait."""
    while True:
        waited = q.qsize() == 0
        item = q.get(timeout=5.0)
        wakes.append(waited)
        if item is None:
            return
        got.append((item, time.monotonic()))


def test_the_consumer_is_woken_in_batches_and_no_item_waits_long():
    q = RecordQueue(64, wake_items=8, wake_s=0.02)
    got, wakes = [], []
    consumer = threading.Thread(target=_consume, args=(q, got, wakes))
    consumer.start()
    put_at = {}
    for i in range(300):  # a producer with a little work per item (the virtual clock): wakes per batch
        put_at[i] = time.monotonic()
        q.put(i, timeout=5.0)
        time.sleep(0.0005)
    for i in range(300, 305):  # a slow producer (real time): each item is taken within ~wake_s
        time.sleep(0.06)
        put_at[i] = time.monotonic()
        q.put(i, timeout=5.0)
    time.sleep(0.1)
    q.put(None, timeout=5.0)
    consumer.join(5.0)
    assert [g[0] for g in got] == list(range(305))  # every item, in order
    assert sum(wakes) < 300 / 3  # far fewer wake-ups than items (queue.Queue here: one per item, ~300)
    late = [t - put_at[i] for i, t in got[300:]]
    assert max(late) < 0.5, late  # generous for a loaded machine; wake_s is 20 ms


def test_the_end_marker_wakes_the_consumer_at_once():
    q = RecordQueue(64, wake_items=8, wake_s=10.0)  # only a marker or a batch can wake it
    got, wakes = [], []
    consumer = threading.Thread(target=_consume, args=(q, got, wakes))
    consumer.start()
    time.sleep(0.05)
    t0 = time.monotonic()
    q.put("a")
    q.put(None)
    consumer.join(5.0)
    assert not consumer.is_alive() and time.monotonic() - t0 < 2.0
    assert [g[0] for g in got] == ["a"]
