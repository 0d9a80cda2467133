"""Scene files: export / reload, user scenes with boxes, malformed files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from ranger.camera import T_world_cam_from_agent
from ranger.envs.sim.config import CameraConfig
from ranger.envs.sim.renderer import Renderer
from ranger.envs.sim.scene_io import SceneFormatError, load_scene, save_scene
from tests.helpers import box_room_scene


def test_export_reloads_identically(small_scene, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = save_scene(small_scene, tmp_path / "s")
    back = load_scene(path)
    assert np.array_equal(back.vertices, small_scene.vertices)
    assert np.array_equal(back.triangles, small_scene.triangles)
    assert np.array_equal(back.face_material, small_scene.face_material)
    assert np.array_equal(back.face_instance, small_scene.face_instance)
    assert back.objects == small_scene.objects
    assert back.rooms == small_scene.rooms and back.lights == small_scene.lights
    assert back.materials == small_scene.materials and back.name == small_scene.name
    intr = CameraConfig(80, 60).intrinsics()
    r = small_scene.rooms[0]
    T = T_world_cam_from_agent(*r.center, 0.5, 0.0, 0.88)
    assert np.array_equal(
        Renderer(small_scene, intr).render(T).rgb, Renderer(back, intr).render(T).rgb
    )
    assert not list((tmp_path / "s").glob(".*tmp*"))  # no temporary files left behind


def _user_scene(tmp_path: Path, objects: list[dict] | None = None, **extra: object) -> Path:
    scene = box_room_scene()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(scene.vertices), o3d.utility.Vector3iVector(scene.triangles)
    )
    o3d.io.write_triangle_mesh(str(tmp_path / "room.obj"), mesh)
    doc = {
        "format": "ranger-scene",
        "version": 1,
        "mesh": "room.obj",
        "objects": objects
        if objects is not None
        else [{"id": 0, "category": "floor", "box": [[-1, -1, -0.01], [5, 4, 0.01]]}],
        **extra,
    }
    (tmp_path / "scene.json").write_text(json.dumps(doc))
    return tmp_path / "scene.json"


def test_user_scene_with_boxes_and_an_obj_mesh(tmp_path: Path) -> None:
    s = load_scene(_user_scene(tmp_path))
    assert [o.category for o in s.objects] == ["floor", "wall"]  # unclaimed faces become structure
    assert (s.face_instance == 0).sum() == 2
    out = Renderer(s, CameraConfig(40, 30).intrinsics()).render(
        T_world_cam_from_agent(2, 1.5, 0, -0.5, 0.88)
    )
    assert (out.instance_ids == 0).any()


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("mesh"), "missing required key 'mesh'"),
        (lambda d: d.update(format="other"), "'format' must be 'ranger-scene'"),
        (lambda d: d.update(version=9), "unsupported version 9"),
        (lambda d: d.update(mesh="nope.ply"), "does not exist"),
        (lambda d: d.update(mesh="room.txt"), "unsupported type"),
        (
            lambda d: d.update(objects=[{"id": 0, "category": "unicorn", "faces": [[0, 2]]}]),
            "unknown category 'unicorn'",
        ),
        (
            lambda d: d.update(objects=[{"id": 0, "category": "bed", "faces": [[0, 99]]}]),
            "exceeds the mesh's 12 faces",
        ),
        (
            lambda d: d.update(objects=[{"id": 3, "category": "bed", "faces": [[0, 2]]}]),
            "numbered 0..N-1",
        ),
        (lambda d: d.update(objects=[{"id": 0, "category": "bed"}]), "needs 'faces' or 'box'"),
        (
            lambda d: d.update(
                objects=[
                    {"id": 0, "category": "bed", "faces": [[0, 4]]},
                    {"id": 1, "category": "sofa", "faces": [[2, 6]]},
                ]
            ),
            "overlaps objects\\[0\\]",
        ),
        (
            lambda d: d.update(
                objects=[{"id": 0, "category": "bed", "box": [[10, 10, 10], [11, 11, 11]]}]
            ),
            "no unclaimed faces",
        ),
        (
            lambda d: d.update(rooms=[{"id": 0, "type": "garage", "bounds": [0, 0, 1, 1]}]),
            "unknown room type 'garage'",
        ),
        (
            lambda d: d.update(rooms=[{"id": 0, "type": "bedroom", "bounds": [0, 0, 1]}]),
            "list of 4 numbers",
        ),
        (lambda d: d.update(objects="all"), "expected list"),
    ],
)
def test_malformed_scene_files_name_file_and_problem(tmp_path: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    p = _user_scene(tmp_path)
    doc = json.loads(p.read_text())
    mutate(doc)
    p.write_text(json.dumps(doc))
    with pytest.raises(SceneFormatError, match=message) as e:
        load_scene(p)
    assert str(p) in str(e.value)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(SceneFormatError, match="does not exist"):
        load_scene(tmp_path / "missing.json")
    (tmp_path / "scene.json").write_text("{not json")
    with pytest.raises(SceneFormatError, match="invalid JSON at line 1"):
        load_scene(tmp_path)
    p = _user_scene(tmp_path / "x" if (tmp_path / "x").mkdir() is None else tmp_path)
    (p.parent / "room.obj").write_text("garbage\n")
    with pytest.raises(SceneFormatError, match="no triangles"):
        load_scene(p)
    shutil.rmtree(p.parent)


def test_write_atomic_leaves_nothing_half_written(tmp_path: Path) -> None:
    from ranger.fileio import write_atomic

    target = tmp_path / "report.json"
    write_atomic(target, "old")
    write_atomic(target, b"new")
    assert target.read_bytes() == b"new"
    # text that cannot be encoded fails after the temporary file was opened: the old file
    # stays, and no temporary file is left
    with pytest.raises(UnicodeEncodeError):
        write_atomic(target, "newer \ud800")
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]
