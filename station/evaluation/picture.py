"""Pictures of grasps drawn over a camera view: an evaluation's, coloured by outcome, and a
detection's, coloured by score.

Each grasp is drawn as graspnetAPI draws a gripper: two fingers from t - depth_base * x to
t + depth * x at +-(w/2) y, joined by the palm line at t - depth_base * x (or, given a
``GripperBoxModel``, its fingers: tips where the model puts them, the finger length back),
projected with the pinhole model (camera frame C: x right, y down, z forward; K in pixels).
Evaluation: green = the grasp succeeded, red = it failed; the best grasps are drawn last (on
top) and thicker.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception.evaluation.metrics import GraspEvalReport
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper_geometry import GripperBoxModel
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


def grasp_segments(grasps: GraspSet, model: GripperBoxModel | None = None) -> np.ndarray:
    """(N, 4, 2, 3) line segments of each grasp's outline in ``grasps.frame``: both fingers
    (back to tip, at +-w/2 along y), the palm line joining their backs and the wrist, 4 cm
    back along -x. ``model`` None: graspnetAPI's (fingers from t - depth_base x to
    t + depth x); else the model's fingers (its tips and finger length)."""
    t, x, y = grasps.translations, grasps.approaches, grasps.closing_axes
    half = 0.5 * grasps.widths[:, None]
    if model is None:
        back = t - DEPTH_BASE * x
        tip = t + grasps.depths[:, None] * x
    else:
        tip = model.tip_points(grasps)
        length = model.finger_length if model.finger_length is not None else DEPTH_BASE
        back = tip - length * x
    return np.stack(
        [
            np.stack([back - half * y, tip - half * y], 1),
            np.stack([back + half * y, tip + half * y], 1),
            np.stack([back - half * y, back + half * y], 1),
            np.stack([back, back - 0.04 * x], 1),  # the wrist, away from the object
        ],
        1,
    )


def draw_grasp_lines(
    img: np.ndarray,
    grasps_W: GraspSet,
    view: RgbdFrame,
    colors: list[tuple[int, int, int]],
    *,
    model: GripperBoxModel | None = None,
    thick_first: int = 10,
) -> np.ndarray:
    """``img`` (HxWx3 uint8 RGB, the view's image size) with world-frame grasps drawn, grasp
    i in ``colors[i]``; the first ``thick_first`` thicker and on top."""
    img = np.ascontiguousarray(img.copy())
    n = len(grasps_W)
    if n == 0:
        return img
    segs = grasp_segments(grasps_W, model)
    uv, front = project(segs.reshape(-1, 3), view)
    uv = uv.reshape(n, 4, 2, 2)
    front = front.reshape(n, 4, 2).all(axis=(1, 2))
    for i in reversed(range(n)):  # worst first, best on top
        if not front[i]:
            continue
        thick = 2 if i < thick_first else 1
        for a, b in uv[i]:
            if np.all(np.abs(np.r_[a, b]) < 1e5):
                cv2.line(
                    img,
                    tuple(int(round(v)) for v in a),
                    tuple(int(round(v)) for v in b),
                    colors[i],
                    thick,
                    cv2.LINE_AA,
                )
    return img


def draw_grasps(
    view: RgbdFrame, report: GraspEvalReport, max_grasps: int = 100
) -> tuple[np.ndarray, str]:
    """The camera image with the best ``max_grasps`` kept grasps drawn, and a caption."""
    ok, meaning = outcome_of(report)
    g = report.per_grasp.grasps[:max_grasps]
    ok = ok[:max_grasps]
    img = draw_grasp_lines(view.rgb, g, view, [GREEN if v else RED for v in ok])
    legend = f"best {len(g)} of {report.num_kept} kept grasps"
    return img, legend


def score_colors(scores: np.ndarray) -> list[tuple[int, int, int]]:
    """An RGB colour per score: the turbo colour map over the scores' range (best = red)."""
    s = np.asarray(scores, dtype=np.float64)
    if len(s) == 0:
        return []
    lo, hi = float(s.min()), float(s.max())
    t = (s - lo) / (hi - lo) if hi > lo else np.ones_like(s)
    bgr = cv2.applyColorMap((255 * t).astype(np.uint8).reshape(-1, 1), cv2.COLORMAP_TURBO)
    return [(int(c[0, 2]), int(c[0, 1]), int(c[0, 0])) for c in bgr]


def detection_picture(
    view: RgbdFrame,
    grasps_W: GraspSet,
    model: GripperBoxModel | None = None,
    max_grasps: int = 30,
    title: str = "",
) -> np.ndarray:
    """A titled sheet: the view and the view with the best ``max_grasps`` detected grasps
    (world frame) drawn in score colours (turbo: red best, blue worst)."""
    g = grasps_W[:max_grasps]
    drawn = draw_grasp_lines(view.rgb, g, view, score_colors(g.scores), model=model)
    caption = title or f"{view.camera}: best {len(g)} of {len(grasps_W)} grasps"
    legend = [("best score", (200, 30, 30)), ("worst shown", (40, 60, 200))]
    return contact_sheet([(view.camera, view.rgb), (caption, drawn)], legend)


def heatmap_picture(
    view: RgbdFrame, prob: np.ndarray, peaks: np.ndarray | None = None
) -> np.ndarray:
    """A titled sheet: the view and the grasp heatmap ``prob`` (any resolution, [0, 1])
    blended over it in turbo colours, with the patch centres ``peaks`` ((M, 2) full-image
    (row, column) pixels) as white circles."""
    p = cv2.resize(np.asarray(prob, np.float32), (view.width, view.height), cv2.INTER_LINEAR)
    bgr = cv2.applyColorMap((255 * np.clip(p, 0, 1)).astype(np.uint8), cv2.COLORMAP_TURBO)
    alpha = np.clip(0.25 + 0.75 * p, 0, 1)[..., None]
    blend = (1 - alpha) * view.rgb + alpha * bgr[..., ::-1]
    out = np.ascontiguousarray(blend.astype(np.uint8))
    for r, c in np.asarray(peaks if peaks is not None else np.zeros((0, 2)), int):
        cv2.circle(out, (int(c), int(r)), 5, (255, 255, 255), 1, cv2.LINE_AA)
    n = 0 if peaks is None else len(peaks)
    caption = f"grasp heatmap (max {float(np.max(prob)) if prob.size else 0:.2f}), {n} centres"
    legend = [("likely grasp", (200, 30, 30)), ("unlikely", (40, 60, 200))]
    return contact_sheet([(view.camera, view.rgb), (caption, out)], legend)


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
