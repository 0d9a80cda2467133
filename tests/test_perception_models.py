"""Real perception code paths with tiny random models built in the test session: loading
(folders, offline hub ids, missing weights), GroundingDINO / OWLv2 boxes and their pixel
frames, SAM masks, the depth-cluster segmenter, CLIP embeddings, and detection ->
segmentation -> embedding -> object map on a simulator frame. No network."""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ranger.envs.base import Frame
from ranger.envs.sim.config import CameraConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.views import look_at_object
from ranger.geometry.base import PointMap
from ranger.geometry.privileged import PrivilegedGeometry
from ranger.mapping.object_map import ObjectMap, ObjectMapConfig, ObjectObservation
from ranger.perception.base import Detection
from ranger.perception.depth_segmenter import DepthClusterSegmenter
from ranger.perception.models.boxes import cxcywh_to_xyxy, select_detections
from ranger.perception.models.clip import crop_box
from ranger.perception.models.config import (
    DetectorConfig,
    DetectorKind,
    EmbedderConfig,
    ModelPerceptionConfig,
    SegmenterConfig,
    SegmenterKind,
)
from ranger.perception.models.grounding_dino import build_prompt, token_query_matrix
from ranger.perception.models.loading import (
    FETCH_COMMAND,
    DeviceChoice,
    ModelNotAvailableError,
    RuntimeConfig,
)
from ranger.perception.models.random_init import bert_tokenizer
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_sim_navigator, get_preset

CPU = RuntimeConfig(device=DeviceChoice.CPU, offline=True)
QUERIES = ["bed", "chair", "somewhere to sit"]


def _config(models: dict[str, Path], **kw: object) -> ModelPerceptionConfig:
    base = ModelPerceptionConfig(
        detector=DetectorConfig(model=str(models["grounding_dino"]), box_threshold=0.0),
        segmenter=SegmenterConfig(model=str(models["sam"])),
        embedder=EmbedderConfig(model=str(models["clip"])),
        runtime=CPU,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def sim_view(small_scene) -> tuple[Frame, PointMap, np.ndarray, SimEnv]:  # type: ignore[no-untyped-def]
    world = SimWorld(small_scene, SimConfig(camera=CameraConfig(320, 240)))
    env = SimEnv(world, seed=0)
    start = look_at_object(world, world.scene.objects_of("bed")[0])
    assert start is not None
    frame = env.reset(start)
    assert env.intrinsics is not None
    geo = PrivilegedGeometry(env.privileged, env.intrinsics).track(frame, None)
    assert geo.point_map is not None
    return frame, geo.point_map, geo.T_world_cam, env


def test_missing_models_fail_with_one_clear_message(tmp_path: Path, tiny_models) -> None:  # type: ignore[no-untyped-def]
    missing = tmp_path / "no-such-model"
    cfg = _config(tiny_models, embedder=EmbedderConfig(model=str(missing)))
    with pytest.raises(ModelNotAvailableError) as e:
        cfg.setup()
    msg = str(e.value)
    assert str(missing) in msg and "config.json" in msg and FETCH_COMMAND in msg
    # offline, a hub id that is not in the cache names the id, the cache and the command
    offline = RuntimeConfig(device=DeviceChoice.CPU, offline=True, cache_dir=str(tmp_path / "hub"))
    cfg = _config(
        tiny_models,
        detector=DetectorConfig(model="IDEA-Research/grounding-dino-tiny"),
        runtime=offline,
    )
    with pytest.raises(
        ModelNotAvailableError,
        match=r"'IDEA-Research/grounding-dino-tiny' is not in .*hub.*offline",
    ) as e:
        cfg.setup()
    assert FETCH_COMMAND in str(e.value)


def test_cuda_asked_for_without_a_gpu() -> None:
    if torch.cuda.is_available():
        assert RuntimeConfig(device=DeviceChoice.AUTO).torch_device().type == "cuda"
        return
    assert RuntimeConfig().torch_device().type == "cpu"  # auto falls back to the CPU
    with pytest.raises(ModelNotAvailableError, match="no CUDA GPU"):
        RuntimeConfig(device=DeviceChoice.CUDA).torch_device()
    # half precision is not used for CPU convolutions
    assert RuntimeConfig(dtype="float16").torch_dtype() == torch.float32  # type: ignore[arg-type]


def test_prompt_tokens_belong_to_their_query() -> None:
    prompt, spans = build_prompt(["Chair", "somewhere  to sit", "tv monitor"])
    assert prompt == "chair. somewhere to sit. tv monitor."
    assert [prompt[a:b] for a, b in spans] == ["chair", "somewhere to sit", "tv monitor"]
    tok = bert_tokenizer()(prompt, return_offsets_mapping=True)
    m = token_query_matrix(tok["offset_mapping"], spans, 32)
    words = tok.tokens()
    assert m.sum(axis=1).tolist() == [1, 3, 2]
    assert [words[i] for i in np.flatnonzero(m[1])] == ["somewhere", "to", "sit"]
    assert m[:, 0].sum() == 0  # [CLS] belongs to no query


def test_box_selection_threshold_nms_and_cap() -> None:
    boxes = np.array([[10, 10, 50, 50], [12, 11, 52, 49], [100, 100, 140, 150], [0, 0, 5, 5.0]])
    scores = np.array([[0.9, 0.1], [0.8, 0.2], [0.1, 0.7], [0.2, 0.1]])
    dets = select_detections(boxes, scores, ["a", "b"], 120, 120, 0.3, 0.5, 10)
    # the overlapping pair keeps its best; the low one goes; the box is clipped to the image
    assert [(d.label, round(d.score, 2)) for d in dets] == [("a", 0.9), ("b", 0.7)]
    assert dets[1].box_xyxy == (100.0, 100.0, 120.0, 120.0)
    assert len(select_detections(boxes, scores, ["a", "b"], 200, 200, 0.0, 0.5, 1)) == 1


class _FakeDetectorOutput(torch.nn.Module):
    """Stands in for a detection model: fixed normalised boxes and logits."""

    def __init__(self, config: object, logits: torch.Tensor, boxes: torch.Tensor) -> None:
        super().__init__()
        self.config = config
        self._out = SimpleNamespace(logits=logits, pred_boxes=boxes)

    def forward(self, **_: object) -> SimpleNamespace:
        return self._out


def test_boxes_land_on_the_right_pixels(tiny_models) -> None:  # type: ignore[no-untyped-def]
    """A normalised (cx, cy, w, h) box maps to frame pixels: GroundingDINO's are fractions of
    the image, OWLv2's of the padded square."""
    frame = Frame(np.zeros((480, 640, 3), np.uint8), 0.0, 0)
    box = torch.tensor([[[0.5, 0.25, 0.2, 0.1]]])
    gd = _config(tiny_models).setup().detector
    real = gd._model.config  # type: ignore[attr-defined]
    logits = torch.full((1, 1, real.max_text_len), -20.0)
    logits[0, 0, 1] = 5.0  # the first token of the prompt: "bed"
    gd._model = _FakeDetectorOutput(real, logits, box)  # type: ignore[attr-defined]
    (d,) = gd.detect(frame, QUERIES)
    assert d.label == "bed" and d.box_xyxy == pytest.approx((256.0, 96.0, 384.0, 144.0))
    owl = (
        _config(
            tiny_models, detector=DetectorConfig(DetectorKind.OWLV2, str(tiny_models["owlv2"]), 0.0)
        )
        .setup()
        .detector
    )
    real = owl._model.config  # type: ignore[attr-defined]
    logits = torch.tensor([[[-9.0, 4.0, -9.0]]])
    owl._model = _FakeDetectorOutput(real, logits, box)  # type: ignore[attr-defined]
    (d,) = owl.detect(frame, QUERIES)
    assert d.label == "chair" and d.box_xyxy == pytest.approx((256.0, 128.0, 384.0, 192.0))
    assert cxcywh_to_xyxy(np.array([0.5, 0.5, 1.0, 1.0]), 640, 480).tolist() == [[0, 0, 640, 480]]


@pytest.mark.parametrize("kind", [DetectorKind.GROUNDING_DINO, DetectorKind.OWLV2])
def test_detectors_on_a_sim_frame(tiny_models, sim_view, kind: DetectorKind) -> None:  # type: ignore[no-untyped-def]
    frame = sim_view[0]
    folder = tiny_models["grounding_dino" if kind == DetectorKind.GROUNDING_DINO else "owlv2"]
    cfg = _config(tiny_models, detector=DetectorConfig(kind, str(folder), 0.0, max_detections=7))
    det = cfg.setup().detector
    dets = det.detect(frame, QUERIES)
    assert 1 <= len(dets) <= 7
    for d in dets:
        x0, y0, x1, y1 = d.box_xyxy
        assert 0 <= x0 < x1 <= frame.width and 0 <= y0 < y1 <= frame.height
        assert d.label in QUERIES and 0.0 <= d.score <= 1.0
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)
    # batched over several frames gives the same as one at a time
    many = det.detect_many([frame, frame], QUERIES)  # type: ignore[attr-defined]
    assert np.allclose([d.box_xyxy for d in many[1]], [d.box_xyxy for d in dets], atol=1e-3)
    assert det.detect(frame, []) == []


def test_sam_masks_stay_in_their_boxes(tiny_models, sim_view) -> None:  # type: ignore[no-untyped-def]
    frame = sim_view[0]
    seg = _config(tiny_models).setup().segmenter
    boxes = [
        Detection((40.5, 30.2, 150.0, 200.0), "bed", 0.9),
        Detection((0, 0, 320, 240), "chair", 0.3),
    ]
    masks = seg.segment(frame, boxes)
    assert len(masks) == 2
    for m in masks:
        assert m.shape == (frame.height, frame.width) and m.dtype == bool
    outside = masks[0].copy()
    outside[30:200, 40:150] = False
    assert not outside.any()
    assert seg.segment(frame, []) == []


def test_depth_cluster_keeps_the_near_layer() -> None:
    """A box over a near object (1.5 m) in front of a wall (4 m): only the object is kept."""
    h, w, s = 30, 40, 4
    pts = np.zeros((h, w, 3), np.float32)
    pts[..., 2] = 4.0
    pts[10:20, 12:24, 2] = 1.5
    pm = PointMap(pts, np.full((h, w), 5.0, np.float32), s)
    frame = Frame(np.zeros((h * s, w * s, 3), np.uint8), 0.0, 0)
    seg = DepthClusterSegmenter(0.3)
    (m,) = seg.segment(frame, [Detection((40.0, 32.0, 104.0, 88.0), "chair", 0.8)], pm)
    ys, xs = np.nonzero(m)
    assert m.sum() > 0 and ys.min() >= 40 and ys.max() < 80 and xs.min() >= 48 and xs.max() < 96
    # regression: a keyframe kept at half size gave boxes in its own pixels, which picked
    # the depth of the wrong cells; the mask must be the same layer at half size
    half = Frame(np.zeros((h * s // 2, w * s // 2, 3), np.uint8), 0.0, 0)
    (mh,) = seg.segment(half, [Detection((20.0, 16.0, 52.0, 44.0), "chair", 0.8)], pm)
    assert mh.shape == (60, 80)
    assert np.array_equal(mh, m[::2, ::2])
    (box_only,) = seg.segment(frame, [Detection((40.0, 32.0, 104.0, 88.0), "chair", 0.8)])
    assert box_only.sum() == 64 * 56  # no depth: the box itself
    with pytest.raises(ValueError, match="depth_tolerance_m"):
        DepthClusterSegmenter(0.0)


def test_clip_embeddings(tiny_models, sim_view) -> None:  # type: ignore[no-untyped-def]
    frame = sim_view[0]
    emb = _config(tiny_models).setup().embedder
    assert emb.dim == 16
    t = emb.embed_texts(["bed", "chair", "bed"])
    assert t.shape == (3, 16) and np.allclose(np.linalg.norm(t, axis=1), 1, atol=1e-5)
    assert np.allclose(t[0], t[2]) and not np.allclose(t[0], t[1])
    v = emb.embed_frame(frame)
    assert v.shape == (16,) and abs(np.linalg.norm(v) - 1) < 1e-5
    # strips are crops of the view: one strip is the whole view, three differ from it
    assert np.allclose(emb.embed_strips(frame, 1)[0], v, atol=1e-5)
    st = emb.embed_strips(frame, 3)
    assert st.shape == (3, 16) and np.allclose(np.linalg.norm(st, axis=1), 1, atol=1e-5)
    assert not np.allclose(st[0], st[2], atol=1e-3)
    m = np.zeros((frame.height, frame.width), bool)
    m[50:90, 100:180] = True
    r = emb.embed_regions(frame, [m, np.zeros_like(m)])
    assert r.shape == (2, 16) and abs(np.linalg.norm(r[0]) - 1) < 1e-5 and not r[1].any()
    # the crop is the mask's box padded by 15% a side, clipped to the image
    assert crop_box(m, 0.15, 8) == (88, 44, 192, 96)
    edge = np.zeros((100, 100), bool)
    edge[0:2, 98:100] = True
    assert crop_box(edge, 0.15, 8) == (95, 0, 100, 5)
    assert crop_box(np.zeros((4, 4), bool), 0.15, 8) is None


@pytest.mark.parametrize("segmenter", [SegmenterKind.SAM, SegmenterKind.DEPTH_CLUSTER])
def test_models_feed_the_object_map(tiny_models, sim_view, segmenter: SegmenterKind) -> None:  # type: ignore[no-untyped-def]
    """detect -> masks -> region embeddings -> fused objects whose points project back into
    the boxes they came from (pixel frame, stride and camera pose agree)."""
    frame, pm, T_world_cam, env = sim_view
    cfg = _config(
        tiny_models, segmenter=SegmenterConfig(kind=segmenter, model=str(tiny_models["sam"]))
    )
    p = cfg.setup()
    dets = p.detector.detect(frame, QUERIES)
    masks = p.segmenter.segment(frame, dets, pm)
    feats = p.embedder.embed_regions(frame, masks)
    s = pm.stride
    h, w = pm.confidence.shape
    obs = []
    for d, m, f in zip(dets, masks, feats, strict=True):
        ms = m[s // 2 :: s, s // 2 :: s][:h, :w] & (pm.confidence >= 1.9)
        if ms.sum() >= 3:
            obs.append(
                (d, ObjectObservation(d.label, d.score, pm.world_points(T_world_cam, ms), f))
            )
    assert obs, "no detection had confident points"
    intr = env.intrinsics
    T_cam_world = np.linalg.inv(T_world_cam)
    for d, o in obs:
        pc = o.points_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        u = intr.fx * pc[:, 0] / pc[:, 2] + intr.cx
        v = intr.fy * pc[:, 1] / pc[:, 2] + intr.cy
        x0, y0, x1, y1 = d.box_xyxy
        assert (
            (u >= x0 - s).all()
            and (u <= x1 + s).all()
            and (v >= y0 - s).all()
            and (v <= y1 + s).all()
        )
    om = ObjectMap(ObjectMapConfig())
    ids = om.update([o for _, o in obs], step=0)
    assert len(ids) == len(obs) and len(om) >= 1
    for o in om:
        assert o.feature.shape == (16,) and o.label in QUERIES


def test_a_new_goal_is_looked_for_in_the_memory_once(small_scene, tiny_preset) -> None:  # type: ignore[no-untyped-def]
    """The paper preset keeps keyframe images: a goal the detector was never prompted with
    is detected in them (batched) before moving, and only once."""
    world = SimWorld(small_scene, SimConfig(camera=CameraConfig(320, 240)))
    env = SimEnv(world, seed=0)
    env.reset()
    nav = build_sim_navigator(tiny_preset(get_preset("paper")), env, MiniLMTextEncoder())
    calls: list[int] = []  # frames per call that asked for one query only (memory look-ups)
    many = nav.detector.detect_many  # type: ignore[attr-defined]

    def counting(frames, queries):  # type: ignore[no-untyped-def]
        if len(queries) == 1:
            calls.append(len(frames))
        return many(frames, queries)

    nav.detector.detect_many = counting  # type: ignore[attr-defined]
    nav.find("bed", max_steps=8)
    kfs = list(nav.memory)
    assert kfs and all(kf.image is not None and kf.image.shape[1] <= 320 for kf in kfs)
    assert all("bed" in kf.prompted and "fire extinguisher" not in kf.prompted for kf in kfs)
    before = len(nav.objects)
    calls.clear()
    assert nav.detect_in_memory("fire extinguisher") == len(kfs)
    assert sum(calls) == len(kfs) and max(calls) <= 8  # batched, 8 keyframes a call
    assert all("fire extinguisher" in kf.prompted for kf in nav.memory)
    assert len(nav.objects) >= before
    n = len(calls)
    assert nav.detect_in_memory("fire extinguisher") == 0 and len(calls) == n
    # a second find with that goal does not detect the old keyframes again
    nav.find("fire extinguisher", max_steps=1)
    assert len(calls) == n
    # a cancelled call stops the look-up before it starts
    stop = threading.Event()
    stop.set()
    assert nav.detect_in_memory("lamp", stop) == 0
