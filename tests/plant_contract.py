"""Checks every Plant must pass, shared by the tests of the different plants."""

from __future__ import annotations

import math

import pytest

from gustctrl.plant.base import PitchLimitReached


def assert_pitch_limit_ends_the_run(plant, max_steps: int = 200):
    """Full positive acceleration must take |alpha| past the limit, end the run, and make
    further steps raise until the next reset; returns the cutting measurement."""
    cut, m = False, None
    for _ in range(max_steps):
        m, cut = plant.step(10.0)
        if cut:
            break
    assert cut and abs(m.alpha) > plant.alpha_limit
    assert plant.alpha_limit == pytest.approx(math.pi / 4)
    with pytest.raises(PitchLimitReached):
        plant.step(0.0)
    return m
