"""simulation.trig = "angle-sum" on the rigid body (kernels/rigid.py, ``trig_sum``): a stage's
Euler angles by their difference from the step's start (atan of a small argument by its series)
instead of libm's atan2 / asin. Its accuracy against libm's, the far lanes' fallback, and whole
flights against libm's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from adaptquad.kernels import kernel, rigid
from adaptquad.kernels.layout import YT, W, Y
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate

DRIVER = "adaptive+rigid-body"
ROWS = [rigid._CPHI, rigid._CTH, rigid._SPHI, rigid._STH, rigid._CPSI, rigid._SPSI]


@njit
def _near(B):
    far = np.zeros(W, dtype=np.int64)
    for ln in range(W):
        far[ln] = rigid.trig_sum(B, ln, True)
    return far


@njit
def _fix(B):
    for ln in range(W):
        rigid.trig_fix(B, ln, True)


@njit
def _libm(B):
    for ln in range(W):  # the libm stage trig (simulation.trig = "libm")
        rigid.trig(B, ln, True, False)


def _block(base, d):
    """A block whose lanes start a step at Euler angles ``base`` (W, 3) (Y rows, the trig saved
    as after_step and trig_save leave them) and whose stage input is at ``base + d``."""
    mod = kernel(DRIVER)
    B = np.zeros(mod.N_ROWS * W)
    for ln in range(W):
        q0 = rigid.from_euler(*base[ln])
        q = rigid.from_euler(*(base[ln] + d[ln]))
        for i in range(4):
            B[(Y + rigid.Y_QUAT + i) * W + ln] = q0[i]
            B[(YT + rigid.Y_QUAT + i) * W + ln] = q[i]
        B[(Y + 5) * W + ln] = base[ln, 2]
    # the step's start: libm's Euler rows and trig of q0 (after_step), saved as the base
    Bs = B.copy()
    for ln in range(W):
        for i in range(4):
            Bs[(YT + rigid.Y_QUAT + i) * W + ln] = B[(Y + rigid.Y_QUAT + i) * W + ln]
    _libm(Bs)
    for ln in range(W):
        for i in range(3):
            B[(rigid._ANG0 + i) * W + ln] = Bs[(YT + 3 + i) * W + ln]
        for i in range(6):
            B[(rigid._TRIG0 + i) * W + ln] = Bs[(rigid._CPHI + i) * W + ln]
    return B


def _rows(B):
    ang = np.array([[B[(YT + 3 + i) * W + ln] for i in range(3)] for ln in range(W)])
    rates = np.array([[B[(YT + 9 + i) * W + ln] for i in range(3)] for ln in range(W)])
    trig = np.array([[B[r * W + ln] for r in ROWS] for ln in range(W)])
    return ang, rates, trig


def test_stage_angles_agree_with_atan2():
    # 2,000 blocks: start angles with roll, pitch in +-1.4 rad and yaw in +-50 rad (unwrapped),
    # differences log-uniform in [1e-9, 0.06] rad. In ulp of max(|angle|, 1), measured: phi and
    # psi within 1 of libm's atan2 (the start's angle plus the difference rounds once more);
    # theta within 9 of libm's asin: near |theta| = 1.4, asin(sin theta) amplifies the rounding
    # of sin theta by 1 / cos theta ~ 6, while the difference uses cos theta too. Against the
    # angles the quaternions were built from, both are as accurate (max 1.6e-15 each; the
    # quaternion's own rounding). Asserted: 2 ulp (phi, psi), 16 ulp (theta); the error against
    # the generating angles no larger than libm's plus 1 ulp; trig and rates equal (the same
    # arithmetic).
    rng = np.random.default_rng(11)
    worst = np.zeros(3)
    err_near = err_libm = 0.0
    for _ in range(2000):
        base = np.column_stack([rng.uniform(-1.4, 1.4, W), rng.uniform(-1.4, 1.4, W),
                                rng.uniform(-50, 50, W)])
        d = rng.choice([-1.0, 1.0], (W, 3)) * 10.0 ** rng.uniform(-9, math.log10(0.06), (W, 3))
        B = _block(base, d)
        Bl = B.copy()
        assert np.all(_near(B) == 0)
        _libm(Bl)
        a, r, t = _rows(B)
        al, rl, tl = _rows(Bl)
        np.testing.assert_array_equal(t, tl)
        np.testing.assert_array_equal(r, rl)
        ulp = np.spacing(np.maximum(np.abs(al), 1.0))
        worst = np.maximum(worst, np.max(np.abs(a - al) / ulp, axis=0))
        err_near = max(err_near, float(np.max(np.abs(a - (base + d))[:, :2])))
        err_libm = max(err_libm, float(np.max(np.abs(al - (base + d))[:, :2])))
    print("ulps phi, theta, psi", worst, "errors", err_near, err_libm)
    assert worst[0] <= 2 and worst[2] <= 2 and 0 < worst[1] <= 16, worst
    assert err_near <= err_libm + 2.0**-52, (err_near, err_libm)


def test_far_lanes_take_libm_exactly():
    base = np.tile([0.3, -0.2, 7.0], (W, 1))
    d = np.full((W, 3), 1e-3)
    d[2, 0], d[5, 1], d[6, 2] = 0.1, -0.07, 0.0626  # beyond INC_MAX (tan d > 1/16)
    B = _block(base, d)
    far = _near(B)
    assert far.tolist() == [0, 0, 1, 0, 0, 1, 1, 0]
    Bl = B.copy()
    _fix(B)
    _libm(Bl)
    a, r, t = _rows(B)
    al, rl, tl = _rows(Bl)
    for ln in (2, 5, 6):  # libm, bit for bit
        np.testing.assert_array_equal(a[ln], al[ln])
    assert np.max(np.abs(a - al) / np.spacing(np.maximum(np.abs(al), 1.0))) <= 2.0


_NO_SENSORS = {"plant.sensor_position_noise_m": 0.0, "plant.sensor_velocity_noise_m_s": 0.0,
               "plant.sensor_angle_noise_rad": 0.0, "plant.sensor_rate_noise_rad_s": 0.0,
               "plant.sensor_delay_samples": 0}


@pytest.mark.parametrize("name", ["sim3-rigid", "figure8-no-sensors", "figure8"])
def test_flights_agree_with_libm(name):
    # sim3 on the rigid body (15 s), figure8 (every effect, sensors, 3-D tracking; 10 s) and
    # figure8 without its sensors: the two trigs' states within 1e-12 of each other (measured
    # 2.1e-15, 8.5e-15 and 1.7e-14). (With the sensors on, the controller sees the held
    # measurement at every stage, not the stage's angles; after_step's angles are measured.)
    if name.startswith("figure8"):
        sc = load_scenario("figure8").replace(**{"simulation.duration_s": 10.0})
        if name == "figure8-no-sensors":
            sc = sc.replace(**_NO_SENSORS)
    else:
        sc = load_scenario("sim3").replace(**{"plant.dynamics": "rigid-body"})
    a = simulate(sc.replace(**{"simulation.trig": "libm"}))
    b = simulate(sc)
    assert sc.angle_sum and a.status == b.status == "ok"
    assert sc.plant.sensors_on == (name == "figure8")
    diff = np.max(np.abs(a.states - b.states))
    print(name, diff)
    assert 0.0 < diff < 1e-12, diff
