"""Ordering path segments so that the non-impact travel between them is short.

Joining isoline segments into one path is a generalised travelling-salesman problem (thesis Sec. 3.3.3):
every segment is visited once, an open segment in either direction, a closed loop entered anywhere.
A greedy tour (always go to the nearest free end) followed by 2-opt moves (reverse a run of segments,
which also flips each of them) is enough here: the segments of one pattern are few (tens to hundreds)
and lie side by side, so the greedy tour is already close to a zigzag and 2-opt removes its crossings.

Loops are entered at their point nearest to where the tool comes from in the greedy tour; 2-opt keeps
those entry points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TourStep:
    """One visited segment: its index, whether it is run backwards, and (for a loop) the entry index."""

    segment: int
    reverse: bool
    entry: int = 0


def order_segments(segments: list[np.ndarray], closed: list[bool], start_point: np.ndarray | None = None,
                   two_opt_passes: int = 20) -> list[TourStep]:
    """Order `segments` (each (k_i, 3) points) into a short tour; closed[i] marks loops.

    start_point (3,): where the tool starts (default: the first point of segment 0). Returns the steps in
    visiting order; the travel length of the result is `travel_length(segments, closed, steps)`.
    """
    count = len(segments)
    if count == 0:
        return []
    position = np.asarray(segments[0][0] if start_point is None else start_point, dtype=np.float64)
    free = np.ones(count, dtype=bool)
    steps = []
    for _ in range(count):
        best = None
        for index in np.flatnonzero(free):
            points = segments[index]
            if closed[index]:
                gaps = np.linalg.norm(points - position, axis=1)
                entry = int(np.argmin(gaps))
                candidate = (gaps[entry], index, False, entry)
            else:
                to_start = np.linalg.norm(points[0] - position)
                to_end = np.linalg.norm(points[-1] - position)
                candidate = (to_start, index, False, 0) if to_start <= to_end else (to_end, index, True, 0)
            if best is None or candidate[0] < best[0]:
                best = candidate
        _, index, reverse, entry = best
        steps.append(TourStep(int(index), bool(reverse), int(entry)))
        free[index] = False
        position = exit_point(segments[index], closed[index], steps[-1])
    return _two_opt(segments, closed, steps, two_opt_passes)


def entry_point(points: np.ndarray, is_closed: bool, step: TourStep) -> np.ndarray:
    if is_closed:
        return points[step.entry]
    return points[-1] if step.reverse else points[0]


def exit_point(points: np.ndarray, is_closed: bool, step: TourStep) -> np.ndarray:
    if is_closed:
        return points[step.entry]
    return points[0] if step.reverse else points[-1]


def travel_length(segments: list[np.ndarray], closed: list[bool], steps: list[TourStep]) -> float:
    """Sum of the straight jumps from each segment's exit to the next one's entry (mm)."""
    total = 0.0
    for before, after in zip(steps[:-1], steps[1:]):
        total += float(np.linalg.norm(entry_point(segments[after.segment], closed[after.segment], after)
                                      - exit_point(segments[before.segment], closed[before.segment], before)))
    return total


def _two_opt(segments, closed, steps, passes) -> list[TourStep]:
    """Reverse runs steps[i..j] while that shortens the tour (first improvement, up to `passes` sweeps).

    For each i the gains of all j are computed at once (`_reversal_gains`); the first j that gains is
    reversed and the scan goes on after it, as a loop over j one at a time would."""
    steps = list(steps)
    count = len(steps)
    if count < 3:
        return steps
    entries = np.array([entry_point(segments[s.segment], closed[s.segment], s) for s in steps], dtype=np.float64)
    exits = np.array([exit_point(segments[s.segment], closed[s.segment], s) for s in steps], dtype=np.float64)
    for _ in range(passes):
        improved = False
        for i in range(1, count - 1):
            j_from = i + 1
            while j_from < count:
                gains = _reversal_gains(entries, exits, i, j_from)
                better = np.flatnonzero(gains > 1e-9)
                if not len(better):
                    break
                j = j_from + int(better[0])
                steps[i:j + 1] = [TourStep(s.segment, not s.reverse, s.entry) for s in reversed(steps[i:j + 1])]
                # a reversed run is entered where it was left, and each segment in it runs the other way
                entries[i:j + 1], exits[i:j + 1] = exits[i:j + 1][::-1].copy(), entries[i:j + 1][::-1].copy()
                improved = True
                j_from = j + 1
        if not improved:
            break
    return steps


def _reversal_gains(entries: np.ndarray, exits: np.ndarray, i: int, j_from: int) -> np.ndarray:
    """Travel saved by reversing steps[i..j] for every j >= j_from, (count - j_from,) mm (the jumps inside
    the run keep their lengths). entries, exits (count, 3): where each step is entered and left."""
    j = np.arange(j_from, len(entries))
    before_exit = exits[i - 1]
    old = np.full(len(j), np.sqrt(np.sum((entries[i] - before_exit) ** 2)))
    new = np.sqrt(np.sum((exits[j] - before_exit) ** 2, axis=1))  # the reversed run is entered at its old last exit
    inner = j + 1 < len(entries)
    after_entry = entries[j[inner] + 1]
    old[inner] += np.sqrt(np.sum((after_entry - exits[j[inner]]) ** 2, axis=1))
    new[inner] += np.sqrt(np.sum((after_entry - entries[i]) ** 2, axis=1))
    return old - new
