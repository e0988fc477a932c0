"""A loss-curve picture without a plotting library: curves drawn with OpenCV."""

from __future__ import annotations

import cv2
import numpy as np

COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]


def line_plot(
    series: dict[str, list[float]],
    *,
    title: str = "",
    xlabel: str = "epoch",
    size: tuple[int, int] = (720, 420),
    log_y: bool = True,
) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image of the named series (x = 1, 2, ...), with a legend."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 70, 20, 40, 50
    vals = [v for s in series.values() for v in s if np.isfinite(v) and (v > 0 or not log_y)]
    n = max((len(s) for s in series.values()), default=0)
    cv2.putText(img, title, (left, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    cv2.putText(img, xlabel, (w // 2 - 20, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    if not vals or n == 0:
        return img
    f = np.log10 if log_y else (lambda x: x)
    lo, hi = float(f(min(vals))), float(f(max(vals)))
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5

    def xy(i: int, v: float) -> tuple[int, int]:
        x = left + (w - left - right) * (i / max(n - 1, 1))
        y = (h - bottom) - (h - top - bottom) * ((float(f(v)) - lo) / (hi - lo))
        return int(round(x)), int(round(y))

    for k in range(5):  # y ticks
        t = lo + (hi - lo) * k / 4
        y = int(round((h - bottom) - (h - top - bottom) * k / 4))
        label = f"{10**t:.3g}" if log_y else f"{t:.3g}"
        cv2.putText(img, label, (5, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1)
    for i in range(n):  # x ticks
        x, _ = xy(i, vals[0])
        cv2.putText(
            img,
            str(i + 1),
            (x - 4, h - bottom + 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (80, 80, 80),
            1,
        )
    for j, (name, s) in enumerate(series.items()):
        c = COLORS[j % len(COLORS)]
        pts = [xy(i, v) for i, v in enumerate(s) if np.isfinite(v) and (v > 0 or not log_y)]
        for a, b in zip(pts[:-1], pts[1:], strict=False):
            cv2.line(img, a, b, c, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 3, c, -1, cv2.LINE_AA)
        cv2.putText(
            img,
            name,
            (w - right - 150, top + 18 + 18 * j),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            c,
            1,
            cv2.LINE_AA,
        )
    return img
