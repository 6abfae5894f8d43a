"""Sensors of the rigid-body plant (``plant.sensor_*``, adaptquad.kernels.rigid.measure): the
measurement the controller sees is the truth plus a bias plus seeded white noise, whole control
periods late; the index and the plant keep the truth."""

import math

import numpy as np
import pytest

from adaptquad.errors import ConfigError
from adaptquad.kernels import names as K
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate

_M64 = (1 << 64) - 1


def _mix(x):
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


def normals(seed, k):
    """The 12 standard normals of control sample k: an independent twin of
    ``rigid.sensor_normals`` in Python integers (splitmix64's finaliser, Box-Muller)."""
    s = _mix((seed * 0x9E3779B97F4A7C15 + 1) & _M64)
    out = []
    for j in range(6):
        c = k * 16 + 2 * j
        h1, h2 = _mix(s ^ _mix(c)), _mix(s ^ _mix(c + 1))
        u1 = ((h1 >> 11) + 1.0) * 2.0 ** -53
        u2 = (h2 >> 11) * 2.0 ** -53
        r = math.sqrt(-2.0 * math.log(u1))
        out += [r * math.cos(2 * math.pi * u2), r * math.sin(2 * math.pi * u2)]
    return np.array(out)


def sim3_rigid(duration=4.0, **over):
    return load_scenario("sim3").replace(**{"plant.dynamics": "rigid-body",
                                            "simulation.duration_s": duration, **over})


NOISE = {"plant.sensor_position_noise_m": 0.02, "plant.sensor_angle_noise_rad": 0.004,
         "plant.sensor_velocity_noise_m_s": 0.05, "plant.sensor_rate_noise_rad_s": 0.01}
STD = np.repeat([0.02, 0.004, 0.05, 0.01], 3)


def test_measurement_is_truth_plus_bias_plus_the_seeded_noise_delayed():
    d, seed = 3, 11
    bias = {"plant.sensor_position_bias_m": [0.1, -0.2, 0.05],
            "plant.sensor_rate_bias_rad_s": [0.01, 0.0, -0.02]}
    r = simulate(sim3_rigid(2.0, **NOISE, **bias, **{"plant.sensor_delay_samples": d,
                                                     "plant.sensor_seed": seed}))
    assert r.status == "ok" and r.measured.shape == r.states.shape
    assert r.control_period_s == pytest.approx(r.t[1] - r.t[0])  # one record per sample
    b = np.zeros(12)
    b[:3], b[9:] = [0.1, -0.2, 0.05], [0.01, 0.0, -0.02]
    n = len(r.t)
    for k in (0, 1, d - 1, d, d + 1, n // 2, n - 1):
        kd = max(k - d, 0)  # before d samples exist: the first measurement
        expect = r.states[kd] + b + STD * normals(seed, kd)
        np.testing.assert_allclose(r.measured[k], expect, rtol=1e-13, atol=1e-15)


def test_noise_statistics():
    r = simulate(sim3_rigid(4.0, **NOISE, **{"plant.sensor_seed": 5}))
    z = (r.measured - r.states) / STD  # standard normal, independent over samples and rows
    n = z.shape[0]  # 4000 samples per row
    se = 1 / math.sqrt(n)
    assert np.all(np.abs(z.mean(axis=0)) < 4.5 * se)
    assert np.all(np.abs(z.std(axis=0) - 1) < 4.5 * se / math.sqrt(2))
    lag1 = np.array([np.corrcoef(z[1:, i], z[:-1, i])[0, 1] for i in range(12)])
    assert np.all(np.abs(lag1) < 4.5 * se)
    cross = np.corrcoef(z.T)[np.triu_indices(12, 1)]
    assert np.all(np.abs(cross) < 4.5 * se)
    # the seed decides the noise, bit for bit
    again = simulate(sim3_rigid(4.0, **NOISE, **{"plant.sensor_seed": 5}))
    other = simulate(sim3_rigid(4.0, **NOISE, **{"plant.sensor_seed": 6}))
    assert np.array_equal(again.measured, r.measured) and np.array_equal(again.states, r.states)
    assert not np.array_equal(other.measured - other.states, r.measured - r.states)


def test_pure_delay_shifts_the_measurement():
    d = 5
    r = simulate(sim3_rigid(1.0, **{"plant.sensor_delay_samples": d}))
    np.testing.assert_array_equal(r.measured[d:], r.states[:-d])
    np.testing.assert_array_equal(r.measured[:d], np.repeat(r.states[:1], d, axis=0))


def test_controller_regulates_the_measurement_and_the_index_scores_the_truth():
    bz = 0.1
    a = simulate(sim3_rigid(12.0))
    b = simulate(sim3_rigid(12.0, **{"plant.sensor_position_bias_m": [0.0, 0.0, bz]}))
    assert a.status == b.status == "ok"
    # the loop keeps the measured z at z_d, so the true z settles bz below a's
    # (measured: 4.8e-4 m over the last 2 s)
    late = a.t >= 10.0
    np.testing.assert_allclose(b.states[late, 2] - a.states[late, 2], -bz, atol=1e-3)
    np.testing.assert_allclose(b.measured[late, 2] - a.states[late, 2], 0.0, atol=1e-3)
    # the index sees the true error
    e_end = b.states[-1, 2] - b.reference[-1, 0]
    assert b.summary.raw[0, K.S_FINAL_ERR] == pytest.approx(e_end, rel=1e-12)
    assert abs(e_end + bz) < 1e-3


def test_sensors_off_leave_the_flight_unchanged():
    a = simulate(sim3_rigid(2.0))
    b = simulate(sim3_rigid(2.0, **{"plant.sensor_seed": 3}))  # a seed alone switches nothing on
    assert a.measured is None and b.measured is None
    assert np.array_equal(a.states, b.states)


def test_a_block_mixing_lanes_with_and_without_sensors():
    """Whether a lane's controller sees the measurement is decided per lane (``rigid.measure``,
    ``sense_in``, ``sense_out``), not per block of 8: in a batch alternating sensor and truth
    flights (so every block mixes them), each flight's summary equals that of a batch of its
    kind alone."""
    from adaptquad.simulate import build_params, simulate_batch

    clean = sim3_rigid(2.0)
    noisy = sim3_rigid(2.0, **NOISE, **{"plant.sensor_delay_samples": 1})
    pc, pn = build_params(clean), build_params(noisy)
    mixed = np.array([pc if i % 2 else pn for i in range(16)])
    got = simulate_batch(mixed, clean).raw
    alone_c = simulate_batch(np.tile(pc, (8, 1)), clean).raw
    alone_n = simulate_batch(np.tile(pn, (8, 1)), noisy).raw
    assert np.array_equal(got[1::2], alone_c, equal_nan=True)
    assert np.array_equal(got[0::2], alone_n, equal_nan=True)
    assert not np.array_equal(alone_c[0], alone_n[0])  # (the sensors change the flight)


@pytest.mark.parametrize("field, value", [("plant.sensor_angle_noise_rad", 0.01),
                                          ("plant.sensor_rate_bias_rad_s", [0.0, 0.01, 0.0]),
                                          ("plant.sensor_delay_samples", 1)])
def test_sensors_need_the_rigid_body(field, value):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_scenario("sim3").replace(**{field: value})


@pytest.mark.parametrize("field, value, allowed", [
    ("plant.sensor_position_noise_m", -0.1, ">= 0"),
    ("plant.sensor_angle_bias_rad", [0.1], "3 numbers"),
    ("plant.sensor_delay_samples", 9, "[0, 8]"),
    ("plant.sensor_delay_samples", 1.5, "integer"),
    ("plant.sensor_seed", -1, "integer")])
def test_bad_sensor_fields(field, value, allowed):
    with pytest.raises(ConfigError) as e:
        sim3_rigid(**{field: value})
    assert field in str(e.value) and allowed in str(e.value)


def test_each_monte_carlo_sample_gets_its_own_noise_and_gusts():
    from adaptquad.kernels import rigid as KR
    from adaptquad.simulate import build_params
    from adaptquad.uncertainty import sample_rows

    sc = load_scenario("figure8").replace(**{"uncertainty.m": "uniform(0.9, 1.1)",
                                             "uncertainty.seed": 3})
    P, _ = sample_rows(sc, range(200))
    seeds = P[:, KR.P_SENS_SEED]
    assert len(set(seeds)) == 200 and np.all(seeds == np.floor(seeds)) and seeds.max() < 2 ** 53
    gust = P[:, KR.P_GUST_S0:KR.P_GUST_S0 + 3 * KR.N_GUST]
    assert len({tuple(g) for g in gust}) == 200
    # the same spectrum in every sample: only the phases differ
    base = build_params(sc)
    np.testing.assert_array_equal(P[:, KR.P_GUST_AMP], base[KR.P_GUST_AMP])
    c0 = P[:, KR.P_GUST_C0:KR.P_GUST_C0 + 3 * KR.N_GUST]
    np.testing.assert_allclose(gust ** 2 + c0 ** 2, 1.0, rtol=1e-15)
    again, _ = sample_rows(sc, [7, 3])  # a sample's signals depend on its index, not on the set
    np.testing.assert_array_equal(again[:, KR.P_SENS_SEED], seeds[[7, 3]])
    np.testing.assert_array_equal(again[:, KR.P_GUST_S0], P[[7, 3], KR.P_GUST_S0])


def test_result_folder_carries_the_measurement(tmp_path):
    from adaptquad.results import write_flight

    r = simulate(sim3_rigid(0.2, **NOISE))
    d = write_flight(r, tmp_path / "f", command=["x"])
    header = (d / "trajectory.csv").read_text().splitlines()[0].split(",")
    cols = [header.index(c) for c in ("x_meas_m", "phi_meas_rad", "vz_meas_m_s",
                                      "psi_dot_meas_rad_s")]
    table = np.loadtxt(d / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, cols], r.measured[:, [0, 3, 8, 11]], rtol=1e-9)
    np.testing.assert_array_equal(np.load(d / "trajectory.npz")["measured"], r.measured)
