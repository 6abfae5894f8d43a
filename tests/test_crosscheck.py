"""RotorPy cross-check (``adaptquad.crosscheck``, ``docs/plant-rotorpy.md``).

RotorPy is the optional extra ``adaptquad[crosscheck]``. Without it these tests fail with a
message saying so, unless ADAPTQUAD_NO_CROSSCHECK=1, which skips them.

``newton_euler_reference`` below is an independent scipy integration of the Newton-Euler rigid
body in adaptquad's conventions (rotation-matrix state, body rates, eq. 5 allocation, rotor
gyroscopic term, first-order motor lag); it is meant to be reused against adaptquad's kernel.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from newton_euler import newton_euler_reference, rot_zyx

from adaptquad import crosscheck
from adaptquad.params import load_vehicle

try:
    import rotorpy  # noqa: F401

    ROTORPY_MISSING = None
except ImportError as exc:
    ROTORPY_MISSING = exc

NO_CROSSCHECK = os.environ.get("ADAPTQUAD_NO_CROSSCHECK") == "1"
MISSING_MSG = ('rotorpy is not installed: pip install "adaptquad[crosscheck]" '
               "(or set ADAPTQUAD_NO_CROSSCHECK=1 to skip the RotorPy cross-check)")


@pytest.fixture
def _rotorpy():
    """Fail (or, with ADAPTQUAD_NO_CROSSCHECK=1, skip) a test that needs RotorPy."""
    if ROTORPY_MISSING is not None:
        if NO_CROSSCHECK:
            pytest.skip("rotorpy not installed and ADAPTQUAD_NO_CROSSCHECK=1")
        pytest.fail(f"{MISSING_MSG} [{ROTORPY_MISSING}]", pytrace=False)


needs_rotorpy = pytest.mark.usefixtures("_rotorpy")

VEH = load_vehicle().to_dict()
W_HOVER = math.sqrt(VEH["m"] * VEH["g"] / (4.0 * VEH["b"]))
KEYS = ("m", "Ixx", "Iyy", "Izz", "Jr", "L", "b", "d", "g", "w_min", "w_max")


def _attitude_error(quat_a, quat_b):
    """Rotation angle [rad] between two (n, 4) scalar-first quaternion series (sign-blind)."""
    qa = quat_a / np.linalg.norm(quat_a, axis=1, keepdims=True)
    qb = quat_b / np.linalg.norm(quat_b, axis=1, keepdims=True)
    qb = qb * np.where(np.sum(qa * qb, axis=1, keepdims=True) < 0.0, -1.0, 1.0)
    # |qa - qb| = 2 sin(angle / 4): accurate for small angles, where acos(qa . qb) is not
    return 4.0 * np.arcsin(np.minimum(0.5 * np.linalg.norm(qa - qb, axis=1), 1.0))


def _errors(a, b):
    return {"pos": np.abs(a["pos"] - b["pos"]).max(),
            "vel": np.abs(a["vel"] - b["vel"]).max(),
            "att": _attitude_error(a["quat"], b["quat"]).max(),
            "euler": np.abs(a["euler"] - b["euler"]).max(),
            "body_rates": np.abs(a["body_rates"] - b["body_rates"]).max(),
            "euler_rates": np.abs(a["euler_rates"] - b["euler_rates"]).max(),
            "rotor_speeds": np.abs(a["rotor_speeds"] - b["rotor_speeds"]).max()}


# ------------------------------------------------------------------------------------------------
# Without RotorPy
# ------------------------------------------------------------------------------------------------
def test_import_without_rotorpy():
    """adaptquad.crosscheck imports without RotorPy; its functions raise ImportError then."""
    code = (
        "import sys\n"
        "sys.modules['rotorpy'] = None  # any import of rotorpy now raises ImportError\n"
        "import adaptquad.crosscheck as c\n"
        "p = c.rotorpy_params({k: 1.0 for k in c.VEHICLE_KEYS}, 0.03)  # needs no rotorpy\n"
        "try:\n"
        "    c.rotorpy_multirotor({k: 1.0 for k in c.VEHICLE_KEYS}, 0.03)\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == crosscheck.INSTALL_HINT
    assert 'pip install "adaptquad[crosscheck]"' in crosscheck.INSTALL_HINT


# ------------------------------------------------------------------------------------------------
# Parameters and conversions
# ------------------------------------------------------------------------------------------------
def test_params_mapping():
    p = crosscheck.rotorpy_params(VEH, 0.03)
    assert (p["mass"], p["k_eta"], p["k_m"], p["tau_m"]) == (VEH["m"], VEH["b"], VEH["d"], 0.03)
    assert (p["rotor_speed_min"], p["rotor_speed_max"]) == (VEH["w_min"], VEH["w_max"])
    assert list(p["rotor_pos"]) == ["r1", "r2", "r3", "r4"]
    L = VEH["L"]
    np.testing.assert_array_equal(np.array(list(p["rotor_pos"].values())),
                                  [[L, 0, 0], [0, -L, 0], [-L, 0, 0], [0, L, 0]])
    np.testing.assert_array_equal(p["rotor_directions"], [-1, 1, -1, 1])
    for k in ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap", "motor_noise_std"):
        assert p[k] == 0.0
    assert crosscheck.rotorpy_params(VEH, 0.0)["tau_m"] == math.inf  # instantaneous rotors
    with pytest.raises(ValueError):
        crosscheck.rotorpy_params(VEH, -0.01)


def test_attitude_conversions():
    """Quaternion and body rates from Euler angles against the explicit R = Rz Ry Rx."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        e = rng.uniform([-1.2, -1.2, -3.0], [1.2, 1.2, 3.0])
        ed = rng.normal(size=3)
        x, y, z, w = crosscheck.euler_to_quat(e)
        r_q = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(r_q, rot_zyx(*e), atol=1e-14)
        np.testing.assert_allclose(crosscheck.quat_to_euler([x, y, z, w]), e, atol=1e-12)
        # body rates: S(omega) = R^T R_dot, R_dot by central differences (error ~1e-10)
        h = 1e-6
        r_dot = (rot_zyx(*(e + h * ed)) - rot_zyx(*(e - h * ed))) / (2 * h)
        s = rot_zyx(*e).T @ r_dot
        om = crosscheck.body_rates_from_euler_rates(e, ed)
        np.testing.assert_allclose(om, [s[2, 1], s[0, 2], s[1, 0]], atol=1e-8)
        np.testing.assert_allclose(crosscheck.euler_rates_from_body_rates(e, om), ed,
                                   atol=1e-12)


# ------------------------------------------------------------------------------------------------
# RotorPy flights
# ------------------------------------------------------------------------------------------------
@needs_rotorpy
def test_initial_state_round_trip():
    """A flight of no step returns x0 (angle beyond pi kept by whole turns)."""
    x0 = np.array([1.0, -2.0, 3.0, 0.2, -0.3, 4.0, 0.1, 0.2, -0.3, 0.4, -0.5, 0.6])
    out = crosscheck.fly_rotorpy_open_loop(VEH, lambda t: np.full(4, W_HOVER), 0.0, 0.01, x0,
                                           0.03)
    got = np.concatenate([out["pos"][0], out["euler"][0], out["vel"][0], out["euler_rates"][0]])
    np.testing.assert_allclose(got, x0, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(out["rotor_speeds"][0], np.full(4, W_HOVER))


@needs_rotorpy
def test_hover():
    """From rest at the hover speed on every rotor RotorPy's vehicle stays put for 5 s.

    Bound 1e-9 m: thrust and weight cancel to rounding (4 b w_h^2 = m g to ~1e-16 relative),
    so any drift comes from rounding alone; measured 0.0. It needs the vehicle's g: with
    RotorPy's hard-coded 9.81 m/s^2 it would sink 0.5 * 0.01 * 5^2 = 0.125 m.
    """
    model = crosscheck.rotorpy_multirotor(VEH, 0.03)
    np.testing.assert_array_equal(model.weight, [0.0, 0.0, -VEH["m"] * VEH["g"]])
    out = crosscheck.fly_rotorpy_open_loop(VEH, lambda t: np.full(4, W_HOVER), 5.0, 0.01,
                                           np.zeros(12), 0.03)
    assert out["t"][-1] == pytest.approx(5.0)
    assert np.abs(out["pos"]).max() < 1e-9
    assert np.abs(out["euler"]).max() < 1e-9
    np.testing.assert_allclose(out["rotor_speeds"], W_HOVER, rtol=1e-12)


def _eq6_at_rest(w):
    """Accelerations at rest (angles and rates 0) by eq. 5 and eq. 6: [z_ddot, phi_ddot,
    theta_ddot, psi_ddot]."""
    w2 = np.asarray(w) ** 2
    b, d, L = VEH["b"], VEH["d"], VEH["L"]
    return np.array([b * w2.sum() / VEH["m"] - VEH["g"], b * L * (w2[3] - w2[1]) / VEH["Ixx"],
                     b * L * (w2[2] - w2[0]) / VEH["Iyy"],
                     d * (-w2[0] + w2[1] - w2[2] + w2[3]) / VEH["Izz"]])


@needs_rotorpy
@pytest.mark.parametrize("axis, w", [
    (1, [W_HOVER, W_HOVER - 2.0, W_HOVER, W_HOVER + 2.0]),  # roll: 4 up, 2 down
    (2, [W_HOVER - 2.0, W_HOVER, W_HOVER + 2.0, W_HOVER]),  # pitch: 3 up, 1 down
    # yaw: 2, 4 up, 1, 3 down with the same total thrust
    (3, [math.sqrt(2 * W_HOVER**2 - (W_HOVER + 2.0) ** 2), W_HOVER + 2.0,
         math.sqrt(2 * W_HOVER**2 - (W_HOVER + 2.0) ** 2), W_HOVER + 2.0]),
], ids=["roll", "pitch", "yaw"])
def test_mixing(axis, w):
    """RotorPy's accelerations at t = 0 (its statedot, the right-hand side its step integrates)
    equal eq. 5 / eq. 6: the commanded axis positive, every component to 1e-6 relative (the
    comparison is of two evaluations of the same products; atol 1e-12 for the zero ones)."""
    d = crosscheck.rotorpy_derivative(VEH, np.zeros(12), w, tau_m=0.03)
    pred = _eq6_at_rest(w)
    got = np.array([d["acc"][2], *d["euler_acc"]])
    assert got[axis] > 0.0
    np.testing.assert_allclose(got, pred, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(d["acc"][:2], 0.0, atol=1e-12)
    np.testing.assert_allclose(d["body_acc"], d["euler_acc"], atol=1e-15)  # at rest


@needs_rotorpy
def test_euler_accelerations_against_flight():
    """rotorpy_derivative's Euler-angle and linear accelerations away from rest against
    second-order one-sided differences of a RotorPy flight over 2 x 1e-4 s (rotors held at the
    command, tau_m = 0). Truncation ~h^2 |dddot| ~ 1e-8, integrator error / h ~ 1e-8: 1e-6."""
    x0 = np.array([0.0, 0.0, 0.0, 0.3, -0.4, 0.7, 0.5, -0.2, 0.1, 0.8, -0.6, 1.1])
    w = np.array([W_HOVER - 5.0, W_HOVER + 3.0, W_HOVER + 4.0, W_HOVER - 1.0])
    d = crosscheck.rotorpy_derivative(VEH, x0, w)
    h = 1e-4
    out = crosscheck.fly_rotorpy_open_loop(VEH, lambda t: w, 2 * h, h, x0, 0.0)

    def fd(y):
        return (-3.0 * y[0] + 4.0 * y[1] - y[2]) / (2.0 * h)

    np.testing.assert_allclose(d["euler_acc"], fd(out["euler_rates"]), rtol=0, atol=1e-6)
    np.testing.assert_allclose(d["acc"], fd(out["vel"]), rtol=0, atol=1e-6)


# Open-loop comparison: sinusoids around hover, 5 s, held every 10 ms. Amplitudes of 2-3 rad/s
# at 0.7-1.3 Hz give roll and pitch within +-9 deg; yaw goes from 17 to 32 deg.
T_FINAL, DT, TAU_M = 5.0, 0.01, 0.03
X0 = np.array([0.1, -0.2, 1.0, 0.05, -0.03, 0.3, 0.1, 0.0, -0.05, 0.01, -0.01, 0.05])
AMP = np.array([2.0, 2.5, 2.0, 3.0])
FREQ = np.array([0.7, 1.1, 0.9, 1.3])


def _sine(t):
    return W_HOVER + AMP * np.cos(2.0 * np.pi * FREQ * t)


@pytest.fixture(scope="module")
def sine_flights():
    if ROTORPY_MISSING is not None:
        return None
    out = crosscheck.fly_rotorpy_open_loop(VEH, _sine, T_FINAL, DT, X0, TAU_M)
    ref = newton_euler_reference(VEH, _sine, out["t"], X0, TAU_M, jr=False)
    return out, ref


@needs_rotorpy
def test_open_loop_against_reference(sine_flights):
    """RotorPy against the independent reference without Jr (RotorPy has no rotor gyroscopic
    term), same zero-order hold.

    Measured (RotorPy DOP853 rtol 1e-10 atol 1e-12, reference the same tolerances): position
    8.7e-13 m, velocity 7.1e-13 m/s, attitude 4.5e-14 rad, body rates 1.9e-14 rad/s, Euler
    rates 1.8e-14 rad/s, rotor speeds 8.5e-14 rad/s. The bounds are ~10x those. Tighter
    is not to be had from RotorPy's integrator: its step is one solve_ivp call per 10 ms, and
    DOP853 covers it in a single step whose error estimate is already far below any rtol from
    1e-6 to 1e-12 (the agreement stays 6e-13 - 9e-13 m across that range, and 1.3e-12 m
    against a reference at rtol 1e-13), so what is left is the truncation of that one step in
    two different state representations plus rounding over 500 steps and the quaternion
    renormalised after each; only forcing smaller steps (max_step = 2.5 ms: 1.5e-13 m) or a
    shorter dt would shrink it. RotorPy's RK45 at rtol 1e-10 gives 4.5e-11 m.
    """
    out, ref = sine_flights
    assert np.degrees(np.abs(out["euler"][:, :2]).max()) < 20.0  # small roll and pitch
    err = _errors(out, ref)
    bounds = {"pos": 1e-11, "vel": 1e-11, "att": 1e-12, "euler": 1e-12, "body_rates": 1e-12,
              "euler_rates": 1e-12, "rotor_speeds": 1e-11}
    bad = {k: (err[k], bounds[k]) for k in bounds if not err[k] < bounds[k]}
    assert not bad, f"error above bound: {bad}"


@needs_rotorpy
def test_rotorpy_has_no_rotor_gyroscopic_term(sine_flights):
    """The same flight against the reference with Jr: off by far more than the bounds above
    (measured 0.68 m in position, 0.021 rad in attitude), so the match without Jr is no
    accident and RotorPy leaves the Jr Omega_r torque out."""
    out, _ = sine_flights
    ref_jr = newton_euler_reference(VEH, _sine, out["t"], X0, TAU_M, jr=True)
    err = _errors(out, ref_jr)
    assert err["pos"] > 0.1 and err["att"] > 5e-3


@needs_rotorpy
def test_open_loop_rotorpy_default_integrator(sine_flights):
    """RotorPy's shipped integrator (RK45 with scipy's rtol 1e-3, atol 1e-6): measured position
    4.1e-7 m, attitude 2.6e-8 rad, body rates 3.5e-8 rad/s, rotor speeds 1.3e-6 rad/s against
    the reference; bounds ~3x (small because every 10 ms step restarts the integrator)."""
    _, ref = sine_flights
    out = crosscheck.fly_rotorpy_open_loop(VEH, _sine, T_FINAL, DT, X0, TAU_M,
                                           integrator={"method": "RK45"})
    err = _errors(out, ref)
    bounds = {"pos": 1.5e-6, "att": 1e-7, "body_rates": 1e-7, "rotor_speeds": 5e-6}
    bad = {k: (err[k], bounds[k]) for k in bounds if not err[k] < bounds[k]}
    assert not bad, f"error above bound: {bad}"


@needs_rotorpy
def test_open_loop_instantaneous_rotors():
    """tau_m = 0 (RotorPy gets tau_m = inf and the rotor speeds set to the held command every
    step) against the reference with instantaneous rotors, 1 s. Bounds as for the lagged
    flight (measured 1.7e-15 m, 5.4e-16 rad)."""
    out = crosscheck.fly_rotorpy_open_loop(VEH, _sine, 1.0, DT, X0, 0.0)
    ref = newton_euler_reference(VEH, _sine, out["t"], X0, 0.0, jr=False)
    err = _errors(out, ref)
    assert err["pos"] < 1e-11 and err["att"] < 1e-12 and err["body_rates"] < 1e-12
    np.testing.assert_array_equal(out["rotor_speeds"], ref["rotor_speeds"])


@needs_rotorpy
def test_adaptquad_rigid_body_against_rotorpy():
    """adaptquad's rigid-body plant (the compiled kernel, open loop) against RotorPy's vehicle:
    the same rotor-speed program held over 10 ms, the same 30 ms rotor lag, Jr = 0 (RotorPy has
    no gyroscopic term), aerodynamics off, 5 s from a moving, tilted start.

    The kernel integrates by RK4 at 1 ms; RotorPy's step is DOP853 at rtol 1e-10. Measured:
    position 4.5e-10 m, velocity 3.5e-10 m/s, Euler angles 2.7e-11 rad, Euler rates 1.6e-10
    rad/s, rotor speeds 7.3e-9 rad/s (RK4's error on the lag after each command step). The
    bounds are ~10x those."""
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import simulate

    amp, freq = np.array([2.0, 2.5, 2.0, 3.0]), np.array([0.7, 1.1, 0.9, 1.3])

    def program(t):  # starts at hover, where both simulators start their rotors
        return W_HOVER + amp * np.sin(2.0 * np.pi * freq * t)

    sc = load_scenario("hover").replace(**{
        "controller.kind": "openloop", "observer.enabled": False,
        "disturbance.enabled": False, "plant.dynamics": "rigid-body", "plant.tau_m_s": TAU_M,
        "vehicle.Jr": 0.0, "simulation.duration_s": T_FINAL,
        "simulation.control_period_s": DT, "simulation.record_every": 1,
        "initial.position_m": list(X0[0:3]), "initial.attitude_deg": list(np.degrees(X0[3:6])),
        "initial.velocity_m_s": list(X0[6:9]),
        "initial.rates_deg_s": list(np.degrees(X0[9:12])),
        "openloop.base_rad_s": [W_HOVER] * 4, "openloop.amplitude_rad_s": list(amp),
        "openloop.omega_rad_s": list(2.0 * np.pi * freq), "openloop.phase_rad": [0.0] * 4})
    r = simulate(sc)
    assert r.status == "ok"
    veh = dict(VEH, Jr=0.0)
    out = crosscheck.fly_rotorpy_open_loop(veh, program, T_FINAL, DT, X0, TAU_M)
    n = min(len(r.t), len(out["t"]))
    np.testing.assert_allclose(r.t[:n], out["t"][:n], rtol=0, atol=1e-12)
    assert n >= 500
    err = {"pos": np.abs(r.states[:n, 0:3] - out["pos"][:n]).max(),
           "vel": np.abs(r.states[:n, 6:9] - out["vel"][:n]).max(),
           "euler": np.abs(r.states[:n, 3:6] - out["euler"][:n]).max(),
           "euler_rates": np.abs(r.states[:n, 9:12] - out["euler_rates"][:n]).max(),
           "rotor_speeds": np.abs(r.w_app[:n] - out["rotor_speeds"][:n]).max()}
    bounds = {"pos": 5e-9, "vel": 4e-9, "euler": 3e-10, "euler_rates": 2e-9, "rotor_speeds": 8e-8}
    bad = {k: (err[k], bounds[k]) for k in bounds if not err[k] < bounds[k]}
    assert not bad, f"error above bound: {bad}"


@needs_rotorpy
def test_paper_controller_flies_rotorpy_like_adaptquad():
    """Closed loop: the paper's adaptive controller (the independent numpy law of
    adaptquad.reference_model) flying RotorPy's vehicle (its own right-hand side and motor lag,
    DOP853) against the compiled kernel flying adaptquad's rigid body, on sim3 without the
    disturbance and the observer (RotorPy has no disturbance input) and with Jr = 0.

    Measured over 5 s: 2.2e-8 m/s (z_dot), 8.6e-9 m (z), 4e-10 rad (angles), 2e-9 rad/s;
    over the 3 s flown here, less. Both integrate the adaptive estimates with the vehicle's
    state at every stage; what is left is RK4's error at 1 ms. The bounds are ~10x."""
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import simulate

    sc = load_scenario("sim3").replace(**{
        "observer.enabled": False, "disturbance.enabled": False, "plant.dynamics": "rigid-body",
        "plant.tau_m_s": TAU_M, "vehicle.Jr": 0.0, "simulation.duration_s": 3.0})
    r = simulate(sc)
    assert r.status == "ok"
    out = crosscheck.fly_rotorpy_closed_loop(sc)
    n = min(len(r.t), len(out["t"]))
    assert n >= 3000
    np.testing.assert_allclose(r.t[:n], out["t"][:n], rtol=0, atol=1e-12)
    d = np.abs(r.states[:n] - out["states"][:n]).max(axis=0)
    assert np.max(np.abs(r.states[:n, 2] - r.states[0, 2])) > 0.5  # (z climbs to its set point)
    assert np.all(d[[2, 8]] < 2e-7), d  # z, z_dot
    assert np.all(d[3:6] < 5e-9), d  # angles
    assert np.all(d[9:12] < 3e-8), d  # their rates
    assert np.all(d[[0, 1, 6, 7]] < 3e-7), d  # x, y drift (not controlled)


# max |kernel - RotorPy| bounds on figure8 per controller: position, angles, velocity, rates
FIGURE8_BOUNDS = {"adaptive": (5e-8, 6e-8, 1.2e-7, 1.5e-6), "pid": (1e-9, 1.5e-9, 2.5e-9, 2.5e-8)}


@needs_rotorpy
@pytest.mark.parametrize("kind", sorted(FIGURE8_BOUNDS))
def test_figure8_tracking_flies_rotorpy_like_adaptquad(kind):
    """Closed loop in 3-D: figure8's outer loop and command filter (the numpy twin,
    adaptquad.reference_model.OuterLoop) and the paper's adaptive controller (or the PID
    baseline) flying RotorPy's
    vehicle, against the compiled kernel (its ``tracking`` part) flying adaptquad's rigid body:
    figure8 with what RotorPy does not model switched off (drag, wind, turbulence, sensors, the
    disturbance, the observer, Jr), its 30 ms rotor lag kept, 3 s from the figure's centre
    (x sweeps 2.1 m, roll and pitch reach 14 and 15 deg).

    Measured (kernel RK4 at 1 ms, RotorPy DOP853 at rtol 1e-10, control at 1 ms in both):
    position 1.6e-8 m, angles 2.0e-8 rad, velocity 3.9e-8 m/s, angle rates 4.7e-7 rad/s; with
    the kernel's step halved to 0.5 ms (same 1 ms control) 1.0e-9, 1.2e-9, 2.4e-9 and 2.9e-8,
    and at 0.25 ms 1.8e-9 for the rates: 16x per halving, RK4's fourth order, so what is left
    is the kernel's integration error. PID (its default gains), 1 ms: 2.3e-10 m, 4.1e-10 rad,
    7.3e-10 m/s, 7.0e-9 rad/s, 16x less per halving too. The bounds (FIGURE8_BOUNDS) are ~3x
    the 1 ms figures, and the halving must shrink every state's difference by more than 8x."""
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import simulate

    sc = load_scenario("figure8")
    off = {f"plant.{f}": 0.0 for f in (
        "drag_rotor_N_s2_m", "sensor_position_noise_m", "sensor_velocity_noise_m_s",
        "sensor_angle_noise_rad", "sensor_rate_noise_rad_s")}
    sc = sc.replace(**off, **{
        "plant.drag_linear_N_s_m": [0.0] * 3, "plant.wind_m_s": [0.0] * 3,
        "plant.turbulence_sigma_m_s": [0.0] * 3, "plant.sensor_delay_samples": 0,
        "observer.enabled": False, "disturbance.enabled": False, "vehicle.Jr": 0.0,
        "simulation.duration_s": 3.0, "controller.kind": kind})
    assert not sc.plant.sensors_on and sc.plant.tau_m_s == TAU_M
    out = crosscheck.fly_rotorpy_closed_loop(sc)
    diffs = []
    for dt in (1e-3, 5e-4):
        r = simulate(sc.replace(**{"simulation.dt_s": dt}))
        assert r.status == "ok"
        n = min(len(r.t), len(out["t"]))
        assert n >= 3000
        np.testing.assert_allclose(r.t[:n], out["t"][:n], rtol=0, atol=1e-12)
        diffs.append(np.abs(r.states[:n] - out["states"][:n]).max(axis=0))
    # the figure is being flown: x sweeps more than a metre, roll and pitch are both used
    assert np.ptp(out["states"][:, 0]) > 1.0
    assert np.abs(out["states"][:, 3]).max() > 0.1 and np.abs(out["states"][:, 4]).max() > 0.1
    d = diffs[0]
    b_pos, b_ang, b_vel, b_rate = FIGURE8_BOUNDS[kind]
    assert np.all(d[0:3] < b_pos), d  # position
    assert np.all(d[3:6] < b_ang), d  # angles
    assert np.all(d[6:9] < b_vel), d  # velocity
    assert np.all(d[9:12] < b_rate), d  # angle rates
    assert np.all(diffs[1] < d / 8.0), (d, diffs[1])  # the kernel's RK4 error, fourth order
