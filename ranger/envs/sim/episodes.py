"""Seeded ObjectNav episodes: a reachable start pose and a goal category, saved as JSON."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ranger.envs.sim.categories import OBJECTNAV_CATEGORIES
from ranger.envs.sim.env import SimWorld
from ranger.fileio import write_atomic

EPISODES_FORMAT = "ranger-objectnav-episodes"


@dataclass(frozen=True)
class SceneRef:
    """How to rebuild the scene of an episode: a generator seed (+ room count) or a file."""

    seed: int | None = None
    num_rooms: int | None = None
    path: str | None = None


@dataclass(frozen=True)
class Episode:
    """One ObjectNav episode. Positions in meters, yaw in radians (CCW from +x)."""

    episode_id: str
    scene: SceneRef
    category: str
    start_x_m: float
    start_y_m: float
    start_yaw_rad: float
    geodesic_distance_m: float
    euclidean_distance_m: float
    goal_object_ids: tuple[int, ...]


def generate_episodes(
    world: SimWorld,
    scene_ref: SceneRef,
    count: int,
    seed: int,
    categories: tuple[str, ...] = OBJECTNAV_CATEGORIES,
    min_geodesic_m: float = 1.0,
    max_geodesic_m: float = 30.0,
) -> list[Episode]:
    """Episodes with starts drawn uniformly over navigable cells from which the goal is
    reachable and at least min_geodesic_m away; categories cycle over those present."""
    rng = np.random.default_rng([seed, 0x45504953])
    present = [c for c in categories if world.goal(c).present]
    if not present:
        raise ValueError(
            f"scene {world.scene.name} has no reachable object of {', '.join(categories)}"
        )
    grid = world.navgrid
    order = [present[int(i)] for i in rng.permutation(len(present))]
    episodes: list[Episode] = []
    k = 0
    while len(episodes) < count:
        cat = order[k % len(order)]
        k += 1
        goal = world.goal(cat)
        field = goal.distance_field
        cand = np.flatnonzero(
            (field.ravel() >= min_geodesic_m)
            & (field.ravel() <= max_geodesic_m)
            & grid.navigable.ravel()
        )
        if len(cand) == 0:
            if k > 10 * len(order) and not episodes:
                raise ValueError(
                    f"scene {world.scene.name}: no start at {min_geodesic_m}-{max_geodesic_m} m from any goal"
                )
            continue
        idx = int(cand[int(rng.integers(len(cand)))])
        r, c = divmod(idx, grid.shape[1])
        x, y = grid.to_world(r, c)
        objs = world.scene.objects_of(cat)
        eucl = min(math.hypot(float(x) - o.center[0], float(y) - o.center[1]) for o in objs)
        episodes.append(
            Episode(
                f"{world.scene.name}-{seed}-{len(episodes):03d}",
                scene_ref,
                cat,
                float(x),
                float(y),
                float(rng.uniform(-math.pi, math.pi)),
                float(field[r, c]),
                eucl,
                goal.object_ids,
            )
        )
    return episodes


def save_episodes(path: Path | str, episodes: list[Episode]) -> None:
    p = Path(path)
    doc = {"format": EPISODES_FORMAT, "version": 1, "episodes": [asdict(e) for e in episodes]}
    write_atomic(p, json.dumps(doc, indent=1))


def load_episodes(path: Path | str) -> list[Episode]:
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{p}: cannot read episodes: {err}") from None
    if not isinstance(doc, dict) or doc.get("format") != EPISODES_FORMAT:
        raise ValueError(f"{p}: not a {EPISODES_FORMAT} file")
    out = []
    for i, e in enumerate(doc.get("episodes", [])):
        try:
            out.append(
                Episode(
                    **{
                        **e,
                        "scene": SceneRef(**e["scene"]),
                        "goal_object_ids": tuple(e["goal_object_ids"]),
                    }
                )
            )
        except (TypeError, KeyError) as bad:
            raise ValueError(f"{p}: episodes[{i}]: {bad}") from None
    return out
