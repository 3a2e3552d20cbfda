"""Procedural corn-plant geometry: per-plant traits, low-poly plant meshes, row merging and MjSpec helpers.

A plant is a tapered stalk, alternate (distichous) arching strap leaves with a midrib fold and drooping tips,
and on tall plants a branched tassel and an ear. All plants of a row are merged into one visual mesh; colour
comes from texture coordinates into one shared palette (`palette_texture`): u = tint, v = plant part.
Leaves are emitted with both windings (MuJoCo culls back faces), each side with its own vertices so the
computed normals face the viewer.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_rowturn.sim.render import CORN_GROUP, UNUSED_DETAIL_GROUP


@dataclass(frozen=True)
class CornVariety:
    """A hybrid: the field-level look of its plants."""

    name: str
    leaf_width: float
    """Max leaf width of a mature plant, m (~0.06-0.10)."""
    leaf_droop: float
    """0..1, how much leaf tips hang."""
    leaf_angle: float
    """Leaf insertion angle from vertical, rad (~0.4-0.9)."""
    leaf_length_scale: float
    """Multiplies the stage-based leaf length."""
    stalk_radius: float
    """Stalk radius at the base of a mature plant, m (~0.01-0.015)."""


VARIETIES: tuple[CornVariety, ...] = (
    CornVariety(
        "dent", leaf_width=0.09, leaf_droop=0.5, leaf_angle=0.65, leaf_length_scale=1.0, stalk_radius=0.013
    ),
    CornVariety(
        "erect", leaf_width=0.08, leaf_droop=0.25, leaf_angle=0.42, leaf_length_scale=0.95, stalk_radius=0.012
    ),
    CornVariety(
        "droopy", leaf_width=0.1, leaf_droop=0.8, leaf_angle=0.8, leaf_length_scale=1.05, stalk_radius=0.014
    ),
    CornVariety(
        "flint", leaf_width=0.072, leaf_droop=0.45, leaf_angle=0.6, leaf_length_scale=0.9, stalk_radius=0.010
    ),
    CornVariety(
        "silage", leaf_width=0.095, leaf_droop=0.6, leaf_angle=0.7, leaf_length_scale=1.12, stalk_radius=0.015
    ),
)


@dataclass(frozen=True)
class PlantTraits:
    """One plant's shape parameters (lengths in m, angles in rad)."""

    height: float
    """Top of the plant (tassel tip, or the highest leaf before tasselling); the mesh's max z."""
    stalk_radius: float
    leaf_count: int
    leaf_length: float
    """Length of the longest (ear-level) leaf."""
    leaf_width: float
    leaf_droop: float
    leaf_angle: float
    tint: float
    """0 deep green .. 1 yellowed/dry."""
    tassel: bool


@dataclass(frozen=True)
class MeshData:
    """A triangle mesh: metres, z up; a single plant has its base at the origin."""

    vertices: np.ndarray
    """(n, 3) float32."""
    faces: np.ndarray
    """(m, 3) int32 vertex indices."""
    texcoords: np.ndarray
    """(n, 2) float32 in [0, 1], into `palette_texture`."""


TASSEL_MIN_HEIGHT = 1.6
"""Plants at least this tall (m) have a tassel and an ear."""
_V6_HEIGHT, _MATURE_HEIGHT = 0.5, 2.2

# Palette rows (v): one plant part each; columns (u): tint 0..1. Leaf vertices ramp from base to tip rows.
_STALK, _LEAF_BASE, _, _LEAF_TIP, _TASSEL, _HUSK, _SILK = range(7)  # row 2: leaf middle
_PALETTE_KEYS = np.array(  # per part: RGB at tint 0, 0.5, 1
    [
        [[78, 128, 48], [128, 146, 64], [176, 160, 104]],  # stalk
        [[66, 132, 46], [122, 152, 58], [182, 166, 98]],  # leaf base
        [[36, 104, 30], [98, 134, 42], [168, 148, 78]],  # leaf middle
        [[48, 112, 34], [132, 140, 54], [178, 152, 94]],  # leaf tip
        [[152, 150, 80], [188, 166, 100], [172, 138, 88]],  # tassel
        [[94, 150, 60], [140, 160, 80], [200, 186, 132]],  # ear husk
        [[150, 110, 60], [140, 92, 52], [110, 76, 46]],  # silk
    ],
    dtype=np.float64,
)
_PALETTE_W, _ROW_PX = 32, 4
_N_ROWS = len(_PALETTE_KEYS)

# Leaf: arc-length stations base..tip, relative width and midrib fold (rad). Stations 0-1 have left/midrib/
# right vertices (folded blade), station 2 left/right (the fold fades out), the tip is a point: 8 tris a side.
_LEAF_S = np.array([0.0, 0.35, 0.7, 1.0])
_LEAF_W = np.array([0.6, 1.0, 0.85, 0.0])
_LEAF_FOLD = np.array([0.5, 0.35, 0.0, 0.0])
_LEAF_FACES = np.array(
    [[0, 1, 3], [1, 4, 3], [1, 2, 4], [2, 5, 4], [3, 4, 6], [4, 7, 6], [4, 5, 7], [6, 7, 8]]
)
_LEAF_STATION = np.array([0, 0, 0, 1, 1, 1, 2, 2, 3])  # station of each leaf vertex
# Leaves by detail level (`row_meshes`), from the same vertices: (kept vertices, faces into them). Level 1,
# for plants seen from afar, drops the midrib and station 2: the blade is flat between the same edges and
# tapers straight from its widest station to the tip, 3 tris a side.
_LEAF_LODS = (
    (np.arange(9), _LEAF_FACES),
    (np.array([0, 2, 3, 5, 8]), np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]])),
)
DETAIL_LEVELS = len(_LEAF_LODS)
_N_FINE = 24  # integration steps along a leaf's centreline
_STALK_SIDES = 4
_TASSEL_BRANCHES = 4


def _tube_faces(sides: int, rings: int) -> np.ndarray:
    """Outward faces of a tube of `rings` rings x `sides` vertices (ring-major)."""
    j = np.arange(sides)
    a = (np.arange(rings - 1)[:, None] * sides + j).ravel()
    b = (np.arange(rings - 1)[:, None] * sides + (j + 1) % sides).ravel()
    return np.concatenate([np.stack([a, b, b + sides], 1), np.stack([a, b + sides, a + sides], 1)])


_STALK_FACES = _tube_faces(_STALK_SIDES, 3)
_BRANCH_FACES = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]])
_EAR_FACES = np.array(
    [[0, (k + 1) % 4 + 1, k + 1] for k in range(4)] + [[5, k + 1, (k + 1) % 4 + 1] for k in range(4)]
)
_SPIKE_FACES = np.array([[0, 1, 3], [1, 2, 3], [2, 0, 3]])


def palette_texture() -> np.ndarray:
    """The shared corn palette, (28, 32, 3) uint8 (rows x columns).

    Columns (u) run over tint 0 (deep green) .. 1 (yellowed/dry). Rows (v, v = 0 is the first row) are
    plant parts, 4 pixel rows each: 0 stalk, 1 leaf base, 2 leaf middle, 3 leaf tip, 4 tassel, 5 ear husk,
    6 silk. Texcoords hit texel centres (see `_uv`), so linear filtering never blends across the border.
    """
    t = np.linspace(0.0, 1.0, _PALETTE_W)
    keys = _PALETTE_KEYS
    lo = keys[:, 0, None] + (keys[:, 1, None] - keys[:, 0, None]) * np.clip(2 * t, 0, 1)[None, :, None]
    rows = np.where(
        (t <= 0.5)[None, :, None],
        lo,
        keys[:, 1, None] + (keys[:, 2, None] - keys[:, 1, None]) * np.clip(2 * t - 1, 0, 1)[None, :, None],
    )
    return np.repeat(np.round(rows).astype(np.uint8), _ROW_PX, axis=0)


def _uv(tint: np.ndarray | float, row: np.ndarray | float) -> np.ndarray:
    """Texcoords (..., 2) for tint in [0, 1] and a (fractional) palette row, at texel centres."""
    tint, row = np.broadcast_arrays(np.asarray(tint, np.float64), np.asarray(row, np.float64))
    u = (0.5 + np.clip(tint, 0, 1) * (_PALETTE_W - 1)) / _PALETTE_W
    v = (np.clip(row, 0, _N_ROWS - 1) + 0.5) / _N_ROWS
    return np.stack([u, v], -1)


def _stage(height: float) -> float:
    """Growth stage 0 (V6) .. 1 (mature) implied by plant height."""
    return float(np.clip((height - _V6_HEIGHT) / (_MATURE_HEIGHT - _V6_HEIGHT), 0.0, 1.0))


def sample_traits(rng: np.random.Generator, variety: CornVariety, height: float, tint: float) -> PlantTraits:
    """One plant of `variety` at the growth stage implied by `height` (m), with per-plant jitter from `rng`.

    Leaf count (~6 at 0.5 m .. 13-16 when mature), leaf length, width and stalk radius grow with the stage;
    plants of at least `TASSEL_MIN_HEIGHT` have a tassel. `tint` is kept (clipped to [0, 1]).
    """
    st = _stage(height)
    j = rng.normal(size=6)
    return PlantTraits(
        height=float(height),
        stalk_radius=float(variety.stalk_radius * (0.45 + 0.55 * st) * (1 + 0.08 * j[0])),
        leaf_count=int(np.clip(round(6 + 9 * st + 0.7 * j[1]), 4, 16)),
        leaf_length=float(variety.leaf_length_scale * (0.36 + 0.6 * st) * (1 + 0.07 * j[2])),
        leaf_width=float(variety.leaf_width * (0.55 + 0.45 * st) * (1 + 0.08 * j[3])),
        leaf_droop=float(np.clip(variety.leaf_droop * (0.65 + 0.35 * st) + 0.06 * j[4], 0, 1)),
        leaf_angle=float(np.clip(variety.leaf_angle + 0.06 * j[5], 0.2, 1.3)),
        tint=float(np.clip(tint, 0, 1)),
        tassel=height >= TASSEL_MIN_HEIGHT,
    )


def _xyz(x: np.ndarray | float, y: np.ndarray | float, z: np.ndarray | float) -> np.ndarray:
    """Broadcast x, y, z and stack them into (..., 3)."""
    return np.stack(np.broadcast_arrays(x, y, z), -1)


class _Builder:
    """Collects instanced parts (vertices, uv, plant index, template faces) and assembles one mesh per
    detail level: a part added with ``lods`` has its own vertex subset and faces at each level."""

    def __init__(self, n_plants: int, levels: int) -> None:
        self.parts: list[list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = [
            [] for _ in range(levels)
        ]
        self.zmax = np.zeros(n_plants)

    def add(
        self,
        verts: np.ndarray,
        uv: np.ndarray,
        pid: np.ndarray,
        faces: np.ndarray,
        both: bool,
        lods: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> None:
        """Add instances: verts (N, k, 3), uv broadcastable to (N, k, 2), pid (N,), faces (f, 3) into k.

        `both` adds a back side (reversed winding, own vertices so that the computed normals face out).
        `lods`: (kept vertices, faces into them) per detail level; without it every level gets the part.
        """
        np.maximum.at(self.zmax, pid, verts[..., 2].max(1))
        uv = np.broadcast_to(uv, (*verts.shape[:2], 2))
        for level, parts in enumerate(self.parts):
            keep, f = lods[level] if lods is not None else (slice(None), faces)
            parts.append((verts[:, keep], uv[:, keep], pid, f))
            if both:
                parts.append((verts[:, keep], uv[:, keep], pid, f[:, ::-1]))

    def meshes(self, heights: np.ndarray) -> list[tuple[MeshData, np.ndarray]]:
        """Each level's mesh and each of its vertices' plant, every plant's z scaled so that its top (at
        full detail) is at `heights`: coarser levels share the full mesh's vertices."""
        return [self._mesh(parts, heights) for parts in self.parts]

    def _mesh(self, parts: list, heights: np.ndarray) -> tuple[MeshData, np.ndarray]:
        verts, uvs, pids, faces, base = [], [], [], [], 0
        for v, uv, pid, f in parts:
            n, k = v.shape[:2]
            verts.append(v.reshape(-1, 3))
            uvs.append(uv.reshape(-1, 2))
            pids.append(np.repeat(pid, k))
            faces.append((f[None] + (base + k * np.arange(n))[:, None, None]).reshape(-1, 3))
            base += n * k
        vertices, pid = np.concatenate(verts), np.concatenate(pids)
        vertices[:, 2] = np.maximum(vertices[:, 2] * (heights / self.zmax)[pid], 0.0)  # tips rest on the soil
        mesh = MeshData(
            vertices=vertices.astype(np.float32),
            faces=np.concatenate(faces).astype(np.int32),
            texcoords=np.concatenate(uvs).astype(np.float32),
        )
        return mesh, pid


@dataclass(frozen=True)
class _PlantArrays:
    """`PlantTraits` of many plants as arrays, and where each plant's stalk ends."""

    h: np.ndarray
    r0: np.ndarray
    leaf_length: np.ndarray
    leaf_width: np.ndarray
    droop: np.ndarray
    angle: np.ndarray
    tint: np.ndarray
    leaf_count: np.ndarray
    tassel: np.ndarray
    z_top: np.ndarray

    @classmethod
    def of(cls, traits: Sequence[PlantTraits]) -> "_PlantArrays":
        h, r0, ll, wid, droop, angle, tint = (
            np.array([getattr(t, k) for t in traits], np.float64)
            for k in (
                "height",
                "stalk_radius",
                "leaf_length",
                "leaf_width",
                "leaf_droop",
                "leaf_angle",
                "tint",
            )
        )
        tas = np.array([t.tassel for t in traits], bool)
        z_top = np.where(tas, 0.84 * h, h * (0.35 + 0.35 * np.clip((h - _V6_HEIGHT) / 1.1, 0, 1)))
        cnt = np.array([t.leaf_count for t in traits], np.int64)
        return cls(h, r0, ll, wid, droop, angle, tint, cnt, tas, z_top)


def _plants(
    traits: Sequence[PlantTraits], rng: np.random.Generator, levels: int = DETAIL_LEVELS
) -> list[tuple[MeshData, np.ndarray]]:
    """All plants at the origin as one mesh for each of the first ``levels`` detail levels (vectorised over
    plants), with each vertex's plant index; the random draws do not depend on ``levels``."""
    p = _PlantArrays.of(traits)
    out = _Builder(len(traits), levels)
    _add_stalks(out, p, rng)
    phi, z0, first = _add_leaves(out, p, rng)
    tp = np.flatnonzero(p.tassel)
    if len(tp):
        _tassels_and_ears(
            out,
            rng,
            tp,
            p.h[tp],
            p.z_top[tp],
            p.r0[tp],
            p.tint[tp],
            phi,
            z0,
            first[tp] + np.round(0.45 * (p.leaf_count[tp] - 1)).astype(np.int64),
        )
    return out.meshes(p.h)


def _add_stalks(out: _Builder, p: _PlantArrays, rng: np.random.Generator) -> None:
    """Each stalk a tapered square tube (smooth normals make it look round)."""
    n_p = len(p.h)
    ang = np.arange(_STALK_SIDES) * 2 * np.pi / _STALK_SIDES + rng.uniform(0, np.pi, (n_p, 1, 1))
    rad = p.r0[:, None, None] * np.array([1.0, 0.8, 0.5])[:, None]
    zr = p.z_top[:, None, None] * np.array([0.0, 0.5, 1.0])[:, None]
    stalk = _xyz(rad * np.cos(ang), rad * np.sin(ang), zr).reshape(n_p, -1, 3)
    out.add(stalk, _uv(p.tint, _STALK)[:, None], np.arange(n_p), _STALK_FACES, both=False)


def _add_leaves(
    out: _Builder, p: _PlantArrays, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every leaf of every plant (vectorised over all leaves), alternating ~180 deg with jitter; returns
    each leaf's azimuth and node height and each plant's first leaf, where the ears go."""
    cnt, tas, z_top, r0 = p.leaf_count, p.tassel, p.z_top, p.r0
    up = np.array([0.0, 0.0, 1.0])
    n = int(cnt.sum())
    pl = np.repeat(np.arange(len(p.h)), cnt)
    first = np.cumsum(cnt) - cnt
    i = np.arange(n) - first[pl]
    q = i / np.maximum(cnt[pl] - 1, 1)  # node position, 0 = lowest leaf
    z0 = z_top[pl] * (0.03 + 0.9 * q**1.25)
    phi = rng.uniform(0, 2 * np.pi, len(p.h))[pl] + np.pi * i + rng.normal(0, 0.25, n)
    rel = (0.6 + 0.4 * np.exp(-(((q - 0.5) / 0.35) ** 2))) * (1 + 0.06 * rng.normal(size=n))
    length = p.leaf_length[pl] * rel
    width = p.leaf_width[pl] * (0.75 + 0.25 * rel) * (1 + 0.06 * rng.normal(size=n))
    th0 = p.angle[pl] * (1.3 - 0.5 * q) + rng.normal(0, 0.08, n)
    dr = np.clip(p.droop[pl] * (0.7 + 0.6 * rel) + rng.normal(0, 0.06, n), 0, 1)
    dth = np.clip(dr * (3.0 - th0), 0, 2.7 - th0)
    bend = rng.normal(0, 0.08, n)
    roll = (rng.normal(0, 0.5, n)[:, None] * _LEAF_S)[..., None]  # the blade twists towards its tip

    # Centreline in the leaf's vertical plane: the angle from vertical grows along the arc length.
    sf = (np.arange(_N_FINE) + 0.5) / _N_FINE
    thf = th0[:, None] + dth[:, None] * sf**1.2
    step = length[:, None] / _N_FINE
    rc = np.concatenate([np.zeros((n, 1)), np.cumsum(np.sin(thf) * step, 1)], 1)
    zc = np.concatenate([np.zeros((n, 1)), np.cumsum(np.cos(thf) * step, 1)], 1)
    idx = _LEAF_S * _N_FINE
    i0 = np.minimum(idx.astype(int), _N_FINE - 1)
    fr = idx - i0
    rs = (rc[:, i0] * (1 - fr) + rc[:, i0 + 1] * fr)[..., None]  # (L, S, 1)
    zs = (zc[:, i0] * (1 - fr) + zc[:, i0 + 1] * fr)[..., None]
    th = (th0[:, None] + dth[:, None] * _LEAF_S**1.2)[..., None]

    d = _xyz(np.cos(phi), np.sin(phi), 0.0)[:, None]  # outward, (L, 1, 3)
    b = _xyz(-np.sin(phi), np.cos(phi), 0.0)[:, None]  # lateral
    nrm = -np.cos(th) * d + np.sin(th) * up  # the blade's upper-side normal, (L, S, 3)
    side, nrm = np.cos(roll) * b + np.sin(roll) * nrm, np.cos(roll) * nrm - np.sin(roll) * b
    r_node = (r0[pl] * (1 - 0.5 * z0 / np.maximum(z_top[pl], 1e-6)))[:, None, None]
    centre = (
        (r_node + rs) * d
        + (z0[:, None, None] + zs) * up
        + (bend[:, None] * length[:, None] * _LEAF_S**2)[..., None] * b
    )
    half = (width[:, None] * _LEAF_W / 2)[..., None]
    lat, lift = half * np.cos(_LEAF_FOLD)[:, None], half * np.sin(_LEAF_FOLD)[:, None]
    left, right = centre + lat * side + lift * nrm, centre - lat * side + lift * nrm
    folded = np.stack([left[:, :2], centre[:, :2], right[:, :2]], 2).reshape(n, 6, 3)
    leaves = np.concatenate([folded, left[:, 2:3], right[:, 2:3], centre[:, 3:]], 1)
    # Lowest leaves of mature plants are yellower; the palette ramps from leaf base to tip along each leaf.
    senesce = np.where(tas[pl], 0.35 * np.clip(1 - i / 3, 0, 1), 0.0)
    row = _LEAF_BASE + (_LEAF_TIP - _LEAF_BASE) * _LEAF_S
    uv = _uv((p.tint[pl] + senesce + rng.normal(0, 0.04, n))[:, None], row[_LEAF_STATION])
    out.add(leaves, uv, pl, _LEAF_FACES, both=True, lods=_LEAF_LODS)
    return phi, z0, first


def _tassels_and_ears(
    out: _Builder,
    rng: np.random.Generator,
    tp: np.ndarray,
    h: np.ndarray,
    z_top: np.ndarray,
    r0: np.ndarray,
    tint: np.ndarray,
    phi: np.ndarray,
    z0: np.ndarray,
    ear_leaf: np.ndarray,
) -> None:
    """Add a tassel (spike + arching branches) and an ear (at the ear leaf's node) to plants `tp`."""
    nt, k = len(tp), _TASSEL_BRANCHES
    up = np.array([0.0, 0.0, 1.0])
    ang = np.arange(3) * 2 * np.pi / 3
    ring = _xyz(0.006 * np.cos(ang), 0.006 * np.sin(ang), z_top[:, None])
    spike = np.concatenate([ring, _xyz(0.0, 0.0, h[:, None])], 1)
    out.add(spike, _uv(tint, _TASSEL)[:, None], tp, _SPIKE_FACES, both=False)

    span = (h - z_top)[:, None]
    psi = rng.uniform(0, 2 * np.pi, (nt, 1)) + 2 * np.pi * np.arange(k) / k + rng.normal(0, 0.3, (nt, k))
    lb = (span * 0.275 * rng.uniform(0.8, 1.1, (nt, k)))[..., None]
    a1 = (0.55 + rng.normal(0, 0.1, (nt, k)))[..., None]
    a2 = (1.5 + rng.normal(0, 0.2, (nt, k)))[..., None]
    d = _xyz(np.cos(psi), np.sin(psi), 0.0)
    b = _xyz(-np.sin(psi), np.cos(psi), 0.0) * 0.004
    p0 = _xyz(0.0, 0.0, z_top[:, None] + span * rng.uniform(0.1, 0.45, (nt, k)))
    p1 = p0 + lb * (np.sin(a1) * d + np.cos(a1) * up)
    p2 = p1 + lb * (np.sin(a2) * d + np.cos(a2) * up)
    branches = np.stack([p0 + b, p0 - b, p1 + 0.8 * b, p1 - 0.8 * b, p2], 2).reshape(nt * k, 5, 3)
    out.add(branches, _uv(np.repeat(tint, k), _TASSEL)[:, None], np.repeat(tp, k), _BRANCH_FACES, both=True)

    # Ear: a closed spindle (base, ring of 4, tip) leaning out of the ear leaf's axil; husk -> silk colour.
    pe = phi[ear_leaf]
    lean = (0.35 + rng.normal(0, 0.08, nt))[:, None]
    d = _xyz(np.cos(pe), np.sin(pe), 0.0)
    axis = np.sin(lean) * d + np.cos(lean) * up
    s1 = np.cross(axis, _xyz(-np.sin(pe), np.cos(pe), 0.0))
    s2 = np.cross(axis, s1)
    length = (0.2 * (1 + 0.1 * rng.normal(size=nt)))[:, None, None]
    base = (r0[:, None] * d + (z0[ear_leaf] + 0.02)[:, None] * up)[:, None]
    ang = np.arange(4) * np.pi / 2
    ring = (
        base
        + 0.45 * length * axis[:, None]
        + 0.025 * (np.cos(ang)[:, None] * s1[:, None] + np.sin(ang)[:, None] * s2[:, None])
    )
    ear = np.concatenate([base, ring, base + length * axis[:, None]], 1)
    out.add(ear, _uv(tint[:, None], np.array([_HUSK] * 5 + [_SILK])), tp, _EAR_FACES, both=False)


def _place(vertices: np.ndarray, pid: np.ndarray, positions: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """Rotate vertices about z by `yaws[pid]` and translate them by `positions[pid]` ((k, 3) or (k, 2))."""
    pos = np.asarray(positions, np.float64)
    if pos.shape[1] == 2:
        pos = np.column_stack([pos, np.zeros(len(pos))])
    yaw = np.asarray(yaws, np.float64)[pid]
    c, s = np.cos(yaw), np.sin(yaw)
    v = vertices.astype(np.float64)
    out = np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]]) + pos[pid]
    return out.astype(np.float32)


def plant_mesh(traits: PlantTraits, rng: np.random.Generator) -> MeshData:
    """Low-poly mesh of one plant, base at the origin, max z = `traits.height`; randomness only from `rng`.

    Leaves alternate ~180 deg (with jitter) up the stalk; 16 triangles per leaf (both windings), 16 for the
    stalk, and on tasselled plants 27 for the tassel and 8 for the ear.
    """
    return _plants([traits], rng, levels=1)[0][0]


def row_mesh(
    traits: Sequence[PlantTraits], positions: np.ndarray, yaws: np.ndarray, rng: np.random.Generator
) -> MeshData:
    """Plants as one mesh, plant i rotated by `yaws[i]` about z and moved to `positions[i]`; vectorised.

    The same shapes as `merge_meshes` over `plant_mesh` calls (not the same random draws), ~20x faster.
    """
    return row_meshes(traits, positions, yaws, rng, levels=1)[0][0]


def row_meshes(
    traits: Sequence[PlantTraits],
    positions: np.ndarray,
    yaws: np.ndarray,
    rng: np.random.Generator,
    levels: int = DETAIL_LEVELS,
) -> list[tuple[MeshData, np.ndarray]]:
    """`row_mesh` at the first ``levels`` detail levels from the same draws, each with its vertices' plant
    index: level 0 is the full mesh; level 1 has coarser leaves (`_LEAF_LODS`) for plants seen from afar."""
    return [
        (MeshData(_place(mesh.vertices, pid, positions, yaws), mesh.faces, mesh.texcoords), pid)
        for mesh, pid in _plants(traits, rng, levels)
    ]


def sub_mesh(mesh: MeshData, pid: np.ndarray, plants: np.ndarray) -> MeshData:
    """The part of ``mesh`` that belongs to ``plants`` (vertex plant indices ``pid``), re-indexed."""
    keep = np.isin(pid, plants)
    index = np.cumsum(keep) - 1
    faces = mesh.faces[keep[mesh.faces[:, 0]]]
    return MeshData(mesh.vertices[keep], index[faces].astype(np.int32), mesh.texcoords[keep])


def merge_meshes(meshes: Sequence[MeshData], positions: np.ndarray, yaws: np.ndarray) -> MeshData:
    """Rotate mesh i about z by `yaws[i]` (rad), move it to `positions[i]` ((k, 3) or (k, 2)), concatenate."""
    counts = np.array([len(m.vertices) for m in meshes], dtype=np.int64)
    pid = np.repeat(np.arange(len(meshes)), counts)
    offsets = np.cumsum(counts) - counts
    return MeshData(
        vertices=_place(np.concatenate([m.vertices for m in meshes]), pid, positions, yaws),
        faces=np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]).astype(np.int32),
        texcoords=np.concatenate([m.texcoords for m in meshes]).astype(np.float32),
    )


def add_corn_assets(spec: mujoco.MjSpec, name: str = "corn") -> str:
    """Add the palette texture and its material to `spec` (once) and return the material name."""
    if spec.material(name) is None:
        pal = palette_texture()
        tex = spec.add_texture(
            name=f"{name}_palette",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            width=pal.shape[1],
            height=pal.shape[0],
            nchannel=3,
        )
        tex.data = pal.tobytes()  # the constructor's `data=` wants a list of ints; the attribute takes bytes
        mat = spec.add_material(name=name, specular=0.1, shininess=0.2, reflectance=0.0)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_palette"
    return name


def add_mesh_geom(spec: mujoco.MjSpec, name: str, mesh: MeshData, material: str, drawn: bool = True) -> None:
    """Add `mesh` as a visual-only (no collision) world-body mesh geom named `name`, in the corn's geom
    group if `drawn`, else in the group of unused detail levels."""
    # A binary .msh asset (int32 counts, float32 vertices / texcoords, int32 faces) loads ~20x faster than
    # filling uservert/userface/usertexcoord from Python; the compiler's mesh cache keys on its content.
    header = np.array([len(mesh.vertices), 0, len(mesh.texcoords), len(mesh.faces)], np.int32)
    blob = b"".join(
        a.tobytes()
        for a in (
            header,
            mesh.vertices.astype(np.float32),
            mesh.texcoords.astype(np.float32),
            mesh.faces.astype(np.int32),
        )
    )
    spec.assets = {**spec.assets, f"{name}.msh": blob}
    m = spec.add_mesh(name=name, file=f"{name}.msh")
    m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # flat leaves: the default volume inertia fails
    m.smoothnormal = (
        True  # round stalk; leaf sides have separate vertices, so front/back normals don't cancel
    )
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        material=material,
        contype=0,
        conaffinity=0,
        group=CORN_GROUP if drawn else UNUSED_DETAIL_GROUP,
    )
