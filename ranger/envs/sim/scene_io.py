"""Scene files: a triangle mesh (PLY / OBJ / GLB, read by open3d) plus a JSON description.

The JSON (``scene.json``) looks like::

    {
      "format": "ranger-scene", "version": 1,
      "mesh": "scene.ply",              # path relative to the JSON file
      "units": "meters", "up": "z",     # floor at z = 0
      "name": "seed-3",
      "materials": [{"name": ..., "pattern": "wood", "color": [r, g, b], "color2": [...],
                     "scale_m": 0.15, "specular": 0.0}, ...],          # optional
      "face_materials": [[start, end, material_index], ...],         # optional face ranges
      "rooms": [{"id": 0, "type": "bedroom", "bounds": [x0, y0, x1, y1]}, ...],  # optional
      "lights": [{"position": [x, y, z], "intensity": 1.0, "room": 0}, ...],       # optional
      "objects": [{"id": 0, "category": "bed", "room": 0,
                   "faces": [[start, end], ...]}          # face index ranges, end exclusive
                  | {"id": 1, "category": "chair", "box": [[x0, y0, z0], [x1, y1, z1]]}]
    }

Objects given by "box" take every face whose centroid lies in the box; faces claimed by no
object become one "wall" instance (structure). Every error names the file and the problem.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import open3d as o3d

from ranger.envs.sim.categories import ALL_CATEGORIES, RoomType
from ranger.envs.sim.materials import BASE_MATERIALS, Material, Pattern
from ranger.envs.sim.scene import Light, Room, Scene, SceneObject, vec3

FORMAT_NAME = "ranger-scene"
FORMAT_VERSION = 1
MESH_SUFFIXES = (".ply", ".obj", ".glb", ".gltf")


class SceneFormatError(ValueError):
    """A scene file that cannot be loaded; the message names the file and the problem."""

    def __init__(self, path: Path | str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem


def _runs(values: np.ndarray) -> list[list[int]]:
    """Run-length encode per-face values as [start, end, value] triples."""
    if len(values) == 0:
        return []
    change = np.flatnonzero(np.diff(values)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(values)]])
    return [[int(s), int(e), int(values[s])] for s, e in zip(starts, ends, strict=True)]


def save_scene(scene: Scene, directory: Path | str, mesh_name: str = "scene.ply") -> Path:
    """Write scene.json and the mesh into directory (created); returns the JSON path.

    Both files are written to temporary names first, so an interrupted export leaves no
    half-written scene behind.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    if Path(mesh_name).suffix.lower() != ".ply":
        raise ValueError("the exporter writes PLY meshes; mesh_name must end in .ply")
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(scene.vertices.astype(np.float64)),
        o3d.utility.Vector3iVector(scene.triangles.astype(np.int32)),
    )
    tmp_mesh = d / f".{mesh_name}.tmp.ply"
    if not o3d.io.write_triangle_mesh(
        tmp_mesh, mesh, write_ascii=False, compressed=False, print_progress=False
    ):
        tmp_mesh.unlink(missing_ok=True)
        raise OSError(f"{d / mesh_name}: open3d could not write the mesh")
    doc: dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "mesh": mesh_name,
        "units": "meters",
        "up": "z",
        "name": scene.name,
        "materials": [
            {
                "name": m.name,
                "pattern": m.pattern.name.lower(),
                "color": list(m.color),
                "color2": list(m.color2),
                "scale_m": m.scale_m,
                "specular": m.specular,
            }
            for m in scene.materials
        ],
        "face_materials": _runs(scene.face_material),
        "rooms": [
            {"id": r.id, "type": r.type.value, "bounds": [r.x_min, r.y_min, r.x_max, r.y_max]}
            for r in scene.rooms
        ],
        "lights": [
            {"position": list(li.position), "intensity": li.intensity, "room": li.room_id}
            for li in scene.lights
        ],
        "objects": [
            {
                "id": o.id,
                "category": o.category,
                "room": o.room_id,
                "faces": [list(fr) for fr in o.face_ranges],
            }
            for o in scene.objects
        ],
    }
    out = d / "scene.json"
    tmp_json = d / ".scene.json.tmp"
    try:
        tmp_json.write_text(json.dumps(doc, indent=1))
        # both files are complete before either replaces an existing scene
        os.replace(tmp_mesh, d / mesh_name)
        os.replace(tmp_json, out)
    finally:
        tmp_mesh.unlink(missing_ok=True)
        tmp_json.unlink(missing_ok=True)
    return out


def _get(
    doc: dict[str, Any],
    key: str,
    kind: type | tuple[type, ...],
    path: Path,
    where: str,
    default: Any = ...,
) -> Any:
    if key not in doc:
        if default is ...:
            raise SceneFormatError(path, f"{where}: missing required key {key!r}")
        return default
    val = doc[key]
    if not isinstance(val, kind) or (
        isinstance(val, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,))
    ):
        raise SceneFormatError(
            path, f"{where}.{key}: expected {_kind_name(kind)}, got {type(val).__name__}"
        )
    return val


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(k.__name__ for k in kinds)


def _vec(val: Any, n: int, path: Path, where: str) -> tuple[float, ...]:
    if (
        not isinstance(val, list)
        or len(val) != n
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in val)
    ):
        raise SceneFormatError(path, f"{where}: expected a list of {n} numbers, got {val!r}")
    arr = tuple(float(x) for x in val)
    if not all(np.isfinite(arr)):
        raise SceneFormatError(path, f"{where}: numbers must be finite, got {val!r}")
    return arr


def _face_range(val: Any, n_faces: int, path: Path, where: str) -> tuple[int, int]:
    if (
        not isinstance(val, list)
        or len(val) != 2
        or not all(isinstance(x, int) and not isinstance(x, bool) for x in val)
    ):
        raise SceneFormatError(path, f"{where}: expected [start, end] integers, got {val!r}")
    a, b = val
    if not 0 <= a < b <= n_faces:
        raise SceneFormatError(
            path, f"{where}: range [{a}, {b}] is empty or exceeds the mesh's {n_faces} faces"
        )
    return a, b


def _load_mesh(mesh_path: Path, json_path: Path) -> tuple[np.ndarray, np.ndarray]:
    if mesh_path.suffix.lower() not in MESH_SUFFIXES:
        raise SceneFormatError(
            json_path, f"mesh {mesh_path.name!r}: unsupported type (use {', '.join(MESH_SUFFIXES)})"
        )
    if not mesh_path.is_file():
        raise SceneFormatError(json_path, f"mesh file {mesh_path} does not exist")
    mesh = o3d.io.read_triangle_mesh(mesh_path, enable_post_processing=False, print_progress=False)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    t = np.asarray(mesh.triangles, dtype=np.int64)
    if len(t) == 0 or len(v) == 0:
        raise SceneFormatError(mesh_path, "mesh has no triangles (unreadable or empty file)")
    if not np.isfinite(v).all():
        raise SceneFormatError(mesh_path, "mesh has non-finite vertex coordinates")
    if t.min() < 0 or t.max() >= len(v):
        raise SceneFormatError(mesh_path, "mesh triangles index vertices that do not exist")
    return v, t.astype(np.int32)


def load_scene(path: Path | str) -> Scene:
    """Load a scene from scene.json (or a directory holding one)."""
    p = Path(path)
    if p.is_dir():
        p = p / "scene.json"
    if not p.is_file():
        raise SceneFormatError(p, "file does not exist")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise SceneFormatError(
            p, f"invalid JSON at line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    except UnicodeDecodeError:
        raise SceneFormatError(p, "not a text file") from None
    if not isinstance(doc, dict):
        raise SceneFormatError(p, f"top level must be an object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT_NAME:
        raise SceneFormatError(p, f"'format' must be {FORMAT_NAME!r}, got {doc.get('format')!r}")
    version = _get(doc, "version", int, p, "scene")
    if version != FORMAT_VERSION:
        raise SceneFormatError(
            p, f"unsupported version {version} (this reader knows {FORMAT_VERSION})"
        )
    if doc.get("units", "meters") != "meters" or doc.get("up", "z") != "z":
        raise SceneFormatError(p, "only units 'meters' and up axis 'z' are supported")
    vertices, triangles = _load_mesh(p.parent / _get(doc, "mesh", str, p, "scene"), p)
    n_faces = len(triangles)

    materials: list[Material] = list(BASE_MATERIALS[:1])
    raw_mats = _get(doc, "materials", list, p, "scene", [])
    if raw_mats:
        materials = []
        for i, m in enumerate(raw_mats):
            w = f"materials[{i}]"
            if not isinstance(m, dict):
                raise SceneFormatError(p, f"{w}: expected an object")
            pat_name = _get(m, "pattern", str, p, w, "solid")
            try:
                pattern = Pattern[pat_name.upper()]
            except KeyError:
                raise SceneFormatError(
                    p,
                    f"{w}.pattern: unknown pattern {pat_name!r}; known: {', '.join(x.name.lower() for x in Pattern)}",
                ) from None
            materials.append(
                Material(
                    _get(m, "name", str, p, w, f"material_{i}"),
                    pattern,
                    vec3(_vec(_get(m, "color", list, p, w), 3, p, f"{w}.color")),
                    vec3(_vec(_get(m, "color2", list, p, w, [0, 0, 0]), 3, p, f"{w}.color2")),
                    float(_get(m, "scale_m", (int, float), p, w, 0.2)),
                    float(_get(m, "specular", (int, float), p, w, 0.0)),
                )
            )
    face_material = np.zeros(n_faces, dtype=np.int16)
    for i, run in enumerate(_get(doc, "face_materials", list, p, "scene", [])):
        w = f"face_materials[{i}]"
        if not isinstance(run, list) or len(run) != 3:
            raise SceneFormatError(p, f"{w}: expected [start, end, material_index], got {run!r}")
        a, b = _face_range(run[:2], n_faces, p, w)
        k = run[2]
        if not isinstance(k, int) or not 0 <= k < len(materials):
            raise SceneFormatError(
                p, f"{w}: material index {k!r} out of range (have {len(materials)})"
            )
        face_material[a:b] = k

    rooms: list[Room] = []
    for i, r in enumerate(_get(doc, "rooms", list, p, "scene", [])):
        w = f"rooms[{i}]"
        if not isinstance(r, dict):
            raise SceneFormatError(p, f"{w}: expected an object")
        rid = _get(r, "id", int, p, w)
        if rid != i:
            raise SceneFormatError(p, f"{w}.id: rooms must be numbered 0..N-1 in order, got {rid}")
        type_name = _get(r, "type", str, p, w)
        try:
            rtype = RoomType(type_name)
        except ValueError:
            raise SceneFormatError(
                p,
                f"{w}.type: unknown room type {type_name!r}; known: {', '.join(t.value for t in RoomType)}",
            ) from None
        x0, y0, x1, y1 = _vec(_get(r, "bounds", list, p, w), 4, p, f"{w}.bounds")
        if not (x0 < x1 and y0 < y1):
            raise SceneFormatError(p, f"{w}.bounds: need x0 < x1 and y0 < y1")
        rooms.append(Room(rid, rtype, x0, y0, x1, y1))
    lights: list[Light] = []
    for i, li in enumerate(_get(doc, "lights", list, p, "scene", [])):
        w = f"lights[{i}]"
        if not isinstance(li, dict):
            raise SceneFormatError(p, f"{w}: expected an object")
        room = _get(li, "room", int, p, w, 0)
        if rooms and not 0 <= room < len(rooms):
            raise SceneFormatError(p, f"{w}.room: no room {room}")
        lights.append(
            Light(
                vec3(_vec(_get(li, "position", list, p, w), 3, p, f"{w}.position")),
                float(_get(li, "intensity", (int, float), p, w, 1.0)),
                room,
            )
        )

    raw_objects = _get(doc, "objects", list, p, "scene")
    face_instance = np.full(n_faces, -1, dtype=np.int32)
    specs: list[tuple[str, int, list[tuple[int, int]]]] = []
    centroids: np.ndarray | None = None
    for i, o in enumerate(raw_objects):
        w = f"objects[{i}]"
        if not isinstance(o, dict):
            raise SceneFormatError(p, f"{w}: expected an object")
        oid = _get(o, "id", int, p, w)
        if oid != i:
            raise SceneFormatError(
                p, f"{w}.id: objects must be numbered 0..N-1 in order, got {oid}"
            )
        cat = _get(o, "category", str, p, w)
        if cat not in ALL_CATEGORIES:
            raise SceneFormatError(
                p, f"{w}.category: unknown category {cat!r}; known: {', '.join(ALL_CATEGORIES)}"
            )
        room = _get(o, "room", int, p, w, -1)
        if "faces" in o and "box" in o:
            raise SceneFormatError(p, f"{w}: give either 'faces' or 'box', not both")
        if "faces" in o:
            franges = _get(o, "faces", list, p, w)
            if not franges:
                raise SceneFormatError(p, f"{w}.faces: must list at least one range")
            ranges = [
                _face_range(fr, n_faces, p, f"{w}.faces[{k}]") for k, fr in enumerate(franges)
            ]
            for a, b in ranges:
                if (face_instance[a:b] >= 0).any():
                    other = int(face_instance[a:b][face_instance[a:b] >= 0][0])
                    raise SceneFormatError(
                        p, f"{w}.faces: range [{a}, {b}] overlaps objects[{other}]"
                    )
                face_instance[a:b] = oid
        elif "box" in o:
            bx = _get(o, "box", list, p, w)
            if len(bx) != 2:
                raise SceneFormatError(p, f"{w}.box: expected [[x0, y0, z0], [x1, y1, z1]]")
            lo = np.array(_vec(bx[0], 3, p, f"{w}.box[0]"))
            hi = np.array(_vec(bx[1], 3, p, f"{w}.box[1]"))
            if centroids is None:
                centroids = vertices[triangles].mean(axis=1)
            inside = np.all((centroids >= lo) & (centroids <= hi), axis=1) & (face_instance < 0)
            if not inside.any():
                raise SceneFormatError(p, f"{w}.box: no unclaimed faces inside the box")
            face_instance[inside] = oid
            ranges = []
        else:
            raise SceneFormatError(p, f"{w}: needs 'faces' or 'box'")
        specs.append((cat, room, ranges))
    rest = face_instance < 0
    if rest.any():
        face_instance[rest] = len(specs)
        specs.append(("wall", -1, []))
    objects = []
    for oid, (cat, room, _r) in enumerate(specs):
        fids = np.flatnonzero(face_instance == oid)
        runs = [
            (a, b)
            for a, b, _ in _runs((face_instance == oid).astype(np.int64))
            if face_instance[a] == oid
        ]
        pts = vertices[triangles[fids].ravel()]
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        objects.append(SceneObject(oid, cat, room, vec3(lo), vec3(hi), tuple(runs)))
    name = _get(doc, "name", str, p, "scene", p.parent.name)
    return Scene(
        vertices,
        triangles,
        face_material,
        face_instance,
        tuple(materials),
        tuple(objects),
        tuple(rooms),
        tuple(lights),
        name,
    )
