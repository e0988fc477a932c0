"""A picture of an evaluation: grasps drawn over a camera view, coloured by outcome.

Each grasp is drawn as graspnetAPI draws a gripper: two fingers from t - depth_base * x to
t + depth * x at +-(w/2) y, joined by the palm line at t - depth_base * x, projected with
the pinhole model (camera frame C: x right, y down, z forward; K in pixels). Green = the
grasp succeeded, red = it failed; the best grasps are drawn last (on top) and thicker.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception.evaluation.metrics import GraspEvalReport
from perception.frames import RgbdFrame
from station.errors import StationError
from station.images import contact_sheet

GREEN = (40, 200, 60)
RED = (230, 40, 40)
DEPTH_BASE = 0.02  # graspnetAPI's finger back end behind t [m]


def outcome_of(report: GraspEvalReport) -> tuple[np.ndarray, str]:
    """(N,) bool per kept grasp and what it means: sim success if there are trials, else
    rule match and collision-free if there are labels, else collision-free."""
    pg = report.per_grasp
    if pg is None:
        raise StationError("the report has no per-grasp results to draw")
    free = np.ones(len(pg.grasps), dtype=bool) if pg.collision is None else ~pg.collision
    if pg.sim_success is not None:
        return pg.sim_success, "sim trial succeeded"
    if pg.rule_matched is not None:
        return pg.rule_matched & free, "rule match, no collision"
    return free, "no collision"


def project(points_W: np.ndarray, view: RgbdFrame) -> tuple[np.ndarray, np.ndarray]:
    """(P, 2) pixel coordinates of world points and (P,) bool, in front of the camera."""
    X_CW = np.linalg.inv(view.X_WC)
    p_C = points_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    z = p_C[:, 2]
    front = z > 1e-3
    uvw = p_C @ np.asarray(view.K).T
    uv = uvw[:, :2] / np.where(front, z, 1.0)[:, None]
    return uv, front


def draw_grasps(
    view: RgbdFrame, report: GraspEvalReport, max_grasps: int = 100
) -> tuple[np.ndarray, str]:
    """The camera image with the best ``max_grasps`` kept grasps drawn, and a caption."""
    ok, meaning = outcome_of(report)
    g = report.per_grasp.grasps[:max_grasps]
    ok = ok[:max_grasps]
    img = np.ascontiguousarray(view.rgb.copy())
    n = len(g)
    if n:
        t, x, y = g.translations, g.approaches, g.closing_axes
        half = 0.5 * g.widths[:, None]
        back = t - DEPTH_BASE * x
        tip = t + g.depths[:, None] * x
        segs = np.stack(
            [
                np.stack([back - half * y, tip - half * y], 1),
                np.stack([back + half * y, tip + half * y], 1),
                np.stack([back - half * y, back + half * y], 1),
                np.stack([back, back - 0.04 * x], 1),  # the wrist, away from the object
            ],
            1,
        )  # (n, 4, 2, 3)
        uv, front = project(segs.reshape(-1, 3), view)
        uv = uv.reshape(n, 4, 2, 2)
        front = front.reshape(n, 4, 2).all(axis=(1, 2))
        for i in reversed(range(n)):  # worst first, best on top
            if not front[i]:
                continue
            color = GREEN if ok[i] else RED
            thick = 2 if i < 10 else 1
            for a, b in uv[i]:
                if np.all(np.abs(np.r_[a, b]) < 1e5):
                    cv2.line(
                        img,
                        tuple(int(round(v)) for v in a),
                        tuple(int(round(v)) for v in b),
                        color,
                        thick,
                        cv2.LINE_AA,
                    )
    legend = f"best {n} of {report.num_kept} kept grasps"
    return img, legend


def evaluation_picture(view: RgbdFrame, report: GraspEvalReport) -> np.ndarray:
    """A titled sheet: the plain view and the view with grasps, plus the legend."""
    drawn, count = draw_grasps(view, report)
    _, meaning = outcome_of(report)
    title = f"{view.camera}: {count}"
    rule = report.rule_success_at
    if rule is not None:
        k = min(rule)
        title += f", rule success@{k}% {100 * rule[k]:.0f}%"
    return contact_sheet(
        [(view.camera, view.rgb), (title, drawn)], [(meaning, GREEN), ("not", RED)]
    )
