"""What the console critic shows a person and how it reads their answers (no terminal I/O here).

Segments are numbered from 1 on screen, as in the table and the pictures. The answers are listed
in `HELP`; a verdict names each segment at most once, and with one word (`bad` or `good`), so
that what is sent is exactly what was typed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from blind_engine.map.occupancy import UNKNOWN, OccupancyGrid

HELP = """\
Answers (segments are numbered from 1, as in the table and the picture):
  accept (a)      approve the candidate for execution
  bad 2-4 7       segments 2, 3, 4 and 7 are bad, every other one is good
  good 1 3        segments 1 and 3 are good, every other one is bad
  show N          the waypoints of segment N
  help (h, ?)     this text
Segment lists: numbers and ranges LOW-HIGH, separated by spaces or commas (bad 2-4,7 is the
same as bad 2-4 7). Name each segment once and use one word per answer: good 1 1 or bad 2-4 3
(3 twice) and bad 1 good 2 are refused. Before anything is sent the console repeats the verdict
it read: type yes to send it or undo to take it back and answer again. If the planner stops
waiting for an answer (its critic timeout), the console says so at once and ends."""


#: how to write a segment list, for the error messages
HINT = "write each segment once, like bad 2-4 7 (type help for more)"


class AnswerError(ValueError):
    """An answer the console critic cannot read; its message says why and what to type."""


@dataclass(frozen=True)
class SegmentRow:
    """One line of the segment table."""

    #: 1-based segment number
    index: int
    #: first and last waypoint of the segment
    steps: tuple[int, int]
    #: gripper position at the first and last waypoint, metres, base_link
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    #: smallest distance from the gripper to an observed occupied voxel centre, metres (inf: none)
    clearance: float
    #: share of the segment's gripper positions in unknown (or unmapped) space, 0..1; NaN when
    #: there is no map (the world did not give it)
    unknown: float


@dataclass(frozen=True)
class Verdict:
    """A readable answer: accept, or one label per segment (True = good)."""

    accept: bool
    labels: tuple[bool, ...] = ()


@dataclass(frozen=True)
class Show:
    """The person asked for the details of segment `index` (1-based)."""

    index: int


@dataclass(frozen=True)
class Help:
    """The person asked for help."""


Answer = Verdict | Show | Help


def segment_rows(
    ee_positions: np.ndarray, segment_steps: np.ndarray, grid: OccupancyGrid | None
) -> list[SegmentRow]:
    """Per segment of a candidate: its steps, gripper ends, clearance and unknown share."""
    ee = np.asarray(ee_positions, dtype=float)
    occupied = grid.occupied_points() if grid is not None else np.zeros((0, 3))
    tree = cKDTree(occupied) if len(occupied) else None
    clear = tree.query(ee)[0] if tree is not None else np.full(len(ee), np.inf)
    unknown = grid.state_at(ee) == UNKNOWN if grid is not None else np.full(len(ee), np.nan)
    rows = []
    for k, (a, b) in enumerate(np.asarray(segment_steps, dtype=int)):
        rows.append(
            SegmentRow(
                index=k + 1,
                steps=(int(a), int(b)),
                start=tuple(float(x) for x in ee[a]),
                end=tuple(float(x) for x in ee[b]),
                clearance=float(np.min(clear[a : b + 1])),
                unknown=float(np.mean(unknown[a : b + 1])),
            )
        )
    return rows


def _xyz(p: tuple[float, float, float]) -> str:
    return "({:+.2f} {:+.2f} {:+.2f})".format(*p)


def format_table(rows: list[SegmentRow]) -> str:
    """The segment table as aligned text."""
    head = f"{'seg':>3}  {'steps':>7}  {'gripper start':>19}  {'gripper end':>19}  "
    head += f"{'clear m':>7}  {'unknown':>7}"
    lines = [head]
    for r in rows:
        steps = f"{r.steps[0]}-{r.steps[1]}"
        clear = f"{r.clearance:7.3f}" if np.isfinite(r.clearance) else f"{'none':>7}"
        unknown = f"{r.unknown:7.0%}" if np.isfinite(r.unknown) else f"{'no map':>7}"
        lines.append(
            f"{r.index:>3}  {steps:>7}  {_xyz(r.start):>19}  {_xyz(r.end):>19}  {clear}  {unknown}"
        )
    return "\n".join(lines)


def format_segment(
    index: int, trajectory: np.ndarray, ee_positions: np.ndarray, segment_steps: np.ndarray
) -> str:
    """The waypoints of segment `index` (1-based): step, joints and gripper position."""
    a, b = (int(x) for x in np.asarray(segment_steps)[index - 1])
    lines = [f"segment {index}: steps {a}-{b}"]
    for t in range(a, b + 1):
        joints = " ".join(f"{q:+.2f}" for q in trajectory[t])
        lines.append(f"  {t:>3}  q [{joints}]  gripper {_xyz(tuple(ee_positions[t]))}")
    return "\n".join(lines)


def _segments(words: list[str], n_segments: int) -> set[int]:
    """1-based segment numbers from words like `2-4`, `7` and `2-4,7`; AnswerError on anything
    else, on a segment named twice, and on a second verdict word."""
    chosen: set[int] = set()
    for part in " ".join(words).replace(",", " ").split():
        if part in ("bad", "good"):
            raise AnswerError(f"one verdict word per answer, got a second {part!r}: {HINT}")
        low, sep, high = part.partition("-")
        if not (low.isdigit() and (not sep or high.isdigit())):
            raise AnswerError(f"cannot read {part!r}: {HINT}")
        first, last = int(low), int(high) if sep else int(low)
        if not 1 <= first <= last <= n_segments:
            raise AnswerError(
                f"{part!r} is not a segment range within 1-{n_segments} (low before high)"
            )
        twice = sorted(chosen.intersection(range(first, last + 1)))
        if twice:
            raise AnswerError(f"segment {twice[0]} is named twice ({part!r} again): {HINT}")
        chosen.update(range(first, last + 1))
    if not chosen:
        raise AnswerError(f"name at least one segment: {HINT}")
    return chosen


def parse_answer(text: str, n_segments: int) -> Answer:
    """Read one answer for a candidate of n_segments segments; AnswerError says what is wrong."""
    words = text.strip().lower().split()
    if not words:
        raise AnswerError("type accept, bad ..., good ..., show N or help")
    command, rest = words[0], words[1:]
    if command in ("accept", "a") and not rest:
        return Verdict(accept=True)
    if command in ("help", "?", "h"):
        return Help()
    if command in ("bad", "good"):
        chosen = _segments(rest, n_segments)
        good = command == "good"
        labels = tuple((k in chosen) == good for k in range(1, n_segments + 1))
        return Verdict(accept=False, labels=labels)
    if command == "show":
        if len(rest) == 1 and rest[0].isdigit() and 1 <= int(rest[0]) <= n_segments:
            return Show(int(rest[0]))
        raise AnswerError(f"show takes one segment number within 1-{n_segments}, got {rest}")
    raise AnswerError(f"cannot read {text.strip()!r}; type help for the answers")


def parse_confirmation(text: str) -> bool:
    """Read the answer to `send it?`: True for yes, False for undo; AnswerError otherwise."""
    word = text.strip().lower()
    if word in ("yes", "y"):
        return True
    if word in ("undo", "u", "no", "n"):
        return False
    raise AnswerError(f"type yes to send it, or undo to answer again (got {text.strip()!r})")
