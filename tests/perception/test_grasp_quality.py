from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perception.errors import InvalidParameterError
from perception.grasps.grasp_set import GraspSet
from perception.grasps.quality import (
    GRASPNET_FRICTION_GRID,
    NO_FORCE_CLOSURE,
    ContactStatus,
    GraspQualityConfig,
    QualityReason,
    evaluate_grasps,
    ferrari_canny_epsilon,
    find_contacts,
    graspnet_score_from_required_friction,
    is_force_closure,
    pair_required_friction,
)


def side_grasp(closing, approach=(0.0, 0.0, -1.0), t=(0.0, 0.0, 0.04), width=0.08) -> GraspSet:
    """One grasp with closing axis ``closing`` (made orthogonal to ``approach``)."""
    x = np.asarray(approach, float)
    x /= np.linalg.norm(x)
    y = np.asarray(closing, float)
    y = y - (y @ x) * x
    y /= np.linalg.norm(y)
    R = np.column_stack([x, y, np.cross(x, y)])
    return GraspSet(
        R[None], np.asarray(t, float)[None], [width], [0.02], [0.02], [0], [0], "object"
    )


def test_box_pinched_across_faces_is_force_closure(box_mesh):
    g = side_grasp(closing=(1.0, 0.0, 0.0))
    q = evaluate_grasps(g, box_mesh)
    assert q.reason.tolist() == [QualityReason.OK]
    # graspnetAPI: the jaws close on the line through t + depth * x (approach -z, depth 2 cm).
    np.testing.assert_allclose(
        q.contacts.points[0], [[-0.02, 0, 0.02], [0.02, 0, 0.02]], atol=1e-12
    )
    np.testing.assert_allclose(q.contacts.normals[0], [[1, 0, 0], [-1, 0, 0]], atol=1e-12)
    assert q.epsilon[0] > 0.01
    assert q.min_friction[0] == 0.2  # antipodal: force closure at every coefficient


def test_contacts_on_one_face_are_not_force_closure():
    pts = np.array([[0.0, -0.01, 0.0], [0.0, 0.01, 0.0]])
    nrm = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    for mu in (0.2, 1.2, 3.0):
        assert not is_force_closure(pts, nrm, mu, centre=np.zeros(3), characteristic_length=0.05)
    assert pair_required_friction(pts[None], nrm[None])[0] == np.inf
    # No pairs in, no values out (also with a tangent reference).
    empty = pair_required_friction(np.zeros((0, 2, 3)), np.zeros((0, 2, 3)))
    assert empty.shape == (0,)
    ref = np.zeros((0, 3))
    assert pair_required_friction(
        np.zeros((0, 2, 3)), np.zeros((0, 2, 3)), tangent_reference=ref
    ).shape == (0,)


def test_hard_fingers_cannot_close_two_contacts():
    pts = np.array([[-0.02, 0, 0], [0.02, 0, 0]])
    nrm = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    kw = dict(centre=np.zeros(3), characteristic_length=0.05)
    assert ferrari_canny_epsilon(pts, nrm, 0.5, contact_radius=0.0, **kw) == 0.0
    assert ferrari_canny_epsilon(pts, nrm, 0.5, contact_radius=0.005, **kw) > 0.0


@pytest.mark.parametrize(
    ("tan_tilt", "want"), [(0.1, 0.2), (0.3, 0.4), (0.7, 0.8), (1.1, 1.2), (1.6, NO_FORCE_CLOSURE)]
)
def test_graspnet_score_of_tilted_pinch(box_mesh, tan_tilt, want):
    # Closing line tilted in the (face normal, approach) plane: the needed friction is the
    # tangent of the tilt, and the score the next grid value above it.
    approach = np.array([0.0, 1.0, 0.0])
    g = side_grasp(closing=(1.0, 0.0, tan_tilt), approach=approach, t=(0, 0, 0.04), width=0.2)
    g = GraspSet(
        g.rotations, g.translations, g.widths, g.heights, g.depths, g.scores, g.object_ids, "obj"
    )
    q = evaluate_grasps(g, box_mesh)
    assert q.contacts.ok[0]
    assert q.min_friction[0] == want
    if want == NO_FORCE_CLOSURE:
        assert q.reason[0] == QualityReason.NOT_FORCE_CLOSURE and q.epsilon[0] == 0.0


def test_far_outside_cone_pair_is_not_force_closure(box_mesh):
    # 62 degrees off the x faces' normals: needs mu > tan(62 deg) = 1.9.
    tilt = math.tan(math.radians(62))
    g = side_grasp(closing=(1.0, 0.0, tilt), approach=(0.0, 1.0, 0.0), width=0.3)
    q = evaluate_grasps(g, box_mesh, GraspQualityConfig(friction=1.2))
    assert q.contacts.ok[0]
    assert q.reason[0] == QualityReason.NOT_FORCE_CLOSURE
    assert q.min_friction[0] == NO_FORCE_CLOSURE and q.epsilon[0] == 0.0
    pts, nrm = q.contacts.points[0], q.contacts.normals[0]
    assert not is_force_closure(pts, nrm, 1.2, centre=np.zeros(3), characteristic_length=0.05)
    assert is_force_closure(pts, nrm, 2.5, centre=np.zeros(3), characteristic_length=0.05)


def test_epsilon_grows_with_friction(box_mesh):
    g = side_grasp(closing=(1.0, 0.2, 0.1), t=(0.0, 0.01, 0.05), width=0.1)
    eps = [
        evaluate_grasps(g, box_mesh, GraspQualityConfig(friction=mu)).epsilon[0]
        for mu in (0.3, 0.5, 0.8, 1.2)
    ]
    assert eps[0] > 0 and np.all(np.diff(eps) > 0)


def test_epsilon_invariant_to_moving_object_and_grasp(cylinder_mesh):
    rng = np.random.default_rng(0)
    n = 12
    x = np.tile([0.0, 0.0, -1.0], (n, 1)) + rng.normal(0, 0.2, (n, 3))
    ang = rng.uniform(0, np.pi, n)
    y = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], axis=1)
    y -= np.einsum("ij,ij->i", y, x)[:, None] * x / np.einsum("ij,ij->i", x, x)[:, None]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    R = np.stack([x, y, np.cross(x, y)], axis=2)
    t = np.column_stack([rng.normal(0, 0.005, (n, 2)), rng.uniform(0.03, 0.07, n)])
    g = GraspSet(
        R,
        t,
        np.full(n, 0.08),
        np.full(n, 0.02),
        np.full(n, 0.02),
        np.zeros(n),
        np.zeros(n, int),
        "object",
    )
    q0 = evaluate_grasps(g, cylinder_mesh)
    assert (q0.reason == QualityReason.OK).sum() >= n // 2
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("xyz", [0.7, -0.4, 2.5]).as_matrix()
    X[:3, 3] = [0.3, -1.2, 0.5]
    q1 = evaluate_grasps(g.transformed(X, "world"), cylinder_mesh.copy().apply_transform(X))
    np.testing.assert_array_equal(q1.reason, q0.reason)
    np.testing.assert_allclose(q1.epsilon, q0.epsilon, rtol=1e-7, atol=1e-12)
    np.testing.assert_array_equal(q1.min_friction, q0.min_friction)


def test_closed_form_matches_hull_on_random_pairs():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(150):
        p = rng.normal(size=(2, 3)) * 0.03
        a = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
        nrm = np.stack([a + rng.normal(0, 0.6, 3), -a + rng.normal(0, 0.6, 3)])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        ref = rng.normal(size=3)
        need = pair_required_friction(p[None], nrm[None], tangent_reference=ref[None])[0]
        hull_score = NO_FORCE_CLOSURE
        for mu in GRASPNET_FRICTION_GRID:
            if abs(mu - need) < 1e-3:
                break  # too close to the boundary to compare
            kw = dict(centre=np.zeros(3), characteristic_length=0.05)
            if is_force_closure(p, nrm, mu, tangent_reference=np.stack([ref, ref]), **kw):
                hull_score = mu
                break
        else:
            assert graspnet_score_from_required_friction(np.array([need]))[0] == hull_score
            checked += 1
            continue
        if abs(hull_score - need) >= 1e-3:
            assert graspnet_score_from_required_friction(np.array([need]))[0] == hull_score
            checked += 1
    assert checked > 100


def test_contact_statuses(box_mesh):
    both = GraspSet.concatenate(
        [
            side_grasp(closing=(1.0, 0, 0), width=0.03),  # jaws start inside the 4 cm box
            side_grasp(closing=(1.0, 0, 0), t=(0.0, 0.2, 0.04)),  # nothing between the jaws
            side_grasp(closing=(1.0, 0, 0), width=0.05),
        ]
    )
    c = find_contacts(both, box_mesh)
    assert c.status.tolist() == [
        ContactStatus.JAW_INSIDE_OBJECT,
        ContactStatus.NO_CONTACT,
        ContactStatus.OK,
    ]
    assert np.all(np.isnan(c.points[:2])) and np.all(np.isfinite(c.points[2]))
    q = evaluate_grasps(both, box_mesh)
    assert q.reason.tolist() == [2, 1, 0]
    assert q.min_friction[:2].tolist() == [NO_FORCE_CLOSURE] * 2


def test_config_validation():
    with pytest.raises(InvalidParameterError, match="ascending"):
        GraspQualityConfig(friction_grid=(0.4, 0.2))
    with pytest.raises(InvalidParameterError, match="contact_radius"):
        GraspQualityConfig(contact_radius=0.0)
    with pytest.raises(InvalidParameterError, match=">= 3"):
        GraspQualityConfig(num_cone_edges=2)
    with pytest.raises(InvalidParameterError, match="positive"):
        GraspQualityConfig(friction=-0.1)
