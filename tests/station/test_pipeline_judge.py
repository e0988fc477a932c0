"""The supervisor's ground truth: where objects are, which one rose, how a transport ended."""

import numpy as np

from station.pipeline.judge import BIN_HALF_WIDTH, TABLE_X, Judge, transport_outcome
from station.pipeline.records import Outcome

DROP = np.array([0.0, -0.55, 0.35])
NAMES = ("in_bin", "piled_in_bin", "over_bin", "table", "floor", "off_edge", "wall")


def _positions():
    return [
        DROP + [0.05, -0.05, -0.30],  # on the bin's floor
        DROP + [0.0, 0.0, -0.05],  # on a pile, over the walls' height but under the drop
        DROP + [0.0, 0.0, 0.10],  # still above the drop point: not in the bin
        np.array([0.5, 0.1, 0.03]),
        np.array([0.5, 0.1, -0.70]),  # under the table top: on the floor
        np.array([TABLE_X[1] + 0.05, 0.0, 0.03]),
        DROP + [BIN_HALF_WIDTH + 0.01, 0.0, -0.2],  # just outside the bin's walls
    ]


def test_whereabouts_split_bin_table_and_neither():
    j = Judge(NAMES, DROP)
    w = j.whereabouts(_positions())
    assert w.in_bin == ["in_bin", "piled_in_bin"]
    assert w.on_table == ["table"]  # the bin stands beside the table, off its outline


def test_the_lifted_object_is_the_one_that_rose_over_half_the_lift():
    j = Judge(("a", "b"), DROP)
    start = (0.02, 0.03)
    assert j.lifted([np.array([0, 0, 0.02]), np.array([0, 0, 0.10])], start, 0.1) == "b"
    assert j.lifted([np.array([0, 0, 0.05]), np.array([0, 0, 0.07])], start, 0.1) is None


def test_transport_outcomes():
    j = Judge(NAMES, DROP)
    w = j.whereabouts(_positions())
    assert transport_outcome("in_bin", w) == (Outcome.SUCCESS, "")
    assert transport_outcome("table", w)[0] is Outcome.SLIPPED_TRANSPORT
    for name in ("over_bin", "floor", "off_edge", "wall"):
        assert transport_outcome(name, w)[0] is Outcome.DROPPED_OUTSIDE, name
    assert transport_outcome(None, w)[0] is Outcome.MISSED
    # off the table: lost on the way (the gripper empty as it began to open) or dropped
    assert transport_outcome("floor", w, held_over_bin=False)[0] is Outcome.SLIPPED_TRANSPORT
    assert transport_outcome("floor", w, held_over_bin=True)[0] is Outcome.DROPPED_OUTSIDE
    assert transport_outcome("in_bin", w, held_over_bin=False) == (Outcome.SUCCESS, "")
