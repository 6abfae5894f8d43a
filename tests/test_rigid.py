"""The rigid-body plant (``plant.dynamics = "rigid-body"``, adaptquad.kernels.rigid): analytic
answers (hover, rotor lag, drag, wind), agreement with eq. 6 to second order, an independent
Newton-Euler integration, and the closed loop on it."""

import math

import numpy as np
import pytest
from newton_euler import newton_euler_reference

from adaptquad.errors import ConfigError
from adaptquad.params import load_vehicle
from adaptquad.reference_model import simulate_reference
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate

M, G, B_T, D_T, L = 0.650, 9.8, 3.13e-5, 7.5e-7, 0.23
IXX, IYY, IZZ, JR = 7.5e-3, 7.5e-3, 1.3e-2, 6e-5
W_HOVER = math.sqrt(M * G / (4 * B_T))


def openloop(dynamics="rigid-body", duration=2.0, base=(W_HOVER,) * 4, amp=(0.0,) * 4,
             omega=(0.0,) * 4, phase=(0.0,) * 4, **over):
    """The hover scenario flown open loop on a rotor-speed program (no disturbance, no
    observer), from rest at the origin, level."""
    o = {"controller.kind": "openloop", "observer.enabled": False,
         "disturbance.enabled": False, "plant.dynamics": dynamics,
         "simulation.duration_s": duration, "initial.position_m": [0.0, 0.0, 0.0],
         "initial.attitude_deg": [0.0, 0.0, 0.0], "openloop.base_rad_s": list(base),
         "openloop.amplitude_rad_s": list(amp), "openloop.omega_rad_s": list(omega),
         "openloop.phase_rad": list(phase)}
    o.update(over)
    return load_scenario("hover").replace(**o)


def test_hover_equilibrium():
    r = simulate(openloop(duration=5.0))
    assert r.status == "ok"
    # w^2 goes through eq. 5 and its inverse (round-off 1e-16 relative of m g): the drift is
    # that residual acceleration times t^2 / 2
    assert np.max(np.abs(r.states[:, :3])) < 1e-9
    assert np.max(np.abs(r.states[:, 3:6])) < 1e-12


def test_rotor_lag_step_response():
    tau = 0.03
    wc = W_HOVER + 20.0
    r = simulate(openloop(base=(wc,) * 4, duration=0.3, **{"plant.tau_m_s": tau}))
    expect = wc + (W_HOVER - wc) * np.exp(-r.t / tau)
    # RK4 at dt = 1 ms on a time constant of 30 ms: error ~ (dt/tau)^4 / 120 of the step
    assert np.max(np.abs(r.w_app - expect[:, None])) < 1e-6 * 20.0
    # the thrust follows: z_ddot = (4 b w^2 / m - g); check the first-order response of z_dot
    # against a fine quadrature of the analytic rotor speed
    tt = np.linspace(0, r.t[-1], 30001)
    w = wc + (W_HOVER - wc) * np.exp(-tt / tau)
    vz = np.concatenate([[0.0], np.cumsum(np.diff(tt) * 0.5 * (
        (4 * B_T * w[1:] ** 2 / M - G) + (4 * B_T * w[:-1] ** 2 / M - G)))])
    np.testing.assert_allclose(r.states[:, 8], np.interp(r.t, tt, vz), rtol=0, atol=1e-6)


def test_terminal_velocity_under_drag():
    kz = 0.4
    r = simulate(openloop(base=(0.0,) * 4, duration=8.0,
                          **{"plant.drag_linear_N_s_m": [0.0, 0.0, kz]}))
    v_term = -M * G / kz
    expect = v_term * (1.0 - np.exp(-kz * r.t / M))
    np.testing.assert_allclose(r.states[:, 8], expect, rtol=0, atol=1e-9 * abs(v_term))
    assert abs(r.states[-1, 8] - v_term) < 0.02 * abs(v_term)


@pytest.mark.parametrize("rotor_drag", [0.0, 2e-4])
def test_wind_carries_the_vehicle_through_drag(rotor_drag):
    kx, wx = 0.3, 2.0
    r = simulate(openloop(duration=5.0, **{"plant.drag_linear_N_s_m": [kx, kx, 0.0],
                                           "plant.drag_rotor_N_s2_m": rotor_drag,
                                           "plant.wind_m_s": [wx, 0.0, 0.0]}))
    k = kx + rotor_drag * 4 * W_HOVER  # rotor-induced drag grows with the summed speed
    expect = wx * (1.0 - np.exp(-k * r.t / M))
    np.testing.assert_allclose(r.states[:, 6], expect, rtol=0, atol=1e-9)
    assert np.max(np.abs(r.states[:, 7])) < 1e-12
    assert np.max(np.abs(r.states[:, 3:6])) < 1e-12  # a force at the centre of mass: no torque


def _attitude_program(eps_deg):
    """Rotor sines around hover giving roll, pitch and yaw oscillations of about eps_deg at
    1 Hz (torque A cos(wt) from rest: angle (A / w^2)(1 - cos wt), peak 2 A / w^2)."""
    w = 2 * math.pi
    eps = math.radians(eps_deg)
    # roll: rotors 4 up / 2 down; pitch: 3 up / 1 down; yaw: 2, 4 up / 1, 3 down
    d_roll = eps * w * w / 2 * IXX / (B_T * L * 4 * W_HOVER)
    d_pitch = eps * w * w / 2 * IYY / (B_T * L * 4 * W_HOVER)
    d_yaw = eps * w * w / 2 * IZZ / (D_T * 8 * W_HOVER)
    # each rotor: one sine per axis would need sums; use one frequency and combine amplitudes
    a = (-d_pitch - d_yaw, -d_roll + d_yaw, d_pitch - d_yaw, d_roll + d_yaw)
    return {"base": (W_HOVER,) * 4, "amp": a, "omega": (w,) * 4, "phase": (math.pi / 2,) * 4}


def _discrepancy(eps_deg):
    """Eq. 6 (the independent scipy reference model: no kernel driver of its own) against the
    kernel's rigid body, on the same program."""
    prog = _attitude_program(eps_deg)
    a = simulate_reference(openloop("paper", duration=1.0, **prog))
    b = simulate(openloop("rigid-body", duration=1.0, **prog))
    assert b.status == "ok"
    n = min(len(a.t), len(b.t))
    np.testing.assert_array_equal(a.t[:n], b.t[:n])
    motion = np.max(np.abs(a.states[:n, 3:6]))
    return np.max(np.abs(a.states[:n, 3:6] - b.states[:n, 3:6])), motion


def test_rigid_body_is_eq6_to_second_order():
    d1, m1 = _discrepancy(1.0)
    d2, m2 = _discrepancy(2.0)
    assert 0.015 < m1 < 0.05  # the program moves about 1 deg per axis
    # at 1 deg the two models agree to a small fraction of the motion (measured 2.7 %) ...
    assert d1 < 0.04 * m1
    # ... and the discrepancy is of second order: doubling the motion quadruples it (measured
    # 4.17; 4.09 from 0.5 to 1 deg: the third-order terms add a few per cent)
    assert 3.6 < d2 / d1 < 4.4


@pytest.mark.parametrize("tau_m", [0.0, 0.03])
def test_rigid_body_matches_independent_newton_euler(tau_m):
    prog = _attitude_program(20.0)  # large angles: here eq. 6 and the rigid body differ
    kd = (0.0, 0.0, 0.1)
    sc = openloop(duration=1.0, **prog, **{"plant.tau_m_s": tau_m,
                                           "plant.drag_linear_N_s_m": list(kd)})
    r = simulate(sc)
    assert r.status == "ok"
    base, amp = np.array(prog["base"]), np.array(prog["amp"])
    om, ph = np.array(prog["omega"]), np.array(prog["phase"])
    ref = newton_euler_reference(load_vehicle().to_dict(),
                                 lambda t: base + amp * np.sin(om * t + ph), r.t, np.zeros(12),
                                 tau_m, rotor0=np.full(4, W_HOVER), drag_linear=kd, rtol=1e-12,
                                 atol=1e-13)
    assert np.max(np.abs(ref["euler"])) > math.radians(15)  # (not a small-angle flight)
    # RK4 at 1 ms against DOP853 at rtol 1e-12. Measured: without the lag 1e-12 (position,
    # velocity, rates) and 1.4e-13 (angles); with it ~4e-9, and 2.9e-7 rad/s on the rotor
    # speeds (each command step excites the 30 ms lag, which RK4 follows to (dt/tau)^4)
    tol = 1e-11 if tau_m == 0 else 2e-8
    np.testing.assert_allclose(r.states[:, :3], ref["pos"], rtol=0, atol=tol)
    np.testing.assert_allclose(r.states[:, 6:9], ref["vel"], rtol=0, atol=tol)
    np.testing.assert_allclose(r.states[:, 3:6], ref["euler"], rtol=0, atol=tol)
    np.testing.assert_allclose(r.states[:, 9:12], ref["euler_rates"], rtol=0, atol=tol)
    np.testing.assert_allclose(r.w_app, ref["rotor_speeds"], rtol=0,
                               atol=1e-11 if tau_m == 0 else 1e-6)


def test_yaw_is_unwrapped_past_pi():
    # a constant yaw torque spins the vehicle through several turns
    dw = 30.0
    r = simulate(openloop(duration=4.0, base=(W_HOVER - dw, W_HOVER + dw) * 2))
    psi = r.states[:, 5]
    assert psi[-1] > 3 * math.pi
    assert np.max(np.abs(np.diff(psi))) < 0.1  # continuous: no jump of 2 pi
    acc = 2 * D_T * ((W_HOVER + dw) ** 2 - (W_HOVER - dw) ** 2) / IZZ  # eq. 5
    np.testing.assert_allclose(psi, 0.5 * acc * r.t ** 2, rtol=1e-9, atol=1e-12)


def test_closed_loop_sim3_on_the_rigid_body():
    sc = load_scenario("sim3")
    a = simulate(sc)
    b = simulate(sc.replace(**{"plant.dynamics": "rigid-body"}))
    assert b.status == "ok"
    # sim3's attitude stays within a few degrees: the two plants fly nearly the same flight
    # (measured: z 5e-10 m, phi, theta 1.3e-4 rad, psi 3.2e-4 rad; J differs in the 8th digit)
    d = np.max(np.abs(a.states[:, 2:6] - b.states[:, 2:6]), axis=0)
    assert d[0] < 1e-8 and np.all(d[1:] < 1e-3)
    assert d[3] > 1e-6  # (they are different plants)


@pytest.mark.parametrize("field, value", [("plant.tau_m_s", 0.03),
                                          ("plant.drag_linear_N_s_m", [0.1, 0.1, 0.1]),
                                          ("plant.drag_rotor_N_s2_m", 1e-4),
                                          ("plant.wind_m_s", [1.0, 0.0, 0.0])])
def test_effects_need_the_rigid_body(field, value):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_scenario("sim3").replace(**{field: value})


@pytest.mark.parametrize("field, value, allowed", [
    ("plant.dynamics", "quaternion", "paper"), ("plant.tau_m_s", -1.0, "[0, 10]"),
    ("plant.drag_linear_N_s_m", [1.0, 2.0], "3 numbers"),
    ("plant.drag_rotor_N_s2_m", -1.0, ">= 0")])
def test_bad_plant_fields(field, value, allowed):
    with pytest.raises(ConfigError) as e:
        load_scenario("sim3").replace(**{"plant.dynamics": "rigid-body", field: value})
    assert field in str(e.value) and allowed in str(e.value)


def test_dryden_sines_carry_the_spectrum():
    from scipy.integrate import quad

    from adaptquad.simulate import dryden_psd, dryden_sines

    sigma, length, v = (0.8, 0.6, 0.4), (36.6, 36.6, 5.0), 3.0
    amp, om, ph = dryden_sines(sigma, length, v, seed=4)
    for a, axis in enumerate("uvw"):
        # the PSD is one-sided with integral sigma^2 ...
        total = quad(dryden_psd, 0, np.inf, args=(sigma[a], length[a], v, axis), limit=200)[0]
        assert total == pytest.approx(sigma[a] ** 2, rel=1e-9)
        # ... and the sines carry 99.1 % of it (the three decades around V / L)
        assert np.sum(amp[a] ** 2) / 2 == pytest.approx(0.991 * sigma[a] ** 2, rel=1e-3)
    # seeded: the same seed, the same phases; another seed, others
    np.testing.assert_array_equal(dryden_sines(sigma, length, v, seed=4)[2], ph)
    assert not np.allclose(dryden_sines(sigma, length, v, seed=5)[2], ph)


def test_turbulence_through_drag_equals_the_exact_discrete_response():
    """At hover, level, a linear drag k makes v_dot = (k / m)(gust - v) on each axis; the gust
    is held over each 1 ms step, so the exact response is v_{n+1} = e^{-a dt} v_n +
    (1 - e^{-a dt}) g_n with g_n the sum of sines at t_n. RK4's error on e^{-a dt} is
    (a dt)^5 / 120 per step."""
    from adaptquad.simulate import dryden_sines

    k = (0.4, 0.4, 0.6)
    sc = openloop(duration=20.0, **{"plant.drag_linear_N_s_m": list(k),
                                    "plant.turbulence_sigma_m_s": [0.8, 0.6, 0.4],
                                    "plant.turbulence_airspeed_m_s": 3.0,
                                    "plant.turbulence_seed": 11})
    r = simulate(sc)
    assert r.status == "ok"
    amp, om, ph = dryden_sines((0.8, 0.6, 0.4), sc.plant.turbulence_length_m, 3.0, seed=11)
    dt = sc.simulation.dt_s
    t = np.arange(len(r.t)) * dt
    g = np.stack([np.sum(amp[a] * np.sin(om[a] * t[:, None] + ph[a]), axis=1)
                  for a in range(3)], axis=1)
    v = np.zeros_like(g)
    for a in range(3):
        e = math.exp(-k[a] / M * dt)
        for n in range(len(t) - 1):
            v[n + 1, a] = e * v[n, a] + (1 - e) * g[n, a]
    # (measured 3e-14 m/s; the sines' one-step rotations accumulate round-off over 20,000 steps)
    np.testing.assert_allclose(r.states[:, 6:9], v, rtol=0, atol=1e-10)
    assert np.std(r.states[:, 6]) > 0.1  # (the gusts move the vehicle)
    assert np.max(np.abs(r.states[:, 3:6])) < 1e-12  # forces at the centre of mass: no torque
