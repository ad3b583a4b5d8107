"""The step loop's garbage-collector threshold (cosim.sim.loop.rare_collections): raised inside, restored
after, also when the loop raises, so a library user's process keeps its own setting."""
import gc

import pytest

from cosim.sim.loop import GC_GEN0_OBJECTS, rare_collections


def test_threshold_raised_inside_and_restored_after():
    before = gc.get_threshold()
    with rare_collections():
        inside = gc.get_threshold()
    assert inside == (GC_GEN0_OBJECTS, before[1], before[2])
    assert gc.get_threshold() == before


def test_threshold_restored_when_the_loop_raises():
    before = gc.get_threshold()
    with pytest.raises(KeyboardInterrupt):
        with rare_collections():
            raise KeyboardInterrupt
    assert gc.get_threshold() == before
