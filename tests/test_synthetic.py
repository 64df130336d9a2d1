"""The synthetic creature, checked by geometry measured independently of its construction.

Every figure here is measured on the output meshes (edges, angles, components, best
rigid fits, ring radii), using only the face labels and part names, never the
generator's internal skeleton or weights.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ebdt.nodes import synthetic
from ebdt.nodes.types import Mesh
from ebdt.runner import node as node_api
from ebdt.runner.types import Frames

LIMBS = {
    "arm_L": ("upperarm_L", "forearm_L"),
    "arm_R": ("upperarm_R", "forearm_R"),
    "leg_L": ("thigh_L", "shin_L"),
    "leg_R": ("thigh_R", "shin_R"),
}


@pytest.fixture(scope="module")
def creature() -> synthetic.Creature:
    return synthetic.creature()


@pytest.fixture(scope="module")
def opposite() -> synthetic.Creature:
    return synthetic.creature(twist="opposite")


# --- independent measurements -----------------------------------------------------------


def angles_deg(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(F, 3) interior angles of every triangle, degrees."""
    out = []
    for i in range(3):
        a = V[F[:, (i + 1) % 3]] - V[F[:, i]]
        b = V[F[:, (i + 2) % 3]] - V[F[:, i]]
        cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.column_stack(out)


def part_vertices(c: synthetic.Creature, part: str) -> np.ndarray:
    F = c.source_ref.faces
    return np.unique(F[c.labels == c.parts.index(part)])


def kabsch(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Best rotation R with B - mean(B) ~ R (A - mean(A))."""
    H = (A - A.mean(0)).T @ (B - B.mean(0))
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1, 1, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


def rotation_angle(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def twist_about(R: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (degrees) of the twist of R about ``axis`` (swing-twist split)."""
    w = np.sqrt(max(0.0, 1 + np.trace(R))) / 2
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4 * w)
    return float(np.degrees(2 * np.arctan2(v @ axis, w)))


class Limb:
    """A limb's rest axis, measured from the labelled rest mesh of one character."""

    def __init__(self, rest: np.ndarray, c: synthetic.Creature, limb: str) -> None:
        upper, lower = LIMBS[limb]
        self.upper, self.lower = part_vertices(c, upper), part_vertices(c, lower)
        cu, cl = rest[self.upper].mean(0), rest[self.lower].mean(0)
        self.axis = (cl - cu) / np.linalg.norm(cl - cu)
        self.t = (rest - cu) @ self.axis
        joint = np.intersect1d(self.upper, self.lower)
        self.elbow = self.t[joint].mean()
        self.start, self.end = self.t[self.upper].min(), self.t[self.lower].max()
        self.radial = rest - cu - np.outer(self.t, self.axis)

    def ring(self, t: float, slab: float = 0.07) -> np.ndarray:
        members = np.union1d(self.upper, self.lower)
        ring = members[np.abs(self.t[members] - t) < slab]
        assert len(ring) >= 8, f"no ring of vertices at {t}"
        return ring


def ring_radius(V: np.ndarray, ring: np.ndarray) -> float:
    """Mean distance of a ring of vertices to its centroid (rigid-motion invariant)."""
    P = V[ring]
    return float(np.linalg.norm(P - P.mean(0), axis=1).mean())


def bend_angles(c: synthetic.Creature, frames: Frames, limb: str) -> np.ndarray:
    """Per frame, the angle between the limb's upper and lower part axes (degrees).

    The swing between the two parts' best rigid rotations, applied to the rest axis; a
    twist about the axis does not count.
    """
    rest = c.source_ref.vertices
    L = Limb(rest, c, limb)
    upper = L.upper[L.t[L.upper] < (L.start + L.elbow) / 2]  # away from the joint
    lower = L.lower[L.t[L.lower] > (L.elbow + L.end) / 2]
    out = []
    for i in frames:
        a = kabsch(rest[upper], frames[i][upper]) @ L.axis
        b = kabsch(rest[lower], frames[i][lower]) @ L.axis
        out.append(np.degrees(np.arccos(np.clip(a @ b, -1, 1))))
    return np.array(out)


# --- mesh ----------------------------------------------------------------------------


def test_source_and_target_share_connectivity(creature):
    c = creature
    assert np.array_equal(c.source_ref.faces, c.target.faces)
    assert c.source_ref.vertices.shape == c.target.vertices.shape
    V = len(c.source_ref.vertices)
    for frames in (c.source, c.truth, c.examples):
        assert all(frames[i].shape == (V, 3) for i in frames)


@pytest.mark.parametrize("who", ["source_ref", "target"])
def test_one_closed_connected_manifold_with_well_shaped_triangles(creature, who):
    mesh: Mesh = getattr(creature, who)
    assert 6000 <= len(mesh.faces) <= 10000
    check_closed_manifold(mesh, min_angle=15.0)


def check_closed_manifold(mesh: Mesh, *, min_angle: float) -> None:
    """One closed, connected, outward-oriented genus-0 surface, no sliver triangles."""
    V, F = mesh.vertices, mesh.faces
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    # consistently oriented closed 2-manifold: every directed edge once, its reverse once
    assert len(np.unique(directed, axis=0)) == len(directed)
    undirected, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert (counts == 2).all()
    assert len(F) - len(undirected) + len(V) == 2  # Euler characteristic of a sphere
    assert np.array_equal(np.unique(F), np.arange(len(V)))  # no unused vertices
    graph = sp.coo_matrix((np.ones(len(undirected)), undirected.T), shape=(len(V), len(V)))
    assert connected_components(graph, directed=False)[0] == 1
    area = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    assert area.min() > 1e-3 * area.mean()
    assert angles_deg(V, F).min() > min_angle
    # outward orientation: positive enclosed volume
    volume = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    assert volume > 0


def test_no_triangle_collapses_in_any_frame(creature):
    F = creature.source_ref.faces
    for frames in (creature.source, creature.truth):
        worst = min(angles_deg(frames[i], F).min() for i in frames)
        assert worst > 5.0


def test_deterministic_and_seeded():
    a, b = synthetic.creature(frames=4), synthetic.creature(frames=4)
    for name in ("source", "truth", "examples"):
        fa, fb = getattr(a, name), getattr(b, name)
        assert fa.numbers == fb.numbers
        assert all(np.array_equal(fa[i], fb[i]) for i in fa)
    assert np.array_equal(a.source_ref.vertices, b.source_ref.vertices)
    assert np.array_equal(a.labels, b.labels)
    other = synthetic.creature(frames=4, seed=1)
    assert not np.allclose(a.source[1], other.source[1])
    assert np.array_equal(a.source_ref.faces, other.source_ref.faces)


def test_lazy_creature_poses_on_demand_identically():
    eager = synthetic.creature(frames=5, resolution=1, examples=[1, 3])
    lazy = synthetic.creature(frames=5, resolution=1, examples=[1, 3], lazy=True)
    for name in ("source", "truth", "examples"):
        fe, fl = getattr(eager, name), getattr(lazy, name)
        assert "lazy" in repr(fl) and "lazy" not in repr(fe)
        assert fl.numbers == fe.numbers
        assert all(np.array_equal(fl[i], fe[i]) for i in fe)  # bit for bit
    # posed on each access, nothing retained: two reads are two arrays
    assert lazy.source[2] is not lazy.source[2]
    assert np.array_equal(lazy.source[4], lazy.source[4])
    assert np.array_equal(lazy.labels, eager.labels)
    assert np.array_equal(lazy.target.vertices, eager.target.vertices)


def test_center_split_adds_quad_centers_and_keeps_the_corners():
    """The center split has twice the triangles; its first vertices are the quad mesh's
    corners, posed exactly as with the diagonal split, and every added vertex sits at the
    mean of its four neighbours (the quad's corners)."""
    diagonal = synthetic.creature(frames=3, resolution=1)
    center = synthetic.creature(frames=3, resolution=1, split="center")
    F = center.source_ref.faces
    assert len(F) == 2 * len(diagonal.source_ref.faces)
    check_closed_manifold(center.source_ref, min_angle=10.0)
    check_closed_manifold(center.target, min_angle=10.0)
    n = len(diagonal.source_ref.vertices)
    for frames_c, frames_d in ((center.source, diagonal.source), (center.truth, diagonal.truth)):
        for i in frames_d:
            np.testing.assert_allclose(frames_c[i][:n], frames_d[i], rtol=0, atol=1e-12)
    V = center.source_ref.vertices
    added = np.arange(n, len(V))
    # each added vertex is a fan center: the corners it touches are 4 distinct old vertices
    touching = F[np.isin(F, added).any(axis=1)]
    centers = touching.max(axis=1)
    corners = np.sort(touching, axis=1)[:, :2]
    for k in added[:50]:
        ring = np.unique(corners[centers == k])
        assert len(ring) == 4
        np.testing.assert_allclose(V[k], V[ring].mean(axis=0), atol=1e-12)


# --- parts and proportions -----------------------------------------------------------


def test_parts_torso_head_tail_and_four_two_segment_limbs(creature):
    c = creature
    present = set(np.unique(c.labels))
    assert len(present) >= 9
    assert present == set(range(len(c.parts)))
    for part in ("pelvis", "chest", "head", "tail", *np.ravel(list(LIMBS.values()))):
        assert part in c.parts
    F = c.source_ref.faces
    for limb, (upper, lower) in LIMBS.items():
        # the two segments meet along a ring of shared vertices: a joint, no gap
        shared = np.intersect1d(part_vertices(c, upper), part_vertices(c, lower))
        assert len(shared) >= 16, limb
        # each part is one connected patch of faces
        for part in (upper, lower):
            faces = F[c.labels == c.parts.index(part)]
            edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
            graph = sp.coo_matrix(
                (np.ones(len(edges)), edges.T), shape=(len(c.source_ref.vertices),) * 2
            )
            n, comp = connected_components(graph, directed=False)
            assert len(np.unique(comp[np.unique(faces)])) == 1, part


def test_target_has_other_proportions(creature):
    c = creature
    for limb in LIMBS:
        src = Limb(c.source_ref.vertices, c, limb)
        tgt = Limb(c.target.vertices, c, limb)
        members = np.union1d(src.upper, src.lower)
        length_ratio = np.ptp(tgt.t[members]) / np.ptp(src.t[members])
        assert 1.3 <= length_ratio <= 1.5, (limb, length_ratio)
        thickness = [np.linalg.norm(L.radial[L.upper], axis=1).mean() for L in (src, tgt)]
        assert thickness[1] / thickness[0] < 0.9, limb
    torso = np.union1d(part_vertices(c, "pelvis"), part_vertices(c, "chest"))
    ratio = np.ptp(c.target.vertices[torso], axis=0) / np.ptp(c.source_ref.vertices[torso], axis=0)
    assert (ratio > 1.1).all()
    s_box, t_box = (np.ptp(m.vertices, axis=0) for m in (c.source_ref, c.target))
    assert abs(t_box[0] / t_box[2] - s_box[0] / s_box[2]) > 0.1  # arm span / height


# --- animation -----------------------------------------------------------------------


def test_frame_numbering_and_examples(creature):
    c = creature
    assert c.source.numbers == list(range(24)) == c.truth.numbers
    keys = c.examples.numbers
    assert keys == list(c.key_frames) and len(keys) == 3
    assert all(0 <= k < 24 for k in keys)
    assert min(np.diff(keys)) >= 4  # spread over the animation
    for k in keys:
        assert np.array_equal(c.examples[k], c.truth[k])
    short = synthetic.creature(frames=7, examples=[5, 2])
    assert short.source.numbers == list(range(7))
    assert short.examples.numbers == [2, 5]
    assert np.array_equal(short.examples[5], short.truth[5])


def test_key_frames_are_strong_poses(creature):
    c = creature
    bends = np.array([bend_angles(c, c.source, limb) for limb in LIMBS])  # (4, frames)
    strength = (bends**2).sum(axis=0)
    strongest = int(np.argmax(strength))
    assert min(abs(strongest - k) for k in c.key_frames) <= 1
    # each limb is strongly bent in at least one example
    assert (bends[:, list(c.key_frames)].max(axis=1) > 60).all()


def test_large_rotations(creature):
    c = creature
    for limb in LIMBS:
        bend = bend_angles(c, c.source, limb)
        assert bend.max() > 98 and bend.min() < 15, (limb, bend.min(), bend.max())
        assert np.allclose(bend, bend_angles(c, c.truth, limb), atol=8)  # same joint angles
    rest = c.source_ref.vertices
    pelvis, chest = part_vertices(c, "pelvis"), part_vertices(c, "chest")
    turn = [rotation_angle(kabsch(rest[pelvis], c.source[i][pelvis])) for i in c.source]
    assert max(turn) > 15  # the torso turns
    for limb, parent in (("arm_L", chest), ("arm_R", chest), ("leg_L", pelvis)):
        L = Limb(rest, c, limb)
        mid = L.upper[np.abs(L.t[L.upper] - (L.start + L.elbow) / 2) < 0.25 * (L.elbow - L.start)]
        swing = [
            rotation_angle(kabsch(rest[parent], V[parent]).T @ kabsch(rest[mid], V[mid]))
            for V in (c.source[i] for i in c.source)
        ]
        assert max(swing) > 35, (limb, max(swing))  # shoulders and hips swing


# --- characteristic deformation -------------------------------------------------------


def _radius_ratios(c, frames, rest, limb, frame):
    """Ring radius frame / rest over the inner upper segment, and at the joint."""
    L = Limb(rest, c, limb)
    length = L.elbow - L.start
    inner = np.linspace(L.start + 0.2 * length, L.elbow - 0.35 * length, 9)
    upper = [ring_radius(frames[frame], L.ring(t)) / ring_radius(rest, L.ring(t)) for t in inner]
    joint = L.ring(L.elbow)
    return np.array(upper), ring_radius(frames[frame], joint) / ring_radius(rest, joint)


@pytest.mark.parametrize("limb", list(LIMBS))
def test_source_bulges_target_creases(creature, limb):
    c = creature
    frame = int(np.argmax(bend_angles(c, c.source, limb)))
    src_upper, src_joint = _radius_ratios(c, c.source, c.source_ref.vertices, limb, frame)
    tgt_upper, tgt_joint = _radius_ratios(c, c.truth, c.target.vertices, limb, frame)
    assert src_upper.max() > 1.15  # a muscle on the upper segment, ~ +35 % x lobe
    assert np.abs(tgt_upper - 1).max() < 0.04  # the target's upper segment stays rigid
    assert tgt_joint < src_joint - 0.12  # the target folds in at the joint
    straight = int(np.argmin(bend_angles(c, c.source, limb)))
    src_upper, _ = _radius_ratios(c, c.source, c.source_ref.vertices, limb, straight)
    assert np.abs(src_upper - 1).max() < 0.04  # no bulge when straight


def _forearm_twist(c, frames, rest, limb, frame):
    L = Limb(rest, c, limb)
    lower = L.lower
    length = L.end - L.elbow
    near = lower[(L.t[lower] > L.elbow + 0.45 * length) & (L.t[lower] < L.elbow + 0.55 * length)]
    far = lower[L.t[lower] > L.elbow + 0.85 * length]
    base = lower[(L.t[lower] > L.elbow + 0.05 * length) & (L.t[lower] < L.elbow + 0.2 * length)]
    V = frames[frame]
    R_base = kabsch(rest[base], V[base])
    axis = R_base @ L.axis
    mid = twist_about(kabsch(rest[near], V[near]) @ R_base.T, axis)
    end = twist_about(kabsch(rest[far], V[far]) @ R_base.T, axis)
    return mid, end


@pytest.mark.parametrize("limb", ["arm_L", "arm_R"])
def test_forearm_twist_distribution(creature, opposite, limb):
    c = creature
    frame = int(np.argmin(bend_angles(c, c.source, limb)))  # straight arm, largest twist
    s_mid, s_end = _forearm_twist(c, c.source, c.source_ref.vertices, limb, frame)
    t_mid, t_end = _forearm_twist(c, c.truth, c.target.vertices, limb, frame)
    o_mid, o_end = _forearm_twist(opposite, opposite.truth, opposite.target.vertices, limb, frame)
    assert abs(s_end) > 45 and abs(t_end) > 45  # a strong forearm twist
    assert np.sign(s_end) == np.sign(t_end) == -np.sign(o_end)
    assert abs(o_end - s_end) > 90  # the example corrections differ by >= 45 degrees
    # source: twist concentrated at the wrist; target: spread along the forearm
    assert abs(s_mid) / abs(s_end) < 0.35
    assert abs(t_mid) / abs(t_end) > 0.45


def test_opposite_twist_changes_truth_not_source(creature, opposite):
    for i in creature.source:
        assert np.array_equal(creature.source[i], opposite.source[i])
    assert np.array_equal(creature.target.vertices, opposite.target.vertices)
    changed = [not np.allclose(creature.truth[i], opposite.truth[i]) for i in creature.truth]
    assert sum(changed) >= 20


def test_skeleton_only_option_removes_the_characteristic():
    plain = synthetic.creature(frames=4, characteristic=False)
    full = synthetic.creature(frames=4)
    assert np.array_equal(plain.source_ref.vertices, full.source_ref.vertices)
    assert not np.allclose(plain.source[2], full.source[2])
    limb = "arm_L"
    frame = int(np.argmax(bend_angles(plain, plain.source, limb)))
    upper, _ = _radius_ratios(plain, plain.source, plain.source_ref.vertices, limb, frame)
    assert np.abs(upper - 1).max() < 0.04


# --- node and errors -----------------------------------------------------------------


def test_node_outputs():
    spec = node_api.get("synthetic.creature")
    assert not spec.inputs and not spec.per_frame
    assert set(spec.outputs) == {"source_ref", "source", "target", "truth", "examples", "labels"}
    assert spec.outputs["labels"].type_name == "Labels"
    assert spec.outputs["source"].type_name == "Frames[Vertices]"
    assert {"seed", "frames", "examples", "resolution", "twist", "subdivide"} <= set(spec.params)
    params = {n: p.default for n, p in spec.params.items()}
    out = spec.run_whole({}, {**params, "frames": 3, "resolution": 1})
    assert isinstance(out["source_ref"], Mesh) and isinstance(out["truth"], Frames)
    assert out["labels"].shape == (len(out["source_ref"].faces),)
    assert out["source"].numbers == [0, 1, 2]


def test_resolution_and_subdivide_scale_the_face_count():
    base = len(synthetic.creature(frames=2, resolution=1).source_ref.faces)
    finer = synthetic.creature(frames=2, resolution=1, subdivide=1)
    assert len(finer.source_ref.faces) == 4 * base
    assert len(synthetic.creature(frames=2, resolution=2).source_ref.faces) == 4 * base
    assert np.array_equal(finer.source_ref.faces, finer.target.faces)
    assert finer.labels.shape == (4 * base,)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"frames": 1}, "frames"),
        ({"examples": [3, 99]}, "99"),
        ({"examples": []}, "at least one"),
        ({"twist": "sideways"}, "twist"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": 2.5}, "resolution"),
        ({"subdivide": -1}, "subdivide"),
        ({"seed": -1}, "seed"),
        ({"split": "edge"}, "split"),
        ({"examples": [1.5]}, "examples"),
    ],
)
def test_bad_parameters_raise(kwargs, message):
    with pytest.raises(synthetic.CreatureError, match=message):
        synthetic.creature(**kwargs)
    assert issubclass(synthetic.CreatureError, ValueError)


def test_plain_transfer_error_is_the_characteristic_deformation():
    """Deformation transfer carries the shared skeleton motion almost exactly; what it
    gets wrong on this creature is the characteristic deformation (measured against the
    ground truth, with and without it)."""
    from ebdt.nodes.evaluate import truth_error
    from ebdt.nodes.transfer import DeformationTransfer

    errors = {}
    for characteristic in (True, False):
        c = synthetic.creature(frames=6, characteristic=characteristic)
        dt = DeformationTransfer(c.source_ref, c.target)
        errors[characteristic] = np.array(
            [truth_error(dt.transfer(c.source[i]), c.truth[i], c.target.vertices) for i in c.source]
        )
    full, skeleton = errors[True][:, 0].mean(), errors[False][:, 0].mean()
    assert skeleton < 0.001  # < 0.1 % of the bounding-box diagonal
    assert full > 2 * skeleton


# --- variety: the broad benchmark's creature family --------------------------------------

VARIETY_SEEDS = (0, 5, 100)


@pytest.fixture(scope="module", params=VARIETY_SEEDS)
def varied(request: pytest.FixtureRequest) -> synthetic.Creature:
    from ebdt.nodes.synthetic.variety import variety

    return synthetic.creature(
        seed=request.param, variety=True, frames=variety(request.param).frames
    )


def test_variety_off_is_the_default_creature(creature):
    off = synthetic.creature(variety=False)
    assert np.array_equal(off.target.vertices, creature.target.vertices)
    assert all(np.array_equal(off.truth[i], creature.truth[i]) for i in creature.truth)
    assert off.key_frames == creature.key_frames


def test_variety_draws_per_seed_and_is_deterministic():
    from ebdt.nodes.synthetic.variety import FRAMES, KINDS, variety

    families = [variety(seed) for seed in range(12)]
    assert variety(3) == families[3]  # same seed, same family
    assert all(FRAMES[0] <= v.frames <= FRAMES[1] for v in families)
    assert len({v.frames for v in families}) > 3
    kinds = {s.kind for v in families for who in v.styles.values() for s in who.values()}
    signs = {s.sign for v in families for who in v.styles.values() for s in who.values()}
    assert kinds == set(KINDS) and signs == {-1.0, 1.0}
    assert len({v.target.arm for v in families}) == len(families)  # proportions differ
    assert any(v.styles["source"] != v.styles["target"] for v in families)


def test_varied_creature_is_well_formed_and_differs_from_the_default(creature, varied):
    F = varied.source_ref.faces
    assert np.array_equal(F, varied.target.faces)  # source and target share connectivity
    assert len(F) == len(creature.source_ref.faces)  # the same cage (diagonals may differ)
    for frames in (varied.source, varied.truth):
        worst = min(angles_deg(frames[i], F).min() for i in frames)
        assert worst > 2.0
    assert not np.allclose(varied.target.vertices, creature.target.vertices)
    assert len(varied.key_frames) == 3
    # the truth differs from the skeleton-only pose: the own deformation is there
    for i in varied.key_frames:
        assert np.abs(varied.truth[i] - varied.source[i]).max() > 0.1
