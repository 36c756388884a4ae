"""The simulator's temperature truth is physical: a roller works behind its paver, so every
cell it rolls, and every cell its camera sees ahead, was laid before, at a paver speed."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.simulate import make_scenario
from app.core.simulate.thermal import ThermalScene


@pytest.mark.parametrize("name", ["freeway-day-a", "freeway-day-b", "county-day", "freeway-night"])
def test_the_mat_is_laid_before_the_roller_or_its_camera_reaches_it(name):
    scene = ThermalScene(make_scenario(name))
    tr = scene.scenario.truth
    t = np.asarray(tr.time_s, float)
    ahead = np.asarray(tr.y_m, float) + 20.0  # the far end of the measured region
    assert np.all(scene.laid_at(ahead) < t)
    # laid over the 30 minutes before the scene at a paver's speed (2-12 m/min)
    assert 2.0 / 60 <= scene.laying_speed <= 12.0 / 60
    assert scene.laid_at(np.array([0.0]))[0] == pytest.approx(-scene.spec.age_at_start_s)
    # the mat cools monotonically along the lane: older (nearer y = 0) is colder
    temps = scene.mat_temperature(np.zeros(5), np.linspace(0, tr.y_m.max(), 5), t[0])
    assert np.all(np.diff(temps) > 0)
