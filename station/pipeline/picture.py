"""A picture of a clearance run: each scene's attempts coloured by outcome, and the median
wall time per stage (drawn with OpenCV)."""

from __future__ import annotations

import cv2
import numpy as np

from station.pipeline.records import STAGES, EpisodeResult, Outcome, summarize

#: RGB colour per outcome (success green, the failures warm to grey).
OUTCOME_COLORS: dict[Outcome, tuple[int, int, int]] = {
    Outcome.SUCCESS: (44, 160, 44),
    Outcome.NO_GRASP: (150, 150, 150),
    Outcome.NO_IK: (148, 103, 189),
    Outcome.NO_PATH: (140, 86, 75),
    Outcome.TIMING_FAILED: (227, 119, 194),
    Outcome.COLLISION: (214, 39, 40),
    Outcome.MISSED: (255, 127, 14),
    Outcome.SLIPPED_LIFT: (188, 189, 34),
    Outcome.SLIPPED_TRANSPORT: (23, 190, 207),
    Outcome.DROPPED_OUTSIDE: (31, 119, 180),
    Outcome.SIMULATION_ERROR: (0, 0, 0),
}

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: np.ndarray, s: str, xy: tuple[int, int], scale: float = 0.45, c=(0, 0, 0)):
    cv2.putText(img, s, xy, _FONT, scale, c, 1, cv2.LINE_AA)


def outcomes_picture(episodes: list[EpisodeResult], title: str = "") -> np.ndarray:
    """An (H, W, 3) uint8 RGB picture: one row per scene with a box per attempt in its
    outcome's colour (and whether the scene was cleared), a legend of the outcomes that
    occur, and bars of the median wall time per stage [ms]."""
    box, gap, left, top = 22, 4, 110, 50
    most = max((len(e.attempts) for e in episodes), default=1)
    grid_w = left + most * (box + gap) + 90
    used = [o for o in Outcome if any(a.outcome is o for e in episodes for a in e.attempts)]
    rows_h = top + len(episodes) * (box + gap) + 20 + 20 * len(used)
    stage_w = 380
    w, h = grid_w + stage_w, max(rows_h, top + 30 * len(STAGES) + 40)
    img = np.full((h, w, 3), 255, np.uint8)
    totals = summarize(episodes)
    rate = totals["attempt_success_rate"]
    head = title or "clutter clearance"
    rate_s = "-" if rate is None else f"{rate:.2f}"
    _text(
        img,
        f"{head}: attempt success {rate_s}, completion {totals['completion_rate']:.2f}, "
        f"{totals['attempts']} attempts, {totals['scenes']} scenes",
        (10, 22),
        0.55,
    )
    for r, e in enumerate(episodes):
        y = top + r * (box + gap)
        _text(img, f"seed {e.seed}", (10, y + box - 6))
        for k, a in enumerate(e.attempts):
            x = left + k * (box + gap)
            cv2.rectangle(img, (x, y), (x + box, y + box), OUTCOME_COLORS[a.outcome], -1)
        x_end = left + len(e.attempts) * (box + gap) + 6
        _text(img, "cleared" if e.cleared else f"{len(e.on_table)} left", (x_end, y + box - 6))
    y = top + len(episodes) * (box + gap) + 16
    for k, o in enumerate(used):
        yy = y + 20 * k
        cv2.rectangle(img, (10, yy - 12), (24, yy + 2), OUTCOME_COLORS[o], -1)
        n = sum(a.outcome is o for e in episodes for a in e.attempts)
        _text(img, f"{o.value} ({n})", (30, yy))
    x0 = grid_w + 10
    _text(img, "median wall time per stage [ms]", (x0, top - 14))
    vals = {s: totals["stage_ms"][s] for s in STAGES if totals["stage_ms"][s] is not None}
    peak = max(vals.values(), default=1.0) or 1.0
    for k, s in enumerate(STAGES):
        yy = top + 30 * k
        _text(img, s, (x0, yy + 16))
        if s in vals:
            bw = int(round((stage_w - 190) * vals[s] / peak))
            right = x0 + 100 + max(bw, 1)
            cv2.rectangle(img, (x0 + 100, yy + 2), (right, yy + 20), (31, 119, 180), -1)
            _text(img, f"{vals[s]:.0f}", (x0 + 106 + bw, yy + 16))
    return img
