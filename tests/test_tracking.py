"""3-D position tracking (``[trajectory]``, ``[outer]``; adaptquad.kernels.tracking): the
trajectories' analytic derivatives, the kernel's trajectory against the numpy one, and the
closed loop following a figure-eight and waypoints."""

import math

import numpy as np
import pytest

from adaptquad.errors import ConfigError
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate


def _traj(**kw):
    return load_scenario("figure8").replace(**{f"trajectory.{k}": v for k, v in kw.items()})


@pytest.mark.parametrize("kw", [
    {"kind": "circle", "size_m": 1.5, "period_s": 7.0},
    {"kind": "figure8", "size_m": 2.0, "period_s": 12.0},
    {"kind": "waypoints", "waypoints_m": [[0, 0, 1], [2, 0, 1.5], [2, 2, 1.5]],
     "segment_s": [3.0, 5.0]},
])
def test_trajectory_derivatives_are_exact(kw):
    tr = _traj(**kw).trajectory
    t = np.linspace(0.01, 9.9, 400)
    h = 1e-5
    p, v, a = tr.evaluate(t)
    pp, vp, _ = tr.evaluate(t + h)
    pm, vm, _ = tr.evaluate(t - h)
    # central differences: error ~ h^2 |p'''| / 6 ~ 1e-10 (the jerk is bounded)
    np.testing.assert_allclose(v, (pp - pm) / (2 * h), rtol=0, atol=1e-8)
    np.testing.assert_allclose(a, (vp - vm) / (2 * h), rtol=0, atol=1e-7)


def test_waypoints_rest_at_each_waypoint():
    wps = [[0, 0, 1], [2, 0, 1.5], [2, 2, 1.5], [0, 2, 1]]
    tr = _traj(kind="waypoints", waypoints_m=wps, segment_s=[3.0, 4.0, 2.0]).trajectory
    ends = np.array([0.0, 3.0, 7.0, 9.0, 12.0])
    p, v, a = tr.evaluate(ends)
    np.testing.assert_allclose(p, np.array(wps + [wps[-1]], dtype=float), atol=1e-15)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    np.testing.assert_allclose(a, 0.0, atol=1e-15)
    # the midpoint of a minimum-jerk segment is half-way, at its largest speed 15/8 dp / T
    pm, vm, am = tr.evaluate([1.5])
    np.testing.assert_allclose(pm[0], [1.0, 0.0, 1.25], atol=1e-15)
    np.testing.assert_allclose(vm[0], [15 / 8 * 2 / 3, 0.0, 15 / 8 * 0.5 / 3], atol=1e-14)


def test_kernel_trajectory_equals_numpy():
    r = simulate(load_scenario("figure8").replace(**{"simulation.duration_s": 3.0}))
    p, _, _ = r.scenario.trajectory.evaluate(r.t)
    np.testing.assert_allclose(r.position_reference, p, rtol=0, atol=1e-13)
    np.testing.assert_allclose(r.reference[:, 0], p[:, 2], rtol=0, atol=1e-13)  # z_d


def test_figure8_is_tracked():
    sc = load_scenario("figure8")
    r = simulate(sc)
    assert r.status == "ok"
    err = np.linalg.norm(r.states[:, :3] - r.position_reference, axis=1)
    after = r.t > sc.trajectory.period_s  # after the first lap (it starts at rest)
    rms = math.sqrt(np.mean(err[after] ** 2))
    # the figure is 4 m wide, flown at up to 1.05 m/s in a 2 m/s wind with turbulence, rotor
    # lag, drag and noisy sensors one period late (measured 0.043 m, 0.045 m with perfect
    # sensors; without the outer loop's integral 0.18 m: the wind's steady force)
    assert rms < 0.08, rms
    assert np.max(np.abs(r.states[:, 3:5])) < math.radians(20)  # (measured 14.1 deg)


def test_waypoints_are_reached():
    sc = load_scenario("waypoints")
    r = simulate(sc)
    assert r.status == "ok"
    last = np.asarray(sc.trajectory.waypoints_m[-1])
    assert np.linalg.norm(r.states[-1, :3] - last) < 0.01  # (measured 1.7 mm, 4 s after)
    for t0, T, p0, dp in sc.trajectory.segments():  # (measured 0.020 m at each waypoint)
        k = np.searchsorted(r.t, t0 + T)
        assert np.linalg.norm(r.states[k, :3] - (p0 + dp)) < 0.05


@pytest.mark.parametrize("field, value, allowed", [
    ("trajectory.kind", "spiral", "circle"),
    ("trajectory.waypoints_m", [[0, 0, 1]], "2 to"),
    ("trajectory.segment_s", [1.0, 2.0, 3.0], "list of"),
    ("outer.max_tilt_deg", 95.0, "(0, 90)"),
    ("outer.kp", [1.0, 2.0, 3.0], "[x, y]"),
])
def test_bad_trajectory_fields(field, value, allowed):
    with pytest.raises(ConfigError) as e:
        load_scenario("waypoints").replace(**{field: value})
    assert field in str(e.value) and allowed in str(e.value)
