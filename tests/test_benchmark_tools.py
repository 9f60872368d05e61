"""Tests of the research benchmarks' helpers: benchmarks/float32_accuracy.py's noise twin
(the P loop with white noise on the lift it reads, the yardstick for float32's lift noise,
on the linear plant) and benchmarks/gradient_snr.py (its signal and noise estimates, and
bad input)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import load_benchmark

from gustctrl.evaluation import parse_cases
from gustctrl.plant.linear import LinearPlant

float32_accuracy = load_benchmark("float32_accuracy")
gradient_snr = load_benchmark("gradient_snr")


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


def test_signal_and_noise_of_known_gradient_estimates():
    gen = torch.Generator().manual_seed(0)
    g = torch.zeros(4000)
    g[:40] = 1.0                                   # |g|^2 = 40
    draws = [g + 0.2 * torch.randn(4000, generator=gen) for _ in range(12)]   # tr = 160
    r = gradient_snr.snr(draws)
    assert r["signal"] == pytest.approx(40.0, rel=0.15)
    assert r["noise"] == pytest.approx(160.0, rel=0.05)
    assert r["snr_one_batch"] == pytest.approx(0.25, rel=0.2)
    # two independent estimates agree with cos = S / (S + N) = 0.2
    assert r["mean_cos"] == pytest.approx(0.2, abs=0.03)
    pure = gradient_snr.snr([0.2 * torch.randn(4000, generator=gen) for _ in range(12)])
    assert abs(pure["signal"]) < 0.1 * pure["noise"]       # noise alone has no signal


def test_bad_arguments_and_files_exit_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert gradient_snr.main([str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gradient_snr:") and "bad.pt" in err[0]
    assert gradient_snr.main([str(bad), "--lambdas", "0,2"]) == 2
    assert "--lambdas" in capsys.readouterr().err
    assert gradient_snr.main([str(bad), "--batches", "1"]) == 2
    assert "--batches" in capsys.readouterr().err


def test_expected_cosine_of_two_estimators_on_the_same_batches():
    """Two estimators of different expected gradients (cos 0.6) whose batch noises are
    correlated: the cross products of *different* batches see only the expected ones."""
    gen = torch.Generator().manual_seed(1)
    g = torch.zeros(3000)
    g[:25] = 1.0
    h = torch.zeros(3000)
    h[:15], h[25:45] = 1.0, 1.0                # g . h = 15, |g| = 5, |h| = sqrt(35)
    a, b = [], []
    for _ in range(16):
        n = 0.1 * torch.randn(3000, generator=gen)
        a.append(g + n)
        b.append(h + n + 0.05 * torch.randn(3000, generator=gen))
    assert gradient_snr.expected_cos(a, b) == pytest.approx(15 / (5 * 35**0.5), abs=0.05)
    assert gradient_snr.expected_cos(a, a) == pytest.approx(1.0, abs=0.02)
