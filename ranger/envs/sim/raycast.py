"""Thin typed wrapper over open3d's RaycastingScene (its stubs reject numpy arrays)."""

from __future__ import annotations

from typing import Any

import numpy as np
import open3d as o3d

#: primitive id open3d returns for rays that hit nothing
INVALID_ID = int(o3d.t.geometry.RaycastingScene.INVALID_ID)


def _tensor(a: np.ndarray) -> Any:
    return o3d.core.Tensor.from_numpy(np.ascontiguousarray(a))


def make_raycasting_scene(
    vertices: np.ndarray, triangles: np.ndarray
) -> o3d.t.geometry.RaycastingScene:
    """A BVH over one triangle mesh (vertices in meters)."""
    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(_tensor(vertices.astype(np.float32)), _tensor(triangles.astype(np.uint32)))
    return rc


def cast_rays(rc: o3d.t.geometry.RaycastingScene, rays: np.ndarray) -> dict[str, np.ndarray]:
    """Cast (N, 6) float32 rays [origin, direction]; t_hit is in units of the direction's length."""
    ans = rc.cast_rays(_tensor(rays.astype(np.float32, copy=False)))
    return {k: ans[k].numpy() for k in ("t_hit", "primitive_ids", "primitive_normals")}


def first_instance(
    rc: o3d.t.geometry.RaycastingScene, rays: np.ndarray, face_instance: np.ndarray
) -> np.ndarray:
    """Instance id of the first face each ray hits (-1 for misses)."""
    prim = cast_rays(rc, rays)["primitive_ids"]
    valid = prim != INVALID_ID
    return np.where(valid, face_instance[np.where(valid, prim, 0)], -1)
