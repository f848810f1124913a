"""The console critic reads what a person types, and refuses (with a reason) what it cannot read."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.map.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from clients.console import (
    AnswerError,
    Help,
    Show,
    Verdict,
    format_table,
    parse_answer,
    segment_rows,
)


def test_bad_ranges_mark_the_rest_good() -> None:
    assert parse_answer("bad 2-4 7", 8) == Verdict(
        False, (True, False, False, False, True, True, False, True)
    )
    assert parse_answer("  GOOD 1,3 ", 3) == Verdict(False, (True, False, True))
    assert parse_answer("accept", 3) == Verdict(True)
    assert parse_answer("show 2", 3) == Show(2)
    assert parse_answer("help", 3) == Help()


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "type accept"),
        ("bad", "at least one segment"),
        ("bad 0", "within 1-4"),
        ("bad 3-2", "within 1-4"),
        ("bad 5", "within 1-4"),
        ("bad two", "cannot read 'two'"),
        ("show 9", "show takes one segment number within 1-4"),
        ("accept now", "cannot read 'accept now'"),
        ("maybe", "type help"),
    ],
)
def test_unreadable_answers_say_why(text: str, reason: str) -> None:
    with pytest.raises(AnswerError, match=reason):
        parse_answer(text, 4)


def test_table_reports_clearance_and_unknown_share() -> None:
    states = np.full((10, 10, 10), FREE, dtype=np.uint8)
    states[9, :, :] = OCCUPIED
    states[:, :, 5:] = UNKNOWN
    grid = OccupancyGrid(np.zeros(3), 0.1, states)
    ee = np.array([[0.05, 0.55, 0.15], [0.45, 0.55, 0.15], [0.45, 0.55, 0.75], [0.45, 0.55, 1.5]])
    rows = segment_rows(ee, np.array([[0, 1], [1, 3]]), grid)
    assert rows[0].unknown == 0.0 and rows[1].unknown == pytest.approx(2 / 3)
    assert rows[0].clearance == pytest.approx(0.5)
    table = format_table(rows)
    assert "67%" in table and "0.500" in table and table.count("\n") == 2


def test_a_table_without_the_world_says_no_map() -> None:
    ee = np.array([[0.05, 0.55, 0.15], [0.45, 0.55, 0.15], [0.45, 0.55, 0.75]])
    table = format_table(segment_rows(ee, np.array([[0, 1], [1, 2]]), None))
    assert table.count("no map") == 2 and "100%" not in table and "none" in table
