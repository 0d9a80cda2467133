"""Compiled shading pass: procedural textures and per-room lighting at ray hits.

Numba compiles this once per machine (cached on disk); in pure numpy the same pass is
about 3x slower at 320x240, which would miss the simulator's frame-time budget.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ranger.envs.sim.materials import Pattern

_PAINT = int(Pattern.PAINT)
_WOOD = int(Pattern.WOOD)
_TILE = int(Pattern.TILE)
_FABRIC = int(Pattern.FABRIC)
_POSTER = int(Pattern.POSTER)
_BOOKS = int(Pattern.BOOKS)
_SCREEN = int(Pattern.SCREEN)
_LEAVES = int(Pattern.LEAVES)
_PANEL = int(Pattern.PANEL)
_WINDOW = int(Pattern.WINDOW)


@nb.njit(cache=True, inline="always")
def _hash(ix: int, iy: int, seed: int) -> float:
    h = (ix * 374761393 + iy * 668265263 + seed * 2246822519) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return (h & 0xFFFFFF) / 16777216.0


@nb.njit(cache=True, inline="always")
def _noise(u: float, v: float, seed: int) -> float:
    iu, iv = math.floor(u), math.floor(v)
    fu, fv = u - iu, v - iv
    fu = fu * fu * (3.0 - 2.0 * fu)
    fv = fv * fv * (3.0 - 2.0 * fv)
    a = _hash(int(iu), int(iv), seed)
    b = _hash(int(iu) + 1, int(iv), seed)
    c = _hash(int(iu), int(iv) + 1, seed)
    d = _hash(int(iu) + 1, int(iv) + 1, seed)
    return a + (b - a) * fu + (c - a) * fv + (a - b - c + d) * fu * fv


@nb.njit(cache=True, inline="always")
def _palette(h: float) -> tuple[float, float, float]:
    # saturated poster / book colours from a hue in [0, 1)
    r = 0.5 + 0.45 * math.cos(6.2832 * (h + 0.0))
    g = 0.5 + 0.45 * math.cos(6.2832 * (h + 0.33))
    b = 0.5 + 0.45 * math.cos(6.2832 * (h + 0.67))
    return r, g, b


@nb.njit(cache=True)
def _albedo(
    pat: int, mat: np.ndarray, u: float, v: float, z: float, inst: int
) -> tuple[float, float, float, float]:
    r1, g1, b1 = mat[1], mat[2], mat[3]
    r2, g2, b2 = mat[4], mat[5], mat[6]
    sc = max(mat[7], 1e-3)
    spec = mat[8]
    if pat == _PAINT:
        if z < 0.09 and z > -0.01:
            return r2, g2, b2, 0.1
        k = (
            0.9
            + 0.12 * _noise(u * 4.0, v * 4.0, inst)
            + 0.05 * _noise(u * 17.0, v * 17.0, inst + 7)
        )
        return r1 * k, g1 * k, b1 * k, spec
    if pat == _WOOD:
        row = math.floor(v / sc)
        off = _hash(int(row), 3, inst) * 3.0
        seg = math.floor((u + off) / 1.1)
        t = _hash(int(row), int(seg), inst + 11)
        grain = 0.5 + 0.5 * math.sin((u + off) * 45.0 + 6.0 * _noise(u * 1.5, v * 14.0, inst))
        k = 0.85 + 0.25 * grain * 0.5
        fr = v / sc - row
        if fr < 0.04:
            k *= 0.55
        return (r1 + (r2 - r1) * t) * k, (g1 + (g2 - g1) * t) * k, (b1 + (b2 - b1) * t) * k, 0.15
    if pat == _TILE:
        fu, fv = u / sc - math.floor(u / sc), v / sc - math.floor(v / sc)
        if fu < 0.03 or fv < 0.03:
            return r2, g2, b2, 0.05
        k = 0.92 + 0.12 * _hash(int(math.floor(u / sc)), int(math.floor(v / sc)), inst)
        return r1 * k, g1 * k, b1 * k, 0.35
    if pat == _FABRIC:
        s = 0.5 + 0.5 * math.sin(u * 6.2832 / sc) * math.sin(v * 6.2832 / sc)
        w = 0.9 + 0.2 * _noise(u * 90.0, v * 90.0, 5)
        return (r1 + (r2 - r1) * s) * w, (g1 + (g2 - g1) * s) * w, (b1 + (b2 - b1) * s) * w, 0.0
    if pat == _POSTER:
        cu, cv = math.floor(u * 5.0), math.floor(v * 4.0)
        h = _hash(int(cu), int(cv), inst * 7 + 1)
        if h < 0.3:
            return r1, g1, b1, 0.1
        pr, pg, pb = _palette(_hash(int(cu) // 2, int(cv), inst * 13 + 5))
        ring = math.sin(u * 31.0 + inst) * math.sin(v * 23.0 - inst)
        k = 0.8 + 0.2 * ring
        return pr * k, pg * k, pb * k, 0.1
    if pat == _BOOKS:
        # spines ~3.5 cm wide with random colours and heights
        idx = math.floor(u / 0.035)
        h = _hash(int(idx), 1, inst)
        if (v - math.floor(v / sc) * sc) / sc > 0.55 + 0.45 * _hash(int(idx), 2, inst):
            return r2, g2, b2, 0.0
        pr, pg, pb = _palette(h)
        k = 0.55 + 0.35 * _hash(int(idx), 3, inst)
        if u / 0.035 - idx < 0.08:
            k *= 0.5
        return pr * k, pg * k, pb * k, 0.1
    if pat == _SCREEN:
        k = 0.6 + 0.4 * _noise(u * 3.0, v * 3.0, inst)
        return r1 + (r2 - r1) * k * 0.6, g1 + (g2 - g1) * k * 0.6, b1 + (b2 - b1) * k * 0.6, spec
    if pat == _LEAVES:
        n = _noise(u * 1.0 / sc, v * 1.0 / sc, inst) * 0.7 + 0.3 * _noise(
            u * 3.0 / sc, v * 3.0 / sc, inst + 3
        )
        t = 1.0 if n > 0.55 else 0.0
        k = 0.8 + 0.4 * n
        return (r1 + (r2 - r1) * t) * k, (g1 + (g2 - g1) * t) * k, (b1 + (b2 - b1) * t) * k, 0.05
    if pat == _PANEL:
        fu = u / sc - math.floor(u / sc)
        fz = z / sc - math.floor(z / sc)
        if fu < 0.015 or fz < 0.015:
            return r2, g2, b2, 0.1
        k = 0.93 + 0.1 * _noise(u * 8.0, v * 8.0, inst)
        return r1 * k, g1 * k, b1 * k, 0.2
    if pat == _WINDOW:
        fu = u / sc - math.floor(u / sc)
        if fu < 0.04:
            return r2, g2, b2, 0.1
        t = min(max((z - 0.9) / 1.1, 0.0), 1.0)
        return 0.55 + 0.35 * t * r1, 0.65 + 0.3 * t * g1, 0.75 + 0.25 * b1, 0.0
    k = 0.93 + 0.1 * _noise(u / sc, v / sc, inst)
    return r1 * k, g1 * k, b1 * k, spec


@nb.njit(cache=True, parallel=True, fastmath=True)
def shade(
    origin: np.ndarray,
    dirs: np.ndarray,
    t_hit: np.ndarray,
    normals: np.ndarray,
    prim: np.ndarray,
    face_material: np.ndarray,
    face_instance: np.ndarray,
    materials: np.ndarray,
    room_grid: np.ndarray,
    grid_origin: np.ndarray,
    grid_res: float,
    lights: np.ndarray,
    instance_category: np.ndarray,
    z_cam: np.ndarray,
    out: np.ndarray,
    out_depth: np.ndarray,
    out_instance: np.ndarray,
    out_category: np.ndarray,
) -> None:
    """Write sRGB uint8 colours of N rays into out (N, 3), plus z-depth, instance and category.

    lights: (R, 4) position xyz and intensity of each room's light; room_grid maps floor
    cells to a room index (-1 outside), so a light only reaches its own room.
    """
    n = t_hit.shape[0]
    gh, gw = room_grid.shape
    nf = face_material.shape[0]
    for i in nb.prange(n):
        t = t_hit[i]
        f = prim[i]
        if not math.isfinite(t) or f >= nf:
            out[i, 0] = 0
            out[i, 1] = 0
            out[i, 2] = 0
            out_depth[i] = np.inf
            out_instance[i] = -1
            out_category[i] = -1
            continue
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        px, py, pz = origin[0] + t * dx, origin[1] + t * dy, origin[2] + t * dz
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        if nx * dx + ny * dy + nz * dz > 0.0:
            nx, ny, nz = -nx, -ny, -nz
        m = face_material[f]
        inst = face_instance[f]
        out_depth[i] = t * z_cam[i]
        out_instance[i] = inst
        out_category[i] = instance_category[inst]
        ax, ay, az = abs(nx), abs(ny), abs(nz)
        if az >= ax and az >= ay:
            u, v = px, py
        elif ax >= ay:
            u, v = py, pz
        else:
            u, v = px, pz
        mat = materials[m]
        r, g, b, spec = _albedo(int(mat[0]), mat, u, v, pz, inst)
        # the room whose light reaches this point: look slightly in front of the surface
        gx = int((px + nx * 0.04 - grid_origin[0]) / grid_res)
        gy = int((py + ny * 0.04 - grid_origin[1]) / grid_res)
        light = 0.0
        sp = 0.0
        if gx >= 0 and gy >= 0 and gx < gw and gy < gh:
            room = room_grid[gy, gx]
            if room >= 0:
                lx, ly, lz = lights[room, 0] - px, lights[room, 1] - py, lights[room, 2] - pz
                dist = math.sqrt(lx * lx + ly * ly + lz * lz) + 1e-6
                lx, ly, lz = lx / dist, ly / dist, lz / dist
                ndl = max(nx * lx + ny * ly + nz * lz, 0.0)
                inten = lights[room, 3] / (1.0 + 0.12 * dist * dist)
                light = inten * ndl
                if spec > 0.0:
                    hx, hy, hz = lx - dx, ly - dy, lz - dz
                    hn = math.sqrt(hx * hx + hy * hy + hz * hz) + 1e-6
                    ndh = max((nx * hx + ny * hy + nz * hz) / hn, 0.0)
                    sp = spec * inten * ndh**24
        amb = 0.42 + 0.06 * nz - 0.04 * min(t, 8.0) / 8.0
        k = amb + 0.85 * light
        out[i, 0] = np.uint8(min(max((r * k + sp) * 255.0, 0.0), 255.0))
        out[i, 1] = np.uint8(min(max((g * k + sp) * 255.0, 0.0), 255.0))
        out[i, 2] = np.uint8(min(max((b * k + sp) * 255.0, 0.0), 255.0))


@nb.njit(cache=True, parallel=True)
def label_hits(
    t_hit: np.ndarray,
    prim: np.ndarray,
    face_instance: np.ndarray,
    instance_category: np.ndarray,
    z_cam: np.ndarray,
    out_depth: np.ndarray,
    out_instance: np.ndarray,
    out_category: np.ndarray,
) -> None:
    """shade's z-depth, instance and category of N rays, without the colours."""
    nf = face_instance.shape[0]
    for i in nb.prange(t_hit.shape[0]):
        t = t_hit[i]
        f = prim[i]
        if not math.isfinite(t) or f >= nf:
            out_depth[i] = np.inf
            out_instance[i] = -1
            out_category[i] = -1
            continue
        inst = face_instance[f]
        out_depth[i] = t * z_cam[i]
        out_instance[i] = inst
        out_category[i] = instance_category[inst]


@nb.njit(cache=True, parallel=True)
def rotate_rays(rays_cam: np.ndarray, T_world_cam: np.ndarray, out: np.ndarray) -> None:
    """Fill out (N, 6) with world-frame ray origins and directions (avoids BLAS threads that
    would spin and steal the cores from the ray caster)."""
    r = T_world_cam[:3, :3]
    ox, oy, oz = T_world_cam[0, 3], T_world_cam[1, 3], T_world_cam[2, 3]
    for i in nb.prange(rays_cam.shape[0]):
        x, y, z = rays_cam[i, 0], rays_cam[i, 1], rays_cam[i, 2]
        out[i, 0] = ox
        out[i, 1] = oy
        out[i, 2] = oz
        out[i, 3] = r[0, 0] * x + r[0, 1] * y + r[0, 2] * z
        out[i, 4] = r[1, 0] * x + r[1, 1] * y + r[1, 2] * z
        out[i, 5] = r[2, 0] * x + r[2, 1] * y + r[2, 2] * z
