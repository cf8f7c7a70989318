"""Static obstacles as floor footprints, and exact closest points to them.

Every collision geom welded to the world (planes excluded) is an obstacle. Its footprint is a
circle (spheres, upright cylinders, capsules and ellipsoids), a rotated rectangle (boxes with a
vertical axis, horizontal cylinders) or a stadium (horizontal capsules); anything else is
bounded by its circumscribed circle, which is conservative. Footprints are convex, so the
tangent line at the closest point is a supporting line: a constraint "stay on the far side of
it" never lets a robot into the obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

CIRCLE, BOX, STADIUM = 0, 1, 2


@dataclass(frozen=True)
class Obstacles:
    geom_ids: np.ndarray  # (k,) MuJoCo geom ids
    kind: np.ndarray  # (k,) CIRCLE | BOX | STADIUM
    center: np.ndarray  # (k, 2)
    axes: np.ndarray  # (k, 2, 2) columns: the footprint's local x and y in the world
    half: np.ndarray  # (k, 2) box half extents; stadium: (half length, 0)
    radius: np.ndarray  # (k,) circle / stadium radius (0 for boxes)

    def __len__(self) -> int:
        return len(self.geom_ids)

    def subset(self, index: np.ndarray) -> Obstacles:
        return Obstacles(self.geom_ids[index], self.kind[index], self.center[index],
                         self.axes[index], self.half[index], self.radius[index])

    def closest(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest footprint points to `point` (k, 2) and signed distances (k,), < 0 inside."""
        if len(self) == 0:
            return np.empty((0, 2)), np.empty(0)
        local = np.einsum("kji,kj->ki", self.axes, point - self.center)  # axes^T (p - c)
        clamped = np.clip(local, -self.half, self.half)
        inside = np.all(np.abs(local) < self.half, axis=1) & (self.kind == BOX)
        # inside a box: the nearest face
        room = self.half - np.abs(local)
        face = np.argmin(room, axis=1)
        rows = np.arange(len(self))
        pushed = local.copy()
        pushed[rows, face] = np.sign(local[rows, face] + 1e-15) * self.half[rows, face]
        core = np.where(inside[:, None], pushed, clamped)
        core_world = self.center + np.einsum("kij,kj->ki", self.axes, core)
        offset = point - core_world
        gap = np.linalg.norm(offset, axis=1)
        direction = offset / np.maximum(gap, 1e-12)[:, None]
        surface = core_world + direction * self.radius[:, None]
        distance = np.where(inside, -gap, gap - self.radius)
        return surface, distance

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(p,) signed distance from each point to the nearest footprint (inf without obstacles)."""
        return self.nearest(points)[1]

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p, 2) nearest footprint point to each point and (p,) its signed distance (inf without obstacles)."""
        points = np.atleast_2d(points)
        nearest, distance = np.full((len(points), 2), np.nan), np.full(len(points), np.inf)
        if len(self) == 0:
            return nearest, distance
        chunk = max(1, 2**20 // len(self))  # points per batch: about a million point-footprint pairs
        for start in range(0, len(points), chunk):
            surface, gaps = self.closest_many(points[start:start + chunk])
            which = np.argmin(gaps, axis=1)
            rows = np.arange(len(which))
            nearest[start:start + chunk], distance[start:start + chunk] = surface[rows, which], gaps[rows, which]
        return nearest, distance

    def closest_many(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`closest` for many points at once: (p, k, 2) footprint points and (p, k) signed distances."""
        local = np.einsum("kji,pkj->pki", self.axes, points[:, None, :] - self.center[None])
        clamped = np.clip(local, -self.half, self.half)
        # inside a box: its nearest face, at minus the depth
        room = self.half - np.abs(local)
        inside = (self.kind == BOX)[None] & np.all(room > 0, axis=2)
        face = np.argmin(room, axis=2)
        pushed = np.where(np.arange(2)[None, None, :] == face[..., None],
                          np.sign(local + 1e-15) * self.half[None], local)
        core = np.where(inside[..., None], pushed, clamped)
        core_world = self.center[None] + np.einsum("kij,pkj->pki", self.axes, core)
        offset = points[:, None, :] - core_world
        gap = np.linalg.norm(offset, axis=2)
        direction = offset / np.maximum(gap, 1e-12)[..., None]
        surface = core_world + direction * self.radius[None, :, None]
        return surface, np.where(inside, -gap, gap - self.radius[None])

    def ray_distances(self, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """(r, k) distance along each unit ray from `origin` to each footprint; inf where it misses.

        Footprints are convex: a box is a slab intersection in its own frame, a stadium the
        nearest of its core rectangle and its two end circles.
        """
        hits = np.full((len(directions), len(self)), np.inf)
        for kind, fn in ((CIRCLE, _ray_circles), (BOX, _ray_boxes), (STADIUM, _ray_stadiums)):
            sel = np.flatnonzero(self.kind == kind)
            if len(sel):
                hits[:, sel] = fn(self.subset(sel), origin, directions)
        return hits


def ray_circles(origin: np.ndarray, directions: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(r, k) distance along unit rays from `origin` to circles; inf where a ray misses (or starts inside)."""
    offset = centers - origin  # (k, 2)
    along = directions @ offset.T  # (r, k)
    square = along**2 - (np.sum(offset**2, axis=1) - radii**2)[None, :]
    t = along - np.sqrt(np.maximum(square, 0.0))
    return np.where((square >= 0) & (t >= 0), t, np.inf)


def _ray_circles(obs: Obstacles, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
    return ray_circles(origin, directions, obs.center, obs.radius)


def _ray_boxes(obs: Obstacles, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
    local_origin = np.einsum("kji,kj->ki", obs.axes, origin - obs.center)  # (k, 2)
    local_dir = np.einsum("kji,rj->rki", obs.axes, directions)  # (r, k, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / local_dir
        t1 = (-obs.half - local_origin) * inv
        t2 = (obs.half - local_origin) * inv
    near = np.nanmax(np.minimum(t1, t2), axis=2)
    far = np.nanmin(np.maximum(t1, t2), axis=2)
    return np.where((near <= far) & (near >= 0), near, np.inf)


def _ray_stadiums(obs: Obstacles, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
    core = Obstacles(obs.geom_ids, np.full(len(obs), BOX), obs.center, obs.axes,
                     np.column_stack([obs.half[:, 0], obs.radius]), np.zeros(len(obs)))
    ends = obs.axes[:, :, 0] * obs.half[:, :1]
    nearest: np.ndarray = np.minimum.reduce([_ray_boxes(core, origin, directions),
                                             ray_circles(origin, directions, obs.center + ends, obs.radius),
                                             ray_circles(origin, directions, obs.center - ends, obs.radius)])
    return nearest


def empty() -> Obstacles:
    return Obstacles(np.empty(0, int), np.empty(0, int), np.empty((0, 2)), np.empty((0, 2, 2)),
                     np.empty((0, 2)), np.empty(0))


def static_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the collision geoms welded to the world, planes excluded."""
    body = model.geom_bodyid
    welded = (model.body_weldid[body] == 0) & (model.body_mocapid[body] < 0)
    colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return np.flatnonzero(welded & colliding & (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE))


def from_model(model: mujoco.MjModel, data: mujoco.MjData) -> Obstacles:
    """Footprints of every static obstacle (data must hold kinematics, e.g. after mj_forward)."""
    ids = static_geoms(model)
    rows = [_footprint(model, data, g) for g in ids]
    if not rows:
        return empty()
    kind, center, axes, half, radius = (np.array(x) for x in zip(*rows, strict=True))
    return Obstacles(ids, kind, center, axes, half, radius)


def of_model(model: mujoco.MjModel) -> Obstacles:
    """Footprints of every static obstacle of a model at its initial pose (kinematics computed here)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return from_model(model, data)


def _footprint(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, float]:
    G = mujoco.mjtGeom
    kind, size = mujoco.mjtGeom(int(m.geom_type[g])), m.geom_size[g]
    rot = d.geom_xmat[g].reshape(3, 3)
    center = d.geom_xpos[g][:2].copy()
    z_axis = rot[:, 2]
    upright = abs(z_axis[2]) > 0.999
    lying = abs(z_axis[2]) < 1e-3
    eye = np.eye(2)
    if kind == G.mjGEOM_SPHERE:
        return CIRCLE, center, eye, np.zeros(2), size[0]
    if kind in (G.mjGEOM_CYLINDER, G.mjGEOM_CAPSULE, G.mjGEOM_ELLIPSOID) and upright:
        r = max(size[0], size[1]) if kind == G.mjGEOM_ELLIPSOID else size[0]
        return CIRCLE, center, eye, np.zeros(2), r
    if kind == G.mjGEOM_BOX and upright:
        return BOX, center, rot[:2, :2] / np.linalg.norm(rot[:2, 0]), size[:2].copy(), 0.0
    if kind in (G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER) and lying:
        along = z_axis[:2] / np.linalg.norm(z_axis[:2])
        axes = np.column_stack([along, [-along[1], along[0]]])
        if kind == G.mjGEOM_CAPSULE:
            return STADIUM, center, axes, np.array([size[1], 0.0]), size[0]
        return BOX, center, axes, np.array([size[1], size[0]]), 0.0
    return CIRCLE, center, eye, np.zeros(2), m.geom_rbound[g]  # conservative bound
