import mujoco
import numpy as np
import pytest

from lerobot_rowturn.sim import corn

VARIETY = corn.VARIETIES[0]


def _plant(height: float, seed: int = 0) -> tuple[corn.PlantTraits, corn.MeshData]:
    rng = np.random.default_rng(seed)
    traits = corn.sample_traits(rng, VARIETY, height, 0.2)
    return traits, corn.plant_mesh(traits, rng)


def test_varieties_are_distinct_and_named():
    assert len(corn.VARIETIES) >= 4
    assert len({v.name for v in corn.VARIETIES}) == len(corn.VARIETIES)
    assert len({(v.leaf_width, v.leaf_droop, v.leaf_angle) for v in corn.VARIETIES}) == len(corn.VARIETIES)


def test_same_seed_same_mesh():
    (t1, m1), (t2, m2) = _plant(2.4, seed=3), _plant(2.4, seed=3)
    assert t1 == t2
    np.testing.assert_array_equal(m1.vertices, m2.vertices)
    np.testing.assert_array_equal(m1.faces, m2.faces)
    np.testing.assert_array_equal(m1.texcoords, m2.texcoords)
    assert not np.array_equal(m1.vertices, _plant(2.4, seed=4)[1].vertices)


@pytest.mark.parametrize("height", [0.5, 1.2, 1.7, 2.4, 3.0])
@pytest.mark.parametrize("variety", corn.VARIETIES, ids=lambda v: v.name)
def test_mesh_is_valid(height: float, variety: corn.CornVariety):
    rng = np.random.default_rng(1)
    traits = corn.sample_traits(rng, variety, height, 0.9)
    mesh = corn.plant_mesh(traits, rng)
    n = len(mesh.vertices)
    assert mesh.vertices.dtype == np.float32 and mesh.vertices.shape == (n, 3)
    assert mesh.faces.dtype == np.int32 and mesh.faces.shape[1] == 3
    assert mesh.texcoords.dtype == np.float32 and mesh.texcoords.shape == (n, 2)
    assert mesh.faces.min() >= 0 and mesh.faces.max() < n
    assert np.unique(mesh.faces).size == n  # every vertex is used
    assert np.all((mesh.texcoords >= 0) & (mesh.texcoords <= 1))
    assert np.isfinite(mesh.vertices).all()
    assert mesh.vertices[:, 2].max() == pytest.approx(height, rel=1e-3)
    assert mesh.vertices[:, 2].min() >= -1e-6
    assert np.abs(mesh.vertices[:, :2]).max() < 1.5  # leaves reach out, not across the field
    assert len(mesh.faces) <= 400


def test_taller_stage_has_more_and_longer_leaves():
    rng = np.random.default_rng(0)
    young = [corn.sample_traits(rng, VARIETY, 0.5, 0.0) for _ in range(50)]
    mature = [corn.sample_traits(rng, VARIETY, 2.4, 0.0) for _ in range(50)]
    assert max(t.leaf_count for t in young) < min(t.leaf_count for t in mature)
    assert 12 <= np.mean([t.leaf_count for t in mature]) <= 16
    assert np.mean([t.leaf_length for t in young]) < np.mean([t.leaf_length for t in mature])
    assert len(_plant(0.5)[1].faces) < len(_plant(2.4)[1].faces)


def test_tassel_only_on_tall_plants():
    rng = np.random.default_rng(0)
    assert not corn.sample_traits(rng, VARIETY, 0.5, 0.0).tassel
    assert not corn.sample_traits(rng, VARIETY, 1.2, 0.0).tassel
    assert corn.sample_traits(rng, VARIETY, 2.4, 0.0).tassel
    # The tassel sits on top: with a tassel, the highest vertices are near the stalk axis.
    _, mesh = _plant(2.4)
    top = mesh.vertices[mesh.vertices[:, 2] > 2.3]
    assert len(top) and np.linalg.norm(top[:, :2], axis=1).max() < 0.3


def test_sample_traits_uses_only_rng():
    a = corn.sample_traits(np.random.default_rng(7), VARIETY, 1.5, 0.3)
    np.random.seed(123)
    b = corn.sample_traits(np.random.default_rng(7), VARIETY, 1.5, 0.3)
    assert a == b and a.tint == 0.3 and a.height == 1.5


def test_merge_applies_yaw_and_translation():
    _, m = _plant(1.2)
    pos = np.array([[1.0, 2.0, 0.5], [-3.0, 0.0, 0.0]])
    merged = corn.merge_meshes([m, m], pos, np.array([np.pi / 2, 0.0]))
    n = len(m.vertices)
    assert merged.vertices.shape == (2 * n, 3)
    v = m.vertices.astype(np.float64)
    rotated = np.column_stack([-v[:, 1], v[:, 0], v[:, 2]]) + pos[0]
    np.testing.assert_allclose(merged.vertices[:n], rotated, atol=1e-5)
    np.testing.assert_allclose(merged.vertices[n:], v + pos[1], atol=1e-5)
    np.testing.assert_array_equal(merged.faces[len(m.faces) :], m.faces + n)
    np.testing.assert_array_equal(merged.texcoords[n:], m.texcoords)
    flat = corn.merge_meshes([m], np.array([[1.0, 2.0]]), np.zeros(1))
    np.testing.assert_allclose(flat.vertices, v + [1.0, 2.0, 0.0], atol=1e-5)


def test_row_mesh_places_plants():
    rng = np.random.default_rng(0)
    traits = [corn.sample_traits(rng, VARIETY, h, 0.1) for h in (0.5, 1.2, 2.4)]
    xy = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    row = corn.row_mesh(traits, xy, np.zeros(3), rng)
    assert row.faces.max() < len(row.vertices)
    for (x, _), t in zip(xy, traits, strict=True):
        near = row.vertices[np.abs(row.vertices[:, 0] - x) < 2.0]
        assert near[:, 2].max() == pytest.approx(t.height, rel=1e-3)
    singles = sum(len(corn.plant_mesh(t, rng).faces) for t in traits)
    assert len(row.faces) == singles


def test_palette_texture():
    pal = corn.palette_texture()
    assert pal.dtype == np.uint8 and pal.ndim == 3 and pal.shape[2] == 3
    # Leaf colour (mid-leaf row) gets less green relative to red as tint goes from 0 to 1.
    row = pal[int(2.5 / 7 * pal.shape[0])].astype(float)
    assert row[0, 1] - row[0, 0] > row[-1, 1] - row[-1, 0]


def test_add_mesh_geom_compiles():
    rng = np.random.default_rng(0)
    heights = (0.5, 1.0, 1.7, 2.4)
    traits = [corn.sample_traits(rng, v, h, 0.1) for v, h in zip(corn.VARIETIES[:4], heights, strict=True)]
    spec = mujoco.MjSpec()
    material = corn.add_corn_assets(spec)
    assert corn.add_corn_assets(spec) == material  # idempotent
    row = corn.row_mesh(traits, np.arange(8.0).reshape(4, 2), np.zeros(4), rng)
    corn.add_mesh_geom(spec, "row0", row, material)
    corn.add_mesh_geom(spec, "row1", corn.plant_mesh(traits[0], rng), material)
    model = spec.compile()
    assert model.nmesh == 2 and model.ntex == 1
    geom = model.geom("row0")
    assert geom.contype == 0 and geom.conaffinity == 0 and geom.group == 1
    assert model.mesh_texcoordadr[0] >= 0
    np.testing.assert_allclose(model.mesh_texcoord[: len(row.texcoords)], row.texcoords, atol=1e-6)


def test_coarse_level_is_the_full_mesh_with_fewer_leaf_vertices():
    """Level 1 keeps the full mesh's leaf edges and every other part, from the same draws: only the
    midrib and one leaf station go (16 -> 6 triangles a leaf)."""
    rng = np.random.default_rng(2)
    heights = (0.6, 1.2, 1.8, 2.4, 2.8)
    traits = [corn.sample_traits(rng, v, h, 0.3) for v, h in zip(corn.VARIETIES, heights, strict=True)]
    xy, yaw = np.arange(10.0).reshape(5, 2), np.linspace(0, 3, 5)
    (full, full_pid), (coarse, coarse_pid) = corn.row_meshes(traits, xy, yaw, np.random.default_rng(5))
    np.testing.assert_array_equal(
        full.vertices, corn.row_mesh(traits, xy, yaw, np.random.default_rng(5)).vertices
    )
    assert corn.DETAIL_LEVELS == 2
    leaves = sum(t.leaf_count for t in traits)
    assert len(full.faces) - len(coarse.faces) == 10 * leaves
    assert {tuple(v) for v in coarse.vertices} <= {tuple(v) for v in full.vertices}
    for plant, t in enumerate(traits):  # each plant keeps its height (a young plant's top is a leaf's)
        top = coarse.vertices[coarse_pid == plant, 2].max()
        assert t.height - 0.03 < top <= full.vertices[full_pid == plant, 2].max() == pytest.approx(t.height)
    assert coarse.faces.max() < len(coarse.vertices) and np.unique(coarse.faces).size == len(coarse.vertices)


def test_sub_mesh_cuts_a_row_into_its_plants():
    rng = np.random.default_rng(0)
    traits = [corn.sample_traits(rng, VARIETY, h, 0.1) for h in (0.8, 1.5, 2.2, 2.6)]
    xy = np.column_stack([np.arange(4.0), np.zeros(4)])
    (mesh, pid), _ = corn.row_meshes(traits, xy, np.zeros(4), rng)
    parts = [corn.sub_mesh(mesh, pid, np.array(p)) for p in ([0, 1], [2], [3])]
    assert sum(len(p.faces) for p in parts) == len(mesh.faces)
    assert sum(len(p.vertices) for p in parts) == len(mesh.vertices)
    first = mesh.vertices[mesh.faces[pid[mesh.faces[:, 0]] == 2]]
    np.testing.assert_array_equal(parts[1].vertices[parts[1].faces], first)
