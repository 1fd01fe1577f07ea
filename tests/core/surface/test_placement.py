"""Lesion placement: sun-exposed skin of a standing human, vertex groups, given points."""
import numpy as np
import pytest

from core.surface.placement import (canonical_triangles, eligible_area_mm2, placement_weights, sample_sites,
                                   sites_from_points, sun_exposure)
from core.surface.texels import MeshArrays, vertex_normals
from tests.core.surface.meshes import grid_plane, makehuman_body


@pytest.fixture(scope="module")
def body():
    return makehuman_body()


def _regions(body):
    p = body.positions_mm
    n = vertex_normals(body)
    h = (p[:, 2] - p[:, 2].min()) / np.ptp(p[:, 2])
    lateral = np.abs(p[:, 0])
    face = (h > 0.9) & (n[:, 1] < -0.7)                       # facing the front (−Y)
    back_of_head = (h > 0.9) & (n[:, 1] > 0.9)
    hands = (h > 0.45) & (lateral > 0.9 * lateral[h > 0.45].max())
    torso = (h > 0.55) & (h < 0.75) & (lateral < 100)
    legs = h < 0.4
    return face, back_of_head, hands, torso, legs


def test_sun_exposure_favours_face_hands_and_forearms(body):
    w = sun_exposure(body)
    face, back_of_head, hands, torso, legs = _regions(body)
    assert w.shape == (body.positions_mm.shape[0],) and w.min() >= 0 and w.max() <= 1
    assert w[face].mean() > 0.8
    assert w[back_of_head].mean() < 0.3 * w[face].mean()
    assert w[hands].mean() > 0.3
    assert w[torso].max() == 0.0 and w[legs].max() == 0.0


def test_random_sites_are_seeded_on_the_surface_and_on_eligible_skin(body):
    w = sun_exposure(body)
    a = sample_sites(body, w, 40, seed=5)
    b = sample_sites(body, w, 40, seed=5)
    c = sample_sites(body, w, 40, seed=6)
    np.testing.assert_array_equal(a.points_mm, b.points_mm)
    assert not np.array_equal(a.points_mm, c.points_mm)
    assert len(a) == 40
    # every site lies on a triangle with some sun weight, and on that triangle's plane
    assert (w[body.triangles[a.triangles]].max(axis=1) > 0).all()
    corners = body.corners_mm[a.triangles]
    nrm = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    assert np.abs(np.sum((a.points_mm - corners[:, 0]) * nrm, 1)).max() < 1e-6
    face, *_ = _regions(body)
    assert (a.points_mm[:, 2] > body.positions_mm[:, 2].min() + 0.45 * 1666).all()


def test_sites_do_not_depend_on_the_face_or_corner_order(body):
    # the same surface listed with its faces shuffled and each triangle's corners rotated (as
    # Blender's primitives and importers may do from one session to the next) draws the same
    # points; the returned triangle indices follow the mesh's own listing
    rng = np.random.default_rng(3)
    perm = rng.permutation(body.triangles.shape[0])
    rot = rng.integers(0, 3, body.triangles.shape[0])
    cols = (np.arange(3)[None, :] + rot[:, None]) % 3
    tris = body.triangles[perm][np.arange(perm.size)[:, None], cols]
    uvs = body.tri_uvs[perm][np.arange(perm.size)[:, None], cols]
    shuffled = MeshArrays(body.positions_mm, tris, uvs)
    w = sun_exposure(body)
    a = sample_sites(body, w, 60, seed=4)
    b = sample_sites(shuffled, w, 60, seed=4)
    np.testing.assert_array_equal(a.points_mm, b.points_mm)
    np.testing.assert_array_equal(perm[b.triangles], a.triangles)
    order, corners = canonical_triangles(shuffled)
    o0, c0 = canonical_triangles(body)
    np.testing.assert_array_equal(tris[order[:, None], corners], body.triangles[o0[:, None], c0])
    # without the canonical listing the draws would differ: the shuffle is not a no-op
    assert not np.array_equal(tris, body.triangles)


def test_min_spacing_is_respected(body):
    s = sample_sites(body, sun_exposure(body), 30, seed=2, min_spacing_mm=40.0)
    d = np.linalg.norm(s.points_mm[:, None] - s.points_mm[None], axis=2)
    assert len(s) == 30 and d[np.triu_indices(30, 1)].min() >= 40.0


def test_vertex_group_weights_confine_sites():
    plane = grid_plane(10)
    wts = (plane.positions_mm[:, 0] > 20).astype(np.float32)      # a group on the right strip
    mesh = MeshArrays(plane.positions_mm, plane.triangles, plane.tri_uvs, vertex_weights=wts)
    s = sample_sites(mesh, placement_weights(mesh, "weights"), 200, seed=1)
    assert s.points_mm[:, 0].min() >= 10.0 - 1e-9                   # one quad of blend at most
    assert eligible_area_mm2(mesh, placement_weights(mesh, "all")) == pytest.approx(100 * 100)
    with pytest.raises(ValueError, match="vertex_weights"):
        placement_weights(plane, "weights")


def test_given_points_snap_onto_the_skin(body):
    idx = [100, 5000, 12000]
    n = vertex_normals(body)[idx]
    cursor = body.positions_mm[idx] + 7.0 * n                       # 7 mm off the skin
    s = sites_from_points(body, cursor)
    assert len(s) == 3
    np.testing.assert_allclose(np.linalg.norm(s.points_mm - body.positions_mm[idx], axis=1), 0, atol=1.5)
    assert (np.sum(s.normals * n, 1) > 0.8).all()


def test_bad_arguments(body):
    w = sun_exposure(body)
    with pytest.raises(ValueError, match="count"):
        sample_sites(body, w, -1)
    with pytest.raises(ValueError, match="min_spacing_mm"):
        sample_sites(body, w, 3, min_spacing_mm=-2)
    with pytest.raises(ValueError, match="eligible"):
        sample_sites(body, np.zeros_like(w), 3)
    with pytest.raises(ValueError, match="placement"):
        placement_weights(body, "moon")
    with pytest.raises(ValueError, match="up"):
        sun_exposure(body, up=(0, 0, 0))


def test_orientation_only_exposure_for_meshes_that_are_not_a_body():
    plane = grid_plane(4)                             # normal +Z: faces the sky
    assert sun_exposure(plane).max() == 0.0           # no head or arms found
    np.testing.assert_allclose(sun_exposure(plane, regions=False), 1.0)
    flipped = MeshArrays(plane.positions_mm, plane.triangles[:, ::-1].copy(), plane.tri_uvs[:, ::-1].copy())
    assert sun_exposure(flipped, regions=False).max() == 0.0   # facing the ground


def test_body_regions_of_points_on_the_sample_body(body):
    from core.surface.placement import body_region_of_points
    p = body.positions_mm
    nose = p[np.argmin(p[:, 1] + 1e3 * (p[:, 2] < 700))]             # most forward point of the head
    hand = p[np.argmin(p[:, 0])]                                      # farthest left: fingertips
    knee = p[np.argmin(np.abs(p[:, 2] - (p[:, 2].min() + 0.28 * 1666)))]
    belly = np.array([0.0, -120.0, p[:, 2].min() + 0.6 * 1666])
    assert body_region_of_points(body, [nose, hand, knee, belly]) == ["head", "upper_limb", "lower_limb", "trunk"]


# --- lips and nails ----------------------------------------------------------------------
# Independent of the geometric rule in lesion_placement.lips_and_nails: the nail-bearing
# fingertips come from MakeHuman's own joint helpers (joint-*-finger-N-4 sits at each tip),
# the lips from coordinate boxes read off front views of the sample mesh (mouth corners at
# x = ±25 mm, lips meet at z = 661 mm, upper vermilion up to 672, lower down to 646; looked at
# in /tmp plots, see docs/surface.md).

def _tip_joints():
    from tests.core.surface.meshes import makehuman_joints
    j = makehuman_joints()
    return np.array([j[f"{s}-finger-{k}-4"] for s in "lr" for k in range(1, 6)])


def _landmarks(body):
    from tests.core.surface.meshes import makehuman_joints
    p = body.positions_mm
    n = vertex_normals(body)
    j = makehuman_joints()
    x, y, z = p.T
    tips = np.linalg.norm(p[:, None] - _tip_joints()[None], axis=2).min(axis=1) < 10.0
    front = n[:, 1] < -0.3
    lips = front & (y < -150) & (((np.abs(x) <= 12) & (z >= 651) & (z <= 669)) |
                                 ((np.abs(x) <= 5) & (z >= 647) & (z <= 671)))
    forehead = (n[:, 1] < -0.7) & (np.abs(x) < 30) & (z > 760) & (z < 800)
    cheeks = (n[:, 1] < -0.5) & (np.abs(x) > 40) & (np.abs(x) < 60) & (z > 650) & (z < 700)
    nose_and_chin = (n[:, 1] < -0.5) & (np.abs(x) < 10) & (((z > 685) & (z < 700)) | ((z > 620) & (z < 636)))
    outward = n[:, 0] * np.sign(x) > 0.5
    back_of_hands = np.zeros(len(p), bool)
    fingers = np.zeros(len(p), bool)                  # the finger's first two phalanges
    for s in "lr":
        mid = 0.5 * (j[f"{s}-hand-2"] + j[f"{s}-finger-3-1"])
        back_of_hands |= outward & (np.linalg.norm(p - mid, axis=1) < 30)
        for k in range(2, 6):
            mid = 0.5 * (j[f"{s}-finger-{k}-2"] + j[f"{s}-finger-{k}-3"])
            fingers |= outward & (np.linalg.norm(p - mid, axis=1) < 7)
    return dict(tips=tips, lips=lips, forehead=forehead, cheeks=cheeks, nose_and_chin=nose_and_chin,
                back_of_hands=back_of_hands, fingers=fingers)


def test_lips_and_fingertips_get_no_sun_weight(body):
    before = sun_exposure(body, exclude_lips_nails=False)
    after = sun_exposure(body)
    m = _landmarks(body)
    assert m["tips"].sum() >= 40 and m["lips"].sum() >= 30
    # the sets were sun-exposed before: the exclusion is what zeroes them
    assert before[m["tips"]].max() > 0.8 and before[m["lips"]].min() > 0.3
    assert after[m["tips"]].max() == 0.0
    assert after[m["lips"]].max() == 0.0
    np.testing.assert_array_equal(placement_weights(body, "sun", exclude_lips_nails=False), before)


def test_the_rest_of_face_and_hands_keeps_its_sun_weight(body):
    before = sun_exposure(body, exclude_lips_nails=False)
    after = sun_exposure(body)
    m = _landmarks(body)
    for name in ("forehead", "cheeks", "nose_and_chin", "back_of_hands", "fingers"):
        sel = m[name] & (before > 0.2)
        assert sel.sum() >= 10, name
        assert (after[sel] > 0.5 * before[sel]).all(), name
    # only the lips and ten fingertips go: the eligible area drops by a few per cent
    lost = 1 - eligible_area_mm2(body, after) / eligible_area_mm2(body, before)
    assert 0.005 < lost < 0.06


def test_many_sites_never_land_on_lips_or_nails(body):
    s = sample_sites(body, sun_exposure(body), 20000, seed=11)
    m = _landmarks(body)
    for name in ("tips", "lips"):                     # no site on a triangle of these sets
        assert not m[name][body.triangles[s.triangles]].all(axis=1).any(), name
    # nor near them (a triangle's width inside the vertex sets' borders)
    d_tip = np.linalg.norm(s.points_mm[:, None] - _tip_joints()[None], axis=2).min(axis=1)
    assert d_tip.min() > 8.0
    x, y, z = s.points_mm.T
    assert not ((np.abs(x) <= 10) & (z >= 653) & (z <= 667) & (y < -150)).any()
    # and where the weight is 0 no site lands: its interpolated weight is > 0 at every site
    w = sun_exposure(body)
    corners = body.corners_mm[s.triangles]
    from core.surface.placement import closest_points_on_triangles
    _, bary = closest_points_on_triangles(s.points_mm, corners)
    assert (np.sum(bary * w[body.triangles[s.triangles]], axis=1) > 0).all()


def test_lips_and_nails_scale_with_the_body_and_follow_up_and_forward(body):
    from core.surface.placement import lips_and_nails
    from tests.core.surface.meshes import makehuman_body
    ex = lips_and_nails(body)
    assert ex.min() == 0.0 and ex.max() == 1.0
    assert 0.0 < ((ex > 0) & (ex < 1)).sum() < (ex == 1).sum()          # blended, not cut
    small = lips_and_nails(makehuman_body(scale=0.7))                    # a child-sized body
    assert np.mean(np.abs(small - ex)) < 1e-3
    # the same body lying along +Y, facing +Z: same vertices excluded
    p = body.positions_mm
    lying = MeshArrays(np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1), body.triangles, body.tri_uvs)
    np.testing.assert_allclose(lips_and_nails(lying, up=(0, 1, 0), forward=(0, 0, 1)), ex, atol=1e-5)


def test_lips_and_nails_of_a_mesh_read_again_is_remembered_by_its_bytes(body, monkeypatch):
    """A user trying seeds re-reads the same character every click: new arrays with the same
    bytes get the remembered exclusion (not recomputed), as a new array; a moved vertex or
    another frame is computed afresh."""
    from core.surface import placement

    first = placement.lips_and_nails(body)
    again = MeshArrays(body.positions_mm.copy(), body.triangles.copy(), body.tri_uvs)
    calls = []
    real = placement._lips_and_nails
    monkeypatch.setattr(placement, "_lips_and_nails", lambda *a: calls.append(1) or real(*a))
    second = placement.lips_and_nails(again)
    assert not calls and second is not first and np.array_equal(second, first)
    second[:] = 0.5                                       # the caller's copy only
    assert np.array_equal(placement.lips_and_nails(again), first) and not calls
    moved = again.positions_mm.copy()
    moved[0] += 1e-3
    placement.lips_and_nails(MeshArrays(moved, body.triangles, body.tri_uvs))
    placement.lips_and_nails(again, forward=(0.0, 1.0, 0.0))
    assert len(calls) == 2


def test_placement_rules_are_a_registry_and_a_new_rule_is_one_entry(monkeypatch):
    from core.surface.pipeline import place
    from core.surface.placement import PLACEMENT_METHODS, PlacedSites, place_sites, sites_from_points
    from core.surface.settings import LesionSettings
    from tests.core.surface.meshes import grid_plane

    assert list(PLACEMENT_METHODS) == ["sun", "weights", "all", "points"]
    plane = grid_plane(10)
    every = place_sites(plane, LesionSettings(placement="all", count=20, seed=3))
    assert len(every.sites) == 20 and every.requested == 20
    assert every.eligible_mm2 == pytest.approx(100.0 * 100.0)        # the whole 100 mm square
    with pytest.raises(ValueError, match="registered: sun, weights, all, points"):
        place_sites(plane, LesionSettings(), method="moon")

    def corner(mesh, settings):
        return PlacedSites(sites_from_points(mesh, [(40.0, 40.0, 0.0)] * settings.count), settings.count,
                           float("nan"))

    monkeypatch.setitem(PLACEMENT_METHODS, "corner", corner)
    st = LesionSettings(placement="corner", count=2, diameter_mm=(4.0, 9.0)).validate()
    placed = place(plane, st)                                         # stage 1 of the pipeline
    np.testing.assert_allclose(placed.sites.points_mm, [[40.0, 40.0, 0.0]] * 2)
    assert ((placed.diameters_mm >= 4.0) & (placed.diameters_mm <= 9.0)).all()
    np.testing.assert_array_equal(placed.elements_per_mm, 14.0)       # thesis §5.2, site unknown
