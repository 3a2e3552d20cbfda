"""Builds the MuJoCo world for one generated field: scene + robot MJCF, ground, corn meshes, stalk colliders.

Rendering on a CPU is bound by draw calls and triangles, so each row's plants are merged into a few visual
meshes: pieces of `PIECE_LENGTH` along the row (`CornPieces`), few enough to keep draw calls few and small
enough for each camera to skip those out of its view (`render.CameraRig`). With a level of detail
(``lod_distance``) each piece is built at both detail levels of `corn.row_meshes` and the coarse one is
drawn where a piece is far from the robot. Each stalk gets its own invisible capsule collider. Stalks are
compliant: their contacts are soft springs (`STALK_TIMECONST`), so a stalk yields by a few centimetres
like a bending stem and pushes back when released, without adding degrees of freedom to the simulation.
The visual meshes do not bend.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_rowturn.envs import SCENE_XML
from lerobot_rowturn.envs.cameras import Rig
from lerobot_rowturn.sim import corn
from lerobot_rowturn.sim.field import Field
from lerobot_rowturn.sim.render import CORN_GROUP, UNUSED_DETAIL_GROUP

STALK_TIMECONST = 0.2
"""Time constant (s) of a mature stalk's contact spring (MuJoCo solref, critically damped): under the
robot's full traction a mature row yields about 3 cm and pushes back; younger, thinner plants are
softer (time constant grows as 1 / (height / MATURE_HEIGHT)), so V6 corn gives way."""
MATURE_HEIGHT = 2.4
STALK_SOLIMP = [0.9, 0.95, 0.001, 0.5, 2.0]
STALK_COLLIDER_HEIGHT = 0.45
"""Stalks collide up to this height (m); the robot is 0.33 m tall."""
GROUND_MARGIN = 3.0
PIECE_LENGTH = 1.0
"""Length (m) of a row's corn mesh pieces: short enough for the cameras' culling and the detail to follow
the robot, long enough to keep draw calls few."""
_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)


@dataclass(frozen=True)
class CornPieces:
    """The corn's mesh pieces (each a geom per detail level) and, with a level of detail, which is drawn."""

    geoms: np.ndarray
    """(pieces, levels) geom ids."""
    boxes: np.ndarray
    """(pieces, 4): x min, x max, y min, y max of each piece's plants."""
    corners: np.ndarray
    """(pieces * levels, 8, 3): world corners of each geom's bounding box, in ``geoms.ravel()`` order."""
    lod_distance: float | None
    """A piece whose nearest plant is farther than this (m) from the robot is drawn coarse; None: all full."""

    @classmethod
    def of(
        cls, model: mujoco.MjModel, geoms: np.ndarray, boxes: np.ndarray, lod_distance: float | None
    ) -> CornPieces:
        """The pieces of a compiled ``model``: world-body geoms, so their boxes' corners are fixed."""
        ids = geoms.ravel()
        centre, half = model.geom_aabb[ids, :3], model.geom_aabb[ids, 3:]
        rotation = np.empty((len(ids), 9))
        for row, quat in zip(rotation, model.geom_quat[ids], strict=True):
            mujoco.mju_quat2Mat(row, quat)
        local = centre[:, None] + _BOX_CORNERS * half[:, None]
        corners = model.geom_pos[ids][:, None] + local @ rotation.reshape(-1, 3, 3).transpose(0, 2, 1)
        return cls(geoms, boxes, corners, lod_distance)

    def update(self, model: mujoco.MjModel, xy: np.ndarray) -> np.ndarray:
        """Draw each piece at the level for its distance from ``xy``; returns the levels."""
        if self.lod_distance is None:
            return np.zeros(len(self.geoms), np.int64)
        x, y = float(xy[0]), float(xy[1])
        b = self.boxes
        dx = np.maximum(np.maximum(b[:, 0] - x, x - b[:, 1]), 0.0)
        dy = np.maximum(np.maximum(b[:, 2] - y, y - b[:, 3]), 0.0)
        levels = (np.hypot(dx, dy) > self.lod_distance).astype(np.int64)
        groups = np.full(self.geoms.shape, UNUSED_DETAIL_GROUP, np.int32)
        groups[np.arange(len(levels)), levels] = CORN_GROUP
        model.geom_group[self.geoms] = groups
        return levels

    def triangles(self, model: mujoco.MjModel) -> int:
        """Corn triangles drawn now."""
        drawn = self.geoms[model.geom_group[self.geoms] == CORN_GROUP]
        return int(model.mesh_facenum[model.geom_dataid[drawn]].sum())


@dataclass(frozen=True)
class World:
    """A compiled model and the indices the env needs."""

    model: mujoco.MjModel
    field: Field
    plant_geom0: int
    """Geom id of plant 0's collider; plant ``i`` is geom ``plant_geom0 + i``."""
    corn: CornPieces


def _soil_texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Tileable soil: brown base, smooth blotches and grain noise."""
    base = np.array([0.42, 0.33, 0.24]) * rng.uniform(0.8, 1.15)
    freq = np.fft.fftfreq(size)
    fx, fy = np.meshgrid(freq, freq)
    spectrum = 1.0 / (1e-3 + np.hypot(fx, fy)) ** 1.6
    noise = np.real(np.fft.ifft2(spectrum * np.exp(2j * np.pi * rng.uniform(size=(size, size)))))
    noise = (noise - noise.mean()) / noise.std()
    grain = rng.normal(0.0, 1.0, (size, size))
    shade = 1.0 + 0.18 * noise + 0.08 * grain
    img = np.clip(base[None, None, :] * shade[..., None], 0, 1)
    return (img * 255).astype(np.uint8)


def _ground_heights(rng: np.random.Generator, nrow: int, ncol: int) -> np.ndarray:
    """Smooth bumps in [0, 1] on an (nrow, ncol) grid."""
    coarse = rng.uniform(0, 1, (nrow // 8 + 2, ncol // 8 + 2))
    rows = np.linspace(0, coarse.shape[0] - 1, nrow)
    cols = np.linspace(0, coarse.shape[1] - 1, ncol)
    tmp = np.array([np.interp(cols, np.arange(coarse.shape[1]), r) for r in coarse])
    out = np.array([np.interp(rows, np.arange(coarse.shape[0]), c) for c in tmp.T]).T
    return (out - out.min()) / max(np.ptp(out), 1e-9)


def build_world(
    field: Field,
    rng: np.random.Generator,
    *,
    cameras: Rig,
    birdseye_size: int,
    lod_distance: float | None = None,
) -> World:
    """Compile the scene for ``field`` with the robot carrying ``cameras``; ``lod_distance`` (m): draw the
    corn farther than this from the robot coarse (`CornPieces`)."""
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    _add_cameras(spec, cameras, birdseye_size)
    soil_rgb = _add_ground(spec, field, rng)
    levels = corn.DETAIL_LEVELS if lod_distance is not None else 1
    pieces = _add_corn(spec, field, rng, levels)
    _add_stalk_colliders(spec, field)
    model = spec.compile()
    # MuJoCo caches mesh assets process-wide (500 MB by default); procedural meshes are never reused.
    mujoco.mj_clearCache(mujoco.mj_getCache())
    tex = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "soil")
    adr = model.tex_adr[tex]
    model.tex_data[adr : adr + soil_rgb.size] = soil_rgb.ravel()
    plant_geom0 = (
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "stalk0") if len(field.plants) else model.ngeom
    )
    ids = [[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names] for names, _ in pieces]
    geoms = np.array(ids, np.int32).reshape(len(pieces), levels)
    boxes = np.array([box for _, box in pieces], np.float64).reshape(len(pieces), 4)
    corn_pieces = CornPieces.of(model, geoms, boxes, lod_distance)
    return World(model=model, field=field, plant_geom0=plant_geom0, corn=corn_pieces)


def _add_cameras(spec: mujoco.MjSpec, cameras: Rig, birdseye_size: int) -> None:
    """The ``cameras`` on the robot's base, each with the vertical field of view of its horizontal one
    and its image's aspect, and an offscreen buffer for them all side by side (`render.CameraRig`)."""
    base = spec.body("base")
    for cam in cameras:
        fovy = np.rad2deg(2 * np.arctan(np.tan(np.deg2rad(cam.hfov_deg) / 2) * cam.height / cam.width))
        camera = base.add_camera(name=cam.name, pos=list(cam.pos), fovy=float(fovy))
        camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        camera.alt.xyaxes = cam.xyaxes
    spec.visual.global_.offwidth = max(sum(c.width for c in cameras) + birdseye_size, 640)
    spec.visual.global_.offheight = max(*(c.height for c in cameras), birdseye_size, 480)


def _add_ground(spec: mujoco.MjSpec, field: Field, rng: np.random.Generator) -> np.ndarray:
    """A bumpy heightfield that collides and a textured plane that is drawn; returns the soil texture's
    pixels, written into the compiled model (faster than through the spec)."""
    cfg = field.config
    x0, x1 = -GROUND_MARGIN, field.far_x + 3 * cfg.row_spacing + GROUND_MARGIN
    y0, y1 = field.row_y[0] - GROUND_MARGIN, field.row_y[-1] + GROUND_MARGIN
    ncol, nrow = int((x1 - x0) / 0.1) + 1, int((y1 - y0) / 0.1) + 1
    bumps = _ground_heights(rng, nrow, ncol)
    soil_rgb = _soil_texture(rng)
    spec.add_texture(
        name="soil",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,
        width=soil_rgb.shape[1],
        height=soil_rgb.shape[0],
        rgb1=[0.4, 0.3, 0.2],
    )
    soil = spec.add_material(name="soil", texrepeat=[0.6 * (x1 - x0), 0.6 * (y1 - y0)], specular=0.05)
    soil.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "soil"
    spec.add_hfield(
        name="ground",
        size=[(x1 - x0) / 2, (y1 - y0) / 2, max(cfg.ground_roughness, 1e-4), 0.1],
        nrow=nrow,
        ncol=ncol,
        userdata=bumps.ravel().tolist(),
    )
    # The hfield's zero is at its lowest point: sink it so the mean surface is at z = 0. It only collides:
    # drawing its ~20k triangles would cost more than the whole field, so a textured plane shows the soil.
    z_offset = -max(cfg.ground_roughness, 1e-4) * float(bumps.mean())
    spec.worldbody.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname="ground",
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, z_offset],
        contype=1,
        conaffinity=1,
        friction=[0.9, 0.02, 0.001],
        group=3,
    )
    spec.worldbody.add_geom(
        name="soil",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[(x1 - x0) / 2, (y1 - y0) / 2, 1.0],
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, 0.0],
        material="soil",
        contype=0,
        conaffinity=0,
        group=2,
    )
    return soil_rgb


def _add_corn(
    spec: mujoco.MjSpec, field: Field, rng: np.random.Generator, levels: int
) -> list[tuple[list[str], tuple[float, float, float, float]]]:
    """Each row's plants (each with its own drawn traits) as mesh pieces of `PIECE_LENGTH` at the first
    ``levels`` detail levels, level 0 drawn; returns each piece's geom names by level and its plants'
    bounding box."""
    plants = field.plants
    variety = next(v for v in corn.VARIETIES if v.name == field.variety)
    material = corn.add_corn_assets(spec)
    out = []
    for r in np.unique(plants.row):
        idx = np.flatnonzero(plants.row == r)
        traits = [
            corn.sample_traits(rng, variety, float(plants.height[i]), float(plants.tint[i])) for i in idx
        ]
        meshes = corn.row_meshes(traits, plants.xy[idx], plants.yaw[idx], rng, levels)
        piece = np.floor((plants.xy[idx, 0] - plants.xy[:, 0].min()) / PIECE_LENGTH).astype(np.int64)
        for k in np.unique(piece):
            members = np.flatnonzero(piece == k)
            names = [f"corn_row{r}_piece{k}_detail{level}" for level in range(levels)]
            for level, (name, (mesh, pid)) in enumerate(zip(names, meshes, strict=True)):
                corn.add_mesh_geom(spec, name, corn.sub_mesh(mesh, pid, members), material, drawn=level == 0)
            x, y = plants.xy[idx[members], 0], plants.xy[idx[members], 1]
            out.append((names, (x.min(), x.max(), y.min(), y.max())))
    return out


def _add_stalk_colliders(spec: mujoco.MjSpec, field: Field) -> None:
    """An invisible compliant capsule per stalk (``stalk{i}``, in plant order): shorter plants bend more."""
    for i, ((x, y), h) in enumerate(zip(field.plants.xy, field.plants.height, strict=True)):
        top = min(STALK_COLLIDER_HEIGHT, 0.8 * float(h))
        timeconst = STALK_TIMECONST / max(min(float(h) / MATURE_HEIGHT, 1.0), 0.3)
        spec.worldbody.add_geom(
            name=f"stalk{i}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[x, y, 0.0, x, y, top],
            size=[0.02, 0, 0],
            contype=0,
            conaffinity=2,
            group=3,
            friction=[0.3, 0.005, 0.0001],
            solref=[timeconst, 1.0],
            solimp=STALK_SOLIMP,
            rgba=[0.3, 0.5, 0.2, 1],
        )
