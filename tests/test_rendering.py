"""The PIL frame renderer of the envs (orv_gym.envs.rendering), headless.

Its cost per frame is measured by ``benchmarks/bench_render.py`` (section ``draw``), not here.
"""

from __future__ import annotations

import math
import pickle
import time
import warnings

import matplotlib
import numpy as np
import pytest
from helpers import bundle_volume

from orv_gym.envs.rendering import HEIGHT, WIDTH, ArmRenderer
from orv_gym.model import layout as L
from orv_gym.model.initial import initial_state
from orv_gym.params import preset

CASES = [("orv", 2), ("orv", 3), ("mvs", 2), ("mvs", 3)]
TASK = np.array([math.radians(-30.0), math.radians(30.0), 0.5, 0.5])
ANGLE = math.radians(-20.0)


@pytest.fixture(params=CASES, ids=[f"{v}-{n}" for v, n in CASES])
def system(request):
    valve_type, n = request.param
    params = preset("default", valve_type=valve_type, n_units=n)
    y, _ = initial_state(params, ANGLE)
    return params, y


@pytest.fixture
def agg(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    previous = matplotlib.get_backend()
    matplotlib.use("Agg", force=True)
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
    matplotlib.use(previous, force=True)


def draw(renderer, params, y, t=0.2):
    return renderer.draw(y, params, TASK, t)


def differs(a, b):
    return int(np.count_nonzero(np.any(a != b, axis=2)))


def test_frame_shape_and_type(system):
    params, y = system
    frame = draw(ArmRenderer(params), params, y)
    assert frame.dtype == np.uint8
    assert frame.shape == (HEIGHT, WIDTH, 3)
    assert frame.flags.writeable
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # something was drawn


def test_frame_changes_with_angle(system):
    params, y = system
    r = ArmRenderer(params)
    other = y.copy()
    other[0] = ANGLE + math.radians(10.0)
    assert differs(draw(r, params, y), draw(r, params, other)) > 500


def test_frame_changes_with_reference_time(system):
    params, y = system
    r = ArmRenderer(params)
    assert differs(draw(r, params, y, t=0.05), draw(r, params, y, t=0.4)) > 200


@pytest.mark.parametrize("unit", [0, 1])
def test_frame_changes_with_muscle_pressure(system, unit):
    params, y = system
    r = ArmRenderer(params)
    sl = L.state_slices(params.n_units, params.n_spools)
    Vb, _ = bundle_volume(params, ANGLE)
    low, high = y.copy(), y.copy()
    low[sl["fluid_volume"].start + unit] = Vb  # taut at zero pressure
    high[sl["fluid_volume"].start + unit] = Vb * math.exp(500e3 / params.muscle.bulk_modulus_pa)
    assert differs(draw(r, params, low), draw(r, params, high)) > 300


def test_frame_changes_with_spool(system):
    params, y = system
    r = ArmRenderer(params)
    sl = L.state_slices(params.n_units, params.n_spools)
    w = params.valve.rated_stroke_m
    moved = y.copy()
    moved[sl["spool"].start] += 0.8 * w if params.valve_type == "orv" or y[sl["spool"].start] < 0.5 * w else -0.8 * w
    assert differs(draw(r, params, y), draw(r, params, moved)) > 20
    if params.valve_type == "mvs":  # each spool has its own marker
        last = y.copy()
        last[sl["spool"].stop - 1] = 0.5 * w
        assert differs(draw(r, params, y), draw(r, params, last)) > 20
        assert differs(draw(r, params, moved), draw(r, params, last)) > 20


def test_slack_muscle_renders_differently(system):
    params, y = system
    r = ArmRenderer(params)
    sl = L.state_slices(params.n_units, params.n_spools)
    Vb, _ = bundle_volume(params, ANGLE)
    i = sl["fluid_volume"].start + params.n_units - 1  # an inactive muscle
    taut, slack = y.copy(), y.copy()
    taut[i] = Vb  # zero pressure both ways: only tautness differs
    slack[i] = 0.9 * Vb
    assert differs(draw(r, params, taut), draw(r, params, slack)) > 100


def test_draw_accepts_defaults_and_other_plant_params(system):
    params, y = system
    r = ArmRenderer(params)
    heavy = params.with_overrides(**{"arm.tip_mass_kg": 1.0, "muscle.bulk_modulus_pa": 1.5e9})
    a = r.draw(y, None, None, 0.0)
    b = r.draw(y, heavy, TASK, 0.0)
    assert a.shape == b.shape == (HEIGHT, WIDTH, 3)
    wrong = preset("default", valve_type=params.valve_type, n_units=params.n_units + 1)
    with pytest.raises(ValueError, match="units"):
        r.draw(initial_state(wrong, ANGLE)[0], wrong, TASK, 0.0)


def test_pickles_before_show(system):
    # can-fail: np.testing.assert_array_equal raises when a pickled renderer draws another frame
    params, y = system
    r = ArmRenderer(params, human=True)
    first = draw(r, params, y)  # caches built
    clone = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(draw(clone, params, y), first)
    fresh = pickle.loads(pickle.dumps(ArmRenderer(params)))
    np.testing.assert_array_equal(draw(fresh, params, y), first)


def test_show_and_close_headless(agg, system):
    import matplotlib.pyplot as plt

    params, y = system
    r = ArmRenderer(params, human=True)
    f1 = draw(r, params, y, 0.1)
    moved = y.copy()
    moved[0] += 0.2
    f2 = draw(r, params, moved, 0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t0 = time.perf_counter()
        r.show(f1, 0.5)
        r.show(f2, 0.5)
        assert time.perf_counter() - t0 < 5.0  # no blocking pause headless
    assert r._fig is not None and plt.fignum_exists(r._fig.number)
    np.testing.assert_array_equal(np.asarray(r._image.get_array()), f2)
    assert len(r._fig.axes) == 1 and len(r._fig.axes[0].images) == 1  # data updated, not re-plotted
    clone = pickle.loads(pickle.dumps(r))  # the figure is dropped, not pickled
    assert clone._fig is None
    number = r._fig.number
    r.close()
    assert not plt.fignum_exists(number)
    r.close()  # idempotent
    r.show(f1, 0.01)  # a new figure after close
    r.close()
