"""The heap headroom the command line keeps (boidlab.core.heap)."""

import sys

import pytest

from boidlab.core import heap


def test_keeping_headroom_is_taken_on_glibc_and_remembered():
    taken = heap.keep_headroom(8)
    if sys.platform.startswith("linux") and taken:
        assert heap.headroom() == 8
    assert isinstance(taken, bool)
    assert heap.keep_headroom(heap.HEADROOM_MB) is taken


def test_a_negative_headroom_is_refused():
    with pytest.raises(ValueError, match="at least 0"):
        heap.keep_headroom(-1)


def test_workers_are_told_the_headroom_of_this_process():
    from boidlab.training.parallel import _switches

    heap.keep_headroom(heap.HEADROOM_MB)
    assert _switches()["headroom"] == heap.headroom()
