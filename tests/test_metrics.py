"""ObjectNav metrics against hand-worked cases."""

from __future__ import annotations

import math

import pytest

from ranger.eval.metrics import episode_metrics


def test_success_with_detour() -> None:
    m = episode_metrics(
        called_stop=True, start_distance_m=4.0, final_distance_m=0.05, path_length_m=5.0, steps=40
    )
    assert m.success == 1.0
    assert m.spl == pytest.approx(0.8)
    assert m.soft_spl == pytest.approx((1 - 0.05 / 4.0) * 0.8)
    assert m.dtg_m == 0.05 and m.steps == 40


def test_failure_cases() -> None:
    # near the goal but never called stop: no success, soft credit remains
    m = episode_metrics(False, 4.0, 0.0, 4.0, 300)
    assert m.success == 0.0 and m.spl == 0.0 and m.soft_spl == pytest.approx(1.0)
    # stopped too far away (0.1 m is the threshold, exclusive)
    m = episode_metrics(True, 4.0, 0.1, 2.0, 20)
    assert m.success == 0.0 and m.soft_spl == pytest.approx(1 - 0.1 / 4.0)
    # walked away from the goal: soft success clipped at 0
    m = episode_metrics(True, 2.0, 3.0, 6.0, 30)
    assert m.soft_spl == 0.0
    # a shorter path than the geodesic (numerical) never gives SPL above 1
    m = episode_metrics(True, 3.0, 0.0, 2.9, 12)
    assert m.spl == 1.0
    m = episode_metrics(True, 3.0, math.inf, 2.9, 12)
    assert m.success == 0.0 and m.soft_spl == 0.0


def test_invalid_inputs() -> None:
    with pytest.raises(ValueError, match="start_distance_m"):
        episode_metrics(True, 0.0, 0.0, 1.0, 1)
    with pytest.raises(ValueError, match="path_length_m"):
        episode_metrics(True, 1.0, 0.0, -1.0, 1)
