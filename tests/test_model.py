"""Plant model, rotor allocation and limits, vehicle validation (issue "Foundation", item 7).

The kernel's njit helpers (``derivative``, ``allocation``, ``allocation_inverse``) are called
directly with numpy arrays; flights go through ``fly_batch`` / ``simulate``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptquad.errors import ConfigError
from adaptquad.kernels import kernel
from adaptquad.kernels import names as K
from adaptquad.kernels.controllers import adaptive as KA
from adaptquad.kernels.plant import allocation, allocation_inverse
from adaptquad.params import Vehicle
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params, simulate

derivative, empty_outputs, fly_batch = (kernel().derivative, kernel().empty_outputs,
                                         kernel().fly_batch)
VEH = Vehicle()
A_TRUE = np.array([VEH.m, VEH.Ixx, VEH.Iyy, VEH.Izz])
# eq. 5 written out independently of the kernel
M5 = np.array([[VEH.b, VEH.b, VEH.b, VEH.b],
               [0.0, -VEH.b * VEH.L, 0.0, VEH.b * VEH.L],
               [-VEH.b * VEH.L, 0.0, VEH.b * VEH.L, 0.0],
               [-VEH.d, VEH.d, -VEH.d, VEH.d]])
W_HOVER = math.sqrt(0.650 * 9.8 / (4 * 3.13e-5))


def _deriv(P, y, u_app, jr_omega=0.0, dist=None, a_true=A_TRUE, t=0.0):
    dy = np.zeros(KA.N_Y)
    dist = np.zeros(4) if dist is None else np.asarray(dist, dtype=float)
    derivative(P, t, y, dy, np.asarray(a_true, dtype=float), np.asarray(u_app, dtype=float),
               jr_omega, dist)
    return dy


def _hover_state(P):
    y = np.zeros(KA.N_Y)
    y[2] = 1.0  # hover at the reference z_d = 1 m
    y[KA.Y_AHAT:KA.Y_AHAT + 4] = A_TRUE
    return y


def _alloc(w2):
    u = np.zeros(4)
    allocation(np.asarray(w2, dtype=float), VEH.b, VEH.d, VEH.L, u)
    return u


def test_hover_speed_table1():
    # sqrt(m g / 4 b) with Table 1 (g = 9.8, errata 12): 225.5628... rad/s. (The issue text says
    # 228.07; that value would need m g / 4 b = 5.2016e4, i.e. m = 0.6645 kg -- it is not Table 1.)
    assert VEH.hover_speed == pytest.approx(225.56283880373843, rel=1e-12)
    assert VEH.hover_speed == pytest.approx(W_HOVER, rel=1e-14)
    assert VEH.can_hover()


def test_hover_derivative_is_zero():
    # sim2: observer on (nominal model = true values, factor 1), hover reference z_d = 1 m
    sc = load_scenario("sim2")
    P = build_params(sc)
    y = _hover_state(P)
    w2 = np.full(4, VEH.hover_speed ** 2)
    u = _alloc(w2)
    np.testing.assert_allclose(u, [VEH.m * VEH.g, 0, 0, 0], rtol=1e-14, atol=1e-18)
    jr_om = VEH.Jr * (-1 + 1 - 1 + 1) * VEH.hover_speed
    dy = _deriv(P, y, u, jr_om)
    # rounding level: g = 9.8 is the largest term, eps * 9.8 ~ 2e-15; 1e-12 leaves margin
    assert np.max(np.abs(dy)) < 1e-12, dy


def test_free_fall_derivative_exact():
    P = build_params(load_scenario("sim2"))
    y = _hover_state(P)
    y[3], y[4], y[5] = 0.3, -0.2, 0.1  # any attitude: no thrust, no torque
    dy = _deriv(P, y, np.zeros(4))
    assert dy[8] == -VEH.g  # exactly: -g + cos cos * 0 / m + 0
    assert dy[6] == 0.0 and dy[7] == 0.0
    assert np.all(dy[9:12] == 0.0)


def test_free_fall_flight():
    # Rotor limits [0, 0]: every command clips to w = 0, so u_app = 0 and Jr Omega_r = 0 exactly.
    # The limits are written into the kernel's parameter row (the scenario would reject a vehicle
    # that cannot hover); the divergence speed limit is raised so the fall is not cut short.
    sc = load_scenario("hover").replace(**{
        "initial.position_m": [0.0, 0.0, 100.0], "initial.attitude_deg": [0.0, 0.0, 0.0],
        "limits.max_speed_m_s": 1e6, "simulation.duration_s": 3.0})
    P = build_params(sc)
    P[K.P_WMIN] = 0.0
    P[K.P_WMAX] = 0.0
    dt, n = 1e-3, 3000
    S, R = empty_outputs(1, n // 10)
    fly_batch(P[None, :], dt, 1, n, 10, S, R)
    assert S[0, K.S_STATUS] == K.ST_OK
    t = R[0, :, K.R_T]
    z = R[0, :, K.R_Y + 2]
    vz = R[0, :, K.R_Y + 8]
    assert np.all(R[0, :, K.R_W_APP:K.R_W_APP + 4] == 0.0)
    assert np.all(R[0, :, K.R_U_APP:K.R_U_APP + 4] == 0.0)
    # RK4 is exact for a constant acceleration; only rounding remains (~1e-13 here)
    np.testing.assert_allclose(z, 100.0 - 0.5 * VEH.g * t ** 2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vz, -VEH.g * t, rtol=0, atol=1e-9)
    zf = S[0, K.S_Y + 2]
    assert zf == pytest.approx(100.0 - 0.5 * VEH.g * 3.0 ** 2, abs=1e-9)
    # attitude and horizontal position untouched
    assert np.all(R[0, :, K.R_Y + 3:K.R_Y + 6] == 0.0)
    assert np.all(R[0, :, K.R_Y:K.R_Y + 2] == 0.0)


# Signs of column i of eq. 5 (rows u2, u3, u4): rotor 1 (0, -, -), 2 (-, 0, +), 3 (0, +, -),
# 4 (+, 0, +)
EXPECTED_SIGNS = {0: (0, -1, -1), 1: (-1, 0, 1), 2: (0, 1, -1), 3: (1, 0, 1)}


@pytest.mark.parametrize("rotor", [0, 1, 2, 3])
def test_rotor_torque_signs(rotor):
    P = build_params(load_scenario("sim2"))
    w2 = np.full(4, VEH.hover_speed ** 2)
    u0 = _alloc(w2)
    w2[rotor] *= 1.2
    u1 = _alloc(w2)
    du = u1 - u0
    assert du[0] > 0.0  # more thrust
    assert tuple(np.sign(du[1:]).astype(int)) == EXPECTED_SIGNS[rotor]
    np.testing.assert_allclose(u1, M5 @ w2, rtol=1e-13, atol=1e-15)
    y = _hover_state(P)
    w = np.sqrt(w2)
    jr_om = VEH.Jr * (-w[0] + w[1] - w[2] + w[3])
    dy = _deriv(P, y, u1, jr_om)
    # zero rates: the angular accelerations are u_i / I_i, with the signs of the torques
    assert tuple(np.sign(dy[9:12]).astype(int)) == EXPECTED_SIGNS[rotor]
    np.testing.assert_allclose(dy[9:12], du[1:] / A_TRUE[1:], rtol=1e-12)


def test_allocation_round_trip():
    rng = np.random.default_rng(1)
    w2 = np.zeros(4)
    for _ in range(200):
        u = rng.normal(size=4) * np.array([10.0, 0.5, 0.5, 0.05])
        allocation_inverse(u[0], u[1], u[2], u[3], VEH.b, VEH.d, VEH.L, w2)
        np.testing.assert_allclose(w2, np.linalg.solve(M5, u), rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(w2)))
        back = _alloc(w2)
        # each u_i relative to its own size (the rows mix terms of different magnitude)
        np.testing.assert_allclose(back, u, rtol=1e-12, atol=1e-12 * np.abs(u).max())
        assert np.max(np.abs(back - u) / np.abs(u)) < 1e-11


def test_rotor_limits_clip_applied_speeds():
    # 30 deg initial roll and w_min = 100 rad/s: commands exceed w_max = 279 and go below w_min,
    # some even negative squared (signed speed < 0), in the first second
    wmin = 100.0
    sc = load_scenario("hover").replace(**{
        "simulation.duration_s": 1.0, "initial.attitude_deg": [30.0, 0.0, 0.0],
        "gains.k_d": 1.0, "vehicle.w_min": wmin})
    r = simulate(sc)
    assert r.status == "ok"
    wc, wa = r.w_cmd, r.w_app
    assert np.sum(wc > VEH.w_max) >= 5
    assert np.sum(wc < 0.0) >= 2  # negative squared command
    assert np.sum((wc >= 0.0) & (wc < wmin)) >= 1
    np.testing.assert_allclose(wa, np.clip(wc, wmin, VEH.w_max), rtol=1e-12)
    assert np.all(wa[wc > VEH.w_max] == VEH.w_max)
    assert np.all(wa[wc < wmin] == wmin)
    # applied inputs are eq. 5 of the applied speeds, and the saturation flag is set
    np.testing.assert_allclose(r.u_app, (M5 @ (wa ** 2).T).T, rtol=1e-12, atol=1e-12)
    sat = (wc > VEH.w_max).any(axis=1) | (wc < wmin).any(axis=1)
    assert np.array_equal(r.saturated, sat)
    # where nothing saturates, applied = commanded
    np.testing.assert_allclose(r.u_app[~sat], r.u_cmd[~sat], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kwargs, field", [
    ({"m": 0.0}, "vehicle.m"),
    ({"m": -0.65}, "vehicle.m"),
    ({"Ixx": 0.0}, "vehicle.Ixx"),
    ({"w_min": 100.0, "w_max": 100.0}, "vehicle.w_max"),
    ({"w_min": 100.0, "w_max": 50.0}, "vehicle.w_max"),
    ({"w_min": -1.0}, "vehicle.w_min"),
])
def test_vehicle_validation(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        Vehicle(**kwargs)
    assert exc.value.field == field
    assert field in str(exc.value)
