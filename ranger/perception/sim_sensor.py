"""The simulator's semantic sensor behind the perception protocols (a PRIVILEGED stand-in).

It stands in for GroundingDINO + MobileSAM + CLIP, which cannot run here without weights.

Detector noise model (seeded, per visible instance of a grounded category):
- *misses*: p_detect = max_p * (1 - exp(-area / area_scale_frac)) * exp(-max(0, d - far_m) / 2)
  * (truncation_factor if the object touches the image border), where area is the visible
  pixel fraction and d the median depth (meters); below min_area_frac nothing is detected.
  The "quality" q = p_detect / max_p drives the rest.
- *confusions*: with probability confusion_rate * (1.5 - q) the label is swapped for a
  plausible other category (chair/sofa, tv_monitor/picture, toilet/sink, bed/sofa, ...).
- *scores* correlate with correctness: correct 0.55 + 0.4 q + N(0, 0.08), confused
  0.25 + 0.3 q + N(0, 0.08), false positives U(0.15, 0.5); all clipped to [0.05, 0.99].
- *false positives*: with probability false_positive_rate per call, a box of a random queried
  category over a random part of the view.
- *box jitter*: each coordinate moves by N(0, box_jitter_frac * box size).

Floor masks (SimFloorSegmenter, for the floor scan of RGB-only presets): the floor's pixels
from the instance image, each column shifted up or down by a smooth random offset
(N(0, boundary_sigma_px) at 480 rows, correlated over about boundary_corr_frac of the
width; a segmenter's boundary error: down puts an obstacle's foot nearer, up farther), and
with probability dropout_prob per frame a band of dropout_width_frac of the columns loses
its floor (a glare or dark patch the segmenter misses).

Embeddings: texts through MiniLM (text_encoder.py). The embedding of an image region is
the area-weighted mean of the MiniLM embeddings of the category names visible in it
(from the instance image), renormalised; for whole views, walls, floor and ceiling count as
the kind of room they belong to (see SimEmbedder). This keeps CLIP's key property for the method -
images and texts in one space, views of a bathroom close to "toilet" - without weights.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ranger.envs.base import Frame
from ranger.envs.sim.categories import ALL_CATEGORIES, STRUCTURE_CATEGORIES, RoomType
from ranger.envs.sim.env import SimView
from ranger.geometry.base import PointMap
from ranger.perception.base import Detection, Perception, normalize, strip_edges
from ranger.perception.text_encoder import MiniLMTextEncoder

#: plausible confusions of the semantic sensor: true category -> {reported: weight}
CONFUSIONS: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {
        "chair": {"sofa": 0.6, "table": 0.4},
        "sofa": {"chair": 0.6, "bed": 0.4},
        "bed": {"sofa": 1.0},
        "tv_monitor": {"picture": 0.7, "window": 0.3},
        "picture": {"tv_monitor": 0.8, "window": 0.2},
        "toilet": {"sink": 0.7, "chair": 0.3},
        "sink": {"toilet": 0.7, "bathtub": 0.3},
        "bathtub": {"sink": 1.0},
        "plant": {"lamp": 1.0},
        "table": {"desk": 0.6, "coffee_table": 0.4},
        "desk": {"table": 1.0},
        "coffee_table": {"table": 1.0},
        "cabinet": {"nightstand": 0.5, "shelf": 0.5},
        "nightstand": {"cabinet": 1.0},
        "shelf": {"cabinet": 1.0},
        "counter": {"cabinet": 1.0},
        "fridge": {"cabinet": 1.0},
        "lamp": {"plant": 1.0},
        "door": {"cabinet": 1.0},
        "window": {"picture": 1.0},
    }
)


def category_text(category: str) -> str:
    """Natural text of a category name ("tv_monitor" -> "tv monitor")."""
    return category.replace("_", " ")


@dataclass(frozen=True)
class SimDetectorNoise:
    """Parameters of the semantic sensor's noise model (see the module docstring)."""

    enabled: bool = True
    min_area_frac: float = 0.0008
    area_scale_frac: float = 0.006
    far_m: float = 4.5
    truncation_factor: float = 0.75
    max_p: float = 0.95
    confusion_rate: float = 0.08
    false_positive_rate: float = 0.03
    box_jitter_frac: float = 0.04
    grounding_margin: float = 0.1
    grounding_min: float = 0.45


class _Semantics:
    """The current view's instance image (checked against the frame being processed)."""

    def __init__(self, privileged: SimView) -> None:
        self.priv = privileged
        scene = privileged.world.scene
        self.instance_category = np.array(
            [ALL_CATEGORIES.index(o.category) for o in scene.objects], dtype=np.int64
        )
        self.structure = np.array([c in STRUCTURE_CATEGORIES for c in ALL_CATEGORIES])

    def instances(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        if frame.index != self.priv.frame_index:
            raise ValueError(
                f"semantic sensor asked about frame {frame.index}, the simulator is at frame {self.priv.frame_index}"
            )
        out = self.priv.render()
        return out.instance_ids, out.depth_m


class SimSemanticDetector:
    """Open-vocabulary detector over the simulator's instance image, with seeded noise."""

    def __init__(
        self,
        privileged: SimView,
        text: MiniLMTextEncoder,
        noise: SimDetectorNoise | None = None,
        seed: int = 0,
    ) -> None:
        self._sem = _Semantics(privileged)
        self._text = text
        self._noise = noise or SimDetectorNoise()
        self._rng = np.random.default_rng([seed, 0x44455443])
        self._cat_emb = text.encode([category_text(c) for c in ALL_CATEGORIES])

    def grounded_categories(self, query: str) -> list[str]:
        """Categories a free-text query refers to (those nearly as similar as the best one)."""
        if query.replace(" ", "_") in ALL_CATEGORIES:
            return [query.replace(" ", "_")]
        sims = self._cat_emb @ self._text.encode([query])[0]
        sims[self._sem.structure] = -1.0
        best = float(sims.max())
        n = self._noise
        return [
            c
            for c, s in zip(ALL_CATEGORIES, sims, strict=True)
            if s >= max(best - n.grounding_margin, n.grounding_min)
        ]

    def detect(self, frame: Frame, queries: Sequence[str]) -> list[Detection]:
        inst_full, depth_full = self._sem.instances(frame)
        s = max(1, inst_full.shape[1] // 160)  # analyse at about 160 px wide
        inst = inst_full[s // 2 :: s, s // 2 :: s]
        depth = depth_full[s // 2 :: s, s // 2 :: s]
        h, w = inst.shape
        H, W = inst_full.shape
        label_of: dict[str, str] = {}
        for query in queries:
            for c in self.grounded_categories(query):
                label_of.setdefault(c, query)
        n = self._noise
        rng = self._rng
        dets: list[Detection] = []
        ids = np.unique(inst[inst >= 0])
        for iid in ids:
            cat = ALL_CATEGORIES[int(self._sem.instance_category[iid])]
            if cat in STRUCTURE_CATEGORIES:
                continue
            m = inst == iid
            area = float(m.mean())
            if area < n.min_area_frac:
                continue
            rows, cols = np.nonzero(m)
            r0, r1, c0, c1 = rows.min(), rows.max(), cols.min(), cols.max()
            truncated = r0 == 0 or c0 == 0 or r1 == h - 1 or c1 == w - 1
            dist = float(np.median(depth[m]))
            p = (
                n.max_p
                * (1 - math.exp(-area / n.area_scale_frac))
                * math.exp(-max(0.0, dist - n.far_m) / 2)
            )
            if truncated:
                p *= n.truncation_factor
            q = p / n.max_p
            reported = cat
            if n.enabled:
                if rng.random() > p:
                    continue
                if cat in CONFUSIONS and rng.random() < n.confusion_rate * (1.5 - q):
                    opts = CONFUSIONS[cat]
                    reported = str(
                        rng.choice(list(opts), p=np.array(list(opts.values())) / sum(opts.values()))
                    )
            if reported not in label_of:
                continue
            if reported == cat:
                score = 0.55 + 0.4 * q + (rng.normal(0, 0.08) if n.enabled else 0.0)
            else:
                score = 0.25 + 0.3 * q + rng.normal(0, 0.08)
            box = np.array([c0 * s, r0 * s, (c1 + 1) * s, (r1 + 1) * s], dtype=np.float64)
            if n.enabled and n.box_jitter_frac > 0:
                bw, bh = box[2] - box[0], box[3] - box[1]
                box += rng.normal(0, n.box_jitter_frac, 4) * np.array([bw, bh, bw, bh])
            box = np.clip(box, 0, [W, H, W, H])
            if box[2] - box[0] < 2 or box[3] - box[1] < 2:
                continue
            dets.append(
                Detection(
                    (float(box[0]), float(box[1]), float(box[2]), float(box[3])),
                    label_of[reported],
                    float(np.clip(score, 0.05, 0.99)),
                )
            )
        if n.enabled and label_of and rng.random() < n.false_positive_rate:
            bw, bh = rng.uniform(0.08, 0.3) * W, rng.uniform(0.08, 0.3) * H
            x0, y0 = rng.uniform(0, W - bw), rng.uniform(0, H - bh)
            label = str(rng.choice(sorted(set(label_of.values()))))
            dets.append(Detection((x0, y0, x0 + bw, y0 + bh), label, float(rng.uniform(0.15, 0.5))))
        return dets


def _extent(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) pixel extent of a non-empty mask, end-exclusive (row and column
    projections: cheaper than listing the pixels)."""
    cols, rows = np.flatnonzero(mask.any(axis=0)), np.flatnonzero(mask.any(axis=1))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


class SimMaskSegmenter:
    """Masks inside boxes from the instance image: the box's dominant object."""

    def __init__(self, privileged: SimView) -> None:
        self._sem = _Semantics(privileged)

    def segment(
        self, frame: Frame, detections: Sequence[Detection], point_map: PointMap | None = None
    ) -> list[np.ndarray]:
        """Like SAM prompted with a box: the instance whose image extent best fits the box
        (point_map is not needed)."""
        inst, _ = self._sem.instances(frame)
        masks = []
        boxes: dict[int, tuple[int, int, int, int]] = {}  # image extent of each instance
        for d in detections:
            x0, y0, x1, y1 = (int(round(v)) for v in d.box_xyxy)
            sub = inst[y0:y1, x0:x1]
            m = np.zeros(inst.shape, dtype=bool)
            ids = np.unique(sub[sub >= 0])
            best, best_iou = -1, 0.0
            for iid in ids:
                if iid not in boxes:
                    boxes[iid] = _extent(inst == iid)
                bx0, by0, bx1, by1 = boxes[iid]
                ix = max(0, min(x1, bx1) - max(x0, bx0))
                iy = max(0, min(y1, by1) - max(y0, by0))
                inter = ix * iy
                union = (x1 - x0) * (y1 - y0) + (bx1 - bx0) * (by1 - by0) - inter
                iou = inter / max(union, 1)
                if iou > best_iou:
                    best, best_iou = int(iid), iou
            if best >= 0:
                m[y0:y1, x0:x1] = sub == best
            masks.append(m)
        return masks


class SimEmbedder:
    """CLIP stand-in: texts by MiniLM, image regions as area-weighted label embeddings.

    Whole views also carry the kind of room their walls and floor belong to (weight
    room_context_weight per pixel against 1 for object pixels): CLIP tells a tiled bathroom
    from a bedroom even with no toilet or bed in view, and the simulator's rooms differ in
    floors and paint in the same way.
    """

    def __init__(
        self, privileged: SimView, text: MiniLMTextEncoder, room_context_weight: float = 0.3
    ) -> None:
        self._sem = _Semantics(privileged)
        self._text = text
        self._label_emb = text.encode([category_text(c) for c in ALL_CATEGORIES])
        scene = privileged.world.scene
        types = list(RoomType)
        self._room_emb = text.encode([t.value.replace("_", " ") for t in types])
        # room type of each structure instance (-1: none known)
        self._inst_room = np.array(
            [
                types.index(scene.rooms[o.room_id].type)
                if o.is_structure and 0 <= o.room_id < len(scene.rooms)
                else -1
                for o in scene.objects
            ],
            dtype=np.int64,
        )
        self._room_w = room_context_weight

    @property
    def dim(self) -> int:
        return int(self._text.dim)

    def embed_texts(self, texts: Sequence[str]) -> np.ndarray:
        return self._text.encode(list(texts))

    def _mean(self, inst: np.ndarray) -> np.ndarray:
        vals = inst[inst >= 0]
        if vals.size == 0:
            return np.zeros(self.dim, dtype=np.float32)
        cats = self._sem.instance_category[vals]
        w = np.bincount(cats, minlength=len(ALL_CATEGORIES)).astype(np.float32)
        return normalize(w @ self._label_emb).astype(np.float32)

    def embed_frame(self, frame: Frame) -> np.ndarray:
        """Area-weighted label embedding of the objects in view (walls, floor and ceiling are
        left out: they fill most of every view and would make all views alike)."""
        inst, _ = self._sem.instances(frame)
        return self._embed_view(inst[2::4, 2::4])

    def embed_strips(self, frame: Frame, n: int) -> np.ndarray:
        """embed_frame of each of n vertical strips of the view."""
        inst, _ = self._sem.instances(frame)
        w = inst.shape[1]
        edges = strip_edges(w, n)
        return np.stack(
            [self._embed_view(inst[2::4, a + 2 : b : 4]) for a, b in itertools.pairwise(edges)]
        )

    def _embed_view(self, sub: np.ndarray) -> np.ndarray:
        vals = sub[sub >= 0]
        if vals.size == 0:
            return np.zeros(self.dim, dtype=np.float32)
        cats = self._sem.instance_category[vals]
        obj = ~self._sem.structure[cats]
        w = np.bincount(cats[obj], minlength=len(ALL_CATEGORIES)).astype(np.float32)
        rooms = self._inst_room[vals[~obj]]
        rw = (
            np.bincount(rooms[rooms >= 0], minlength=len(self._room_emb)).astype(np.float32)
            * self._room_w
        )
        return normalize(w @ self._label_emb + rw @ self._room_emb).astype(np.float32)

    def embed_regions(self, frame: Frame, masks: Sequence[np.ndarray]) -> np.ndarray:
        inst, _ = self._sem.instances(frame)
        if not masks:
            return np.zeros((0, self.dim), dtype=np.float32)
        return np.stack([self._mean(inst[m]) for m in masks])


@dataclass(frozen=True)
class SimFloorNoise:
    """Noise of the simulated floor segmenter (see the module docstring)."""

    boundary_sigma_px: float = 2.0
    boundary_corr_frac: float = 0.1
    dropout_prob: float = 0.1
    dropout_width_frac: float = 0.15


class SimFloorSegmenter:
    """The floor's pixels from the semantic sensor, with SimFloorNoise (seeded)."""

    def __init__(self, privileged: SimView, noise: SimFloorNoise, seed: int = 0) -> None:
        self._sem = _Semantics(privileged)
        self._noise = noise
        self._rng = np.random.default_rng(seed)
        # per instance: whether it is floor
        self._is_floor = self._sem.instance_category == ALL_CATEGORIES.index("floor")

    def segment_floor(self, frame: Frame) -> np.ndarray:
        inst, _ = self._sem.instances(frame)
        floor = (inst >= 0) & self._is_floor[np.maximum(inst, 0)]
        H, W = floor.shape
        n = self._noise
        if n.boundary_sigma_px > 0:
            # white noise smoothed over the correlation width, rescaled to the sigma
            k = max(1, int(n.boundary_corr_frac * W))
            white = self._rng.normal(size=W + 2 * k)
            smooth = np.convolve(white, np.ones(k) / math.sqrt(k), mode="same")[k : k + W]
            shift = np.rint(smooth * n.boundary_sigma_px * H / 480.0).astype(np.int64)
            rows = np.clip(np.arange(H)[:, None] + shift[None, :], 0, H - 1)
            floor = floor[rows, np.arange(W)[None, :]]
        if self._rng.random() < n.dropout_prob:
            w = max(1, int(n.dropout_width_frac * W))
            x0 = int(self._rng.integers(0, W - w + 1))
            floor[:, x0 : x0 + w] = False
        return floor


@dataclass(frozen=True)
class SimPerceptionConfig:
    """The simulator's semantic sensor as the perception ("sim"): its noise models."""

    noise: SimDetectorNoise = field(default_factory=SimDetectorNoise)
    floor_noise: SimFloorNoise = field(default_factory=SimFloorNoise)

    def setup(self, privileged: SimView, text: MiniLMTextEncoder, seed: int = 0) -> Perception:
        """Detector, segmenter and embedder bound to one simulator."""
        return Perception(
            SimSemanticDetector(privileged, text, self.noise, seed=seed),
            SimMaskSegmenter(privileged),
            SimEmbedder(privileged, text),
            SimFloorSegmenter(privileged, self.floor_noise, seed=seed + 7919),
        )
