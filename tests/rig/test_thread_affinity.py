"""rig.thread_affinity: a virtual-clock session's process runs on one core, and gets its
affinity back afterwards; a real-time session is left alone. Checked with the kernel's own
answer (``os.sched_getaffinity`` of each thread), on real threads and real sessions."""
from __future__ import annotations

import os
import threading

import pytest

from rig.config import load_config
from rig.runner import prepare, run_prepared
from rig.thread_affinity import current_cpu, one_core, thread_ids

ALLOWED = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
needs_two = pytest.mark.skipif(len(ALLOWED) < 2, reason="the process may use one core only: nothing to pin")


def test_current_cpu_is_one_the_process_may_use():
    assert current_cpu() in ALLOWED


@needs_two
def test_every_thread_on_one_core_inside_and_its_own_set_back_after():
    release, seen = threading.Event(), {}

    def waiter():
        release.wait(30)

    before = threading.Thread(target=waiter)
    before.start()
    before_tid = before.native_id
    narrow = {min(ALLOWED), max(ALLOWED)}  # a thread with a set of its own keeps it afterwards
    other = threading.Thread(target=lambda: (os.sched_setaffinity(0, narrow), release.wait(30)))
    other.start()
    try:
        with one_core() as core:
            assert core in ALLOWED
            started = threading.Thread(target=lambda: (seen.update(inside=os.sched_getaffinity(0)),
                                                       release.wait(30)))
            started.start()
            for tid in thread_ids():
                assert os.sched_getaffinity(tid) == {core}, tid
        assert seen["inside"] == {core}
        assert os.sched_getaffinity(0) == ALLOWED
        assert os.sched_getaffinity(before_tid) == ALLOWED
        assert os.sched_getaffinity(other.native_id) == narrow
        assert os.sched_getaffinity(started.native_id) == ALLOWED  # started inside: the caller's set
    finally:
        release.set()
        for t in (before, other):
            t.join(10)


def test_disabled_changes_nothing():
    with one_core(enabled=False) as core:
        assert core is None
        assert os.sched_getaffinity(0) == ALLOWED


def _affinity_during(tmp_path, realtime: bool) -> tuple[set, int]:
    """The output thread's affinity as the session's drive source sees it at every block of a
    short session: (the union of the sets, how many different sets)."""
    cfg = load_config(None, None, {"session.duration_s": 2.0, "session.ramp_s": 0.5})
    prepared = prepare(cfg, tmp_path / f"rt{int(realtime)}.h5", realtime=realtime)
    seen: list[set] = []
    source = prepared.excitation
    inner = source.block

    def block(start, n):
        seen.append(os.sched_getaffinity(0))  # the output thread asks for every block
        return inner(start, n)

    source.block = block
    result = run_prepared(prepared, progress=False)
    assert result.status == "completed"
    return set().union(*seen), len({frozenset(s) for s in seen})


@needs_two
def test_a_virtual_clock_session_runs_on_one_core_and_a_real_time_one_does_not(tmp_path):
    cpus, kinds = _affinity_during(tmp_path, realtime=False)
    assert len(cpus) == 1 and kinds == 1
    assert os.sched_getaffinity(0) == ALLOWED  # given back
    cpus, _ = _affinity_during(tmp_path, realtime=True)
    assert cpus == ALLOWED
