"""Tests of benchmarks/float32_accuracy.py's noise twin: the P loop with white noise on the
lift it reads (the yardstick for float32's lift noise), on the linear plant."""

from __future__ import annotations

import numpy as np
from conftest import load_benchmark

from gustctrl.evaluation import parse_cases
from gustctrl.plant.linear import LinearPlant

float32_accuracy = load_benchmark("float32_accuracy")


def test_noise_twin_is_the_clean_loop_without_noise_and_seeded_with_it():
    plant = LinearPlant(pivot="quarter")
    gusts = parse_cases("single-15:1")[0].gusts
    clean, _ = float32_accuracy.episode(plant, gusts, 2.0, 60)
    same, _ = float32_accuracy.episode(plant, gusts, 2.0, 60, 0.0, seed=3)
    np.testing.assert_array_equal(same, clean)
    a, _ = float32_accuracy.episode(plant, gusts, 2.0, 60, 1e-3, seed=3)
    b, _ = float32_accuracy.episode(plant, gusts, 2.0, 60, 1e-3, seed=3)
    c, _ = float32_accuracy.episode(plant, gusts, 2.0, 60, 1e-3, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # noise on the measurement moves the lift by about its own size, not by nothing
    rel = float32_accuracy._rel_l2(clean, a)
    assert 1e-5 < rel < 1e-1
