"""CPU ray-cast renderer (open3d RaycastingScene + the compiled shading pass).

One cast gives the RGB image and, from the same hits, depth, instance and category ids;
render_labels skips the shading where only the ground truth is wanted (a tour video's frames
come from the file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from ranger.camera import CameraIntrinsics
from ranger.envs.sim.categories import category_id
from ranger.envs.sim.materials import material_table
from ranger.envs.sim.raycast import cast_rays, make_raycasting_scene
from ranger.envs.sim.scene import Scene
from ranger.envs.sim.shading import label_hits, rotate_rays, shade

ROOM_GRID_RES_M = 0.1


@dataclass(frozen=True, eq=False)
class LabelOutput:
    """Ground-truth images of one view. depth_m is z-depth along the optical axis (inf where
    nothing is hit); instance_ids / category_ids are -1 where nothing is hit."""

    depth_m: np.ndarray
    instance_ids: np.ndarray
    category_ids: np.ndarray


@dataclass(frozen=True, eq=False)
class RenderOutput(LabelOutput):
    """The ground truth of a view and its (H, W, 3) uint8 RGB image."""

    rgb: np.ndarray


def room_grid(scene: Scene, res_m: float = ROOM_GRID_RES_M) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) int32 room index per floor cell (-1 outside rooms) and its (x, y) origin."""
    lo, hi = scene.bounds
    origin = np.array([lo[0] - 0.5, lo[1] - 0.5])
    w = int(np.ceil((hi[0] - lo[0] + 1.0) / res_m))
    h = int(np.ceil((hi[1] - lo[1] + 1.0) / res_m))
    grid = np.full((h, w), -1, dtype=np.int32)
    xs = origin[0] + (np.arange(w) + 0.5) * res_m
    ys = origin[1] + (np.arange(h) + 0.5) * res_m
    for r in scene.rooms:
        cols = (xs >= r.x_min - 0.05) & (xs <= r.x_max + 0.05)
        rows = (ys >= r.y_min - 0.05) & (ys <= r.y_max + 0.05)
        grid[np.ix_(rows, cols)] = r.id
    if not scene.rooms:
        grid[:] = 0
    return grid, origin


class Renderer:
    """Renders a scene from camera poses T_world_cam (4x4, OpenCV camera axes)."""

    def __init__(self, scene: Scene, intrinsics: CameraIntrinsics) -> None:
        self.scene = scene
        self.intrinsics = intrinsics
        self._rc = make_raycasting_scene(scene.vertices, scene.triangles)
        self._rays_cam = intrinsics.pixel_rays().astype(np.float32)
        self._z_cam = self._rays_cam[:, 2].copy()
        self._materials = material_table(scene.materials)
        self._face_material = scene.face_material.astype(np.int32)
        self._face_instance = scene.face_instance.astype(np.int32)
        self._instance_category = np.array(
            [category_id(o.category) for o in scene.objects], dtype=np.int32
        )
        self._room_grid, self._grid_origin = room_grid(scene)
        lights = np.zeros((max(len(scene.rooms), 1), 4), dtype=np.float32)
        if scene.rooms:
            for light in scene.lights:
                lights[light.room_id] = (*light.position, light.intensity)
            for r in scene.rooms:  # a room without a light gets a default one
                if not lights[r.id].any():
                    lights[r.id] = (*r.center, 2.4, 1.0)
        else:
            lo, hi = scene.bounds
            lights[0] = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] - 0.2, 1.0)
        self._lights = lights
        self._rays = np.empty((len(self._rays_cam), 6), dtype=np.float32)
        self._strided: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {
            1: (self._rays_cam, self._z_cam, self._rays)
        }

    @property
    def raycasting_scene(self) -> o3d.t.geometry.RaycastingScene:
        return self._rc

    def cast(self, T_world_cam: np.ndarray) -> dict[str, np.ndarray]:
        """Raw hits for every pixel: t_hit (meters along unit rays), primitive ids, normals."""
        return self._cast(T_world_cam, self._rays_cam, self._rays)

    def _cast(
        self, T_world_cam: np.ndarray, rays_cam: np.ndarray, out: np.ndarray
    ) -> dict[str, np.ndarray]:
        rotate_rays(rays_cam, np.ascontiguousarray(T_world_cam, dtype=np.float32), out)
        hits = cast_rays(self._rc, out)
        hits["dirs"] = out[:, 3:]
        return hits

    def _strided_rays(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera rays, their z and a world-ray buffer of every stride-th pixel (each way;
        made on first use)."""
        if stride not in self._strided:
            h, w = self.intrinsics.height, self.intrinsics.width
            rays = self._rays_cam.reshape(h, w, 3)[::stride, ::stride].reshape(-1, 3).copy()
            self._strided[stride] = (
                rays,
                rays[:, 2].copy(),
                np.empty((len(rays), 6), dtype=np.float32),
            )
        return self._strided[stride]

    def render(self, T_world_cam: np.ndarray) -> RenderOutput:
        """RGB plus privileged depth / instance / category images of one view."""
        hits = self.cast(T_world_cam)
        h, w = self.intrinsics.height, self.intrinsics.width
        n = h * w
        rgb = np.empty((n, 3), dtype=np.uint8)
        depth = np.empty(n, dtype=np.float32)
        inst = np.empty(n, dtype=np.int32)
        cat = np.empty(n, dtype=np.int32)
        shade(
            T_world_cam[:3, 3].astype(np.float32),
            hits["dirs"],
            hits["t_hit"],
            hits["primitive_normals"],
            hits["primitive_ids"],
            self._face_material,
            self._face_instance,
            self._materials,
            self._room_grid,
            self._grid_origin,
            ROOM_GRID_RES_M,
            self._lights,
            self._instance_category,
            self._z_cam,
            rgb,
            depth,
            inst,
            cat,
        )
        return RenderOutput(
            depth_m=depth.reshape(h, w),
            instance_ids=inst.reshape(h, w),
            category_ids=cat.reshape(h, w),
            rgb=rgb.reshape(h, w, 3),
        )

    def render_labels(self, T_world_cam: np.ndarray, stride: int = 1) -> LabelOutput:
        """Depth, instance and category ids of one view, as render gives them, without
        shading the colours (a third of a render's time). stride > 1 casts only every
        stride-th pixel's ray each way and repeats its labels over the stride x stride block
        it starts (stride^2 times fewer rays; the pixels at multiples of stride are exact)."""
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        h, w = self.intrinsics.height, self.intrinsics.width
        rays_cam, z_cam, buf = self._strided_rays(stride)
        hh, ww = -(-h // stride), -(-w // stride)
        hits = self._cast(T_world_cam, rays_cam, buf)
        n = hh * ww
        depth = np.empty(n, dtype=np.float32)
        inst = np.empty(n, dtype=np.int32)
        cat = np.empty(n, dtype=np.int32)
        label_hits(
            hits["t_hit"],
            hits["primitive_ids"],
            self._face_instance,
            self._instance_category,
            z_cam,
            depth,
            inst,
            cat,
        )

        def full(a: np.ndarray) -> np.ndarray:
            a = a.reshape(hh, ww)
            if stride == 1:
                return a
            return np.repeat(np.repeat(a, stride, axis=0), stride, axis=1)[:h, :w]

        return LabelOutput(full(depth), full(inst), full(cat))
