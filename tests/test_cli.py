"""The command line through ``main([...])``: promised files, exit codes, one-line errors."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest

from adaptquad import __version__
from adaptquad.cli import main
from adaptquad.errors import ResultExistsError
from adaptquad.scenario import load_scenario

FAST = ["--set", "simulation.duration_s=1.0"]
FLIGHT_FILES = ("scenario.toml", "metrics.json", "trajectory.csv", "trajectory.npz",
                "provenance.json")


def _err_lines(capsys) -> tuple[str, list[str]]:
    cap = capsys.readouterr()
    return cap.out, [ln for ln in cap.err.splitlines() if ln.strip()]


def _check_flight_folder(d):
    for name in FLIGHT_FILES:
        assert (d / name).is_file(), name
    assert not list(d.glob(".*.tmp")), "temporary files left behind"
    m = json.loads((d / "metrics.json").read_text())
    for key in ("status", "status_message", "duration_s", "outputs", "rotors", "cost",
                "estimates_final"):
        assert key in m
    assert set(m["outputs"]) == {"z", "phi", "theta", "psi"}
    for k in ("sivcl", "sst", "slrs", "total"):
        assert k in m["cost"]
    header = (d / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in ("t_s", "x_m", "z_m", "phi_rad", "psi_rad", "w1_cmd_rad_s", "w4_app_rad_s"):
        assert col in header
    table = np.loadtxt(d / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    assert table.shape[1] == len(header)
    with np.load(d / "trajectory.npz") as z:
        for k in ("t", "states", "w_cmd", "w_app", "estimates", "reference", "disturbance"):
            assert k in z.files
        assert z["t"].shape[0] == table.shape[0]
        assert z["states"].shape == (table.shape[0], 12)
    p = json.loads((d / "provenance.json").read_text())
    for key in ("version", "python", "numpy", "numba", "command", "scenario", "seed",
                "started", "finished", "hostname", "cpu"):
        assert key in p
    assert p["version"] == __version__
    return m


# ------------------------------------------------------------------------------ basics
def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"adaptquad {__version__}"


@pytest.mark.parametrize("cmd", [[], ["scenarios"], ["simulate"], ["tune"], ["reproduce"],
                                 ["bench"]])
def test_help(cmd, capsys):
    assert main([*cmd, "--help"]) == 0
    assert "usage:" in capsys.readouterr().out


def test_scenarios(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [ln.split()[0] for ln in lines]
    for n in ("hover", "sim1", "sim2", "sim3"):
        assert n in names
    assert all(len(ln.split(None, 1)) == 2 for ln in lines)  # name and description


def test_no_command_is_a_usage_error(capsys):
    assert main([]) == 2
    _, err = _err_lines(capsys)
    assert len(err) == 1 and err[0].startswith("adaptquad: error:")


# ------------------------------------------------------------------------------ simulate
def test_simulate_hover_writes_the_folder(tmp_path, capsys):
    out = tmp_path / "hover"
    assert main(["simulate", "hover", *FAST, "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert len(stdout.splitlines()) == 1
    assert "ok" in stdout and "J (tracking) = " in stdout and "max |e|" in stdout
    m = _check_flight_folder(out)
    assert m["status"] == "ok"
    sc = load_scenario(out / "scenario.toml")  # the resolved scenario round-trips
    assert sc.name == "hover" and sc.simulation.duration_s == 1.0
    prov = json.loads((out / "provenance.json").read_text())
    assert "simulation.duration_s=1.0" in prov["command"]


def test_simulate_default_out_dir(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "hover", *FAST]) == 0
    _check_flight_folder(tmp_path / "adaptquad-out" / "hover")


def test_simulate_sim2_variants(tmp_path, capsys):
    out = tmp_path / "sim2"
    assert main(["simulate", "sim2", *FAST, "--out", str(out)]) == 0
    stdout = capsys.readouterr().out.splitlines()
    assert len(stdout) == 2
    on = _check_flight_folder(out / "observer-on")
    off = _check_flight_folder(out / "observer-off")
    assert on["status"] == off["status"] == "ok"
    assert load_scenario(out / "observer-on" / "scenario.toml").observer.enabled is True
    assert load_scenario(out / "observer-off" / "scenario.toml").observer.enabled is False
    assert load_scenario(out / "observer-on" / "scenario.toml").variants == ()


def test_simulate_one_variant(tmp_path, capsys):
    out = tmp_path / "sim2"
    assert main(["simulate", "sim2", *FAST, "--variant", "observer-off", "--out", str(out)]) == 0
    assert (out / "observer-off" / "metrics.json").is_file()
    assert not (out / "observer-on").exists()


def test_simulate_from_file(tmp_path, capsys):
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\n[simulation]\nduration_s = 0.5\n[gains]\nlambda = 1.5\n')
    out = tmp_path / "o"
    assert main(["simulate", str(f), "--out", str(out)]) == 0
    _check_flight_folder(out)
    assert load_scenario(out / "scenario.toml").gains.lambda_ == (1.5,) * 4


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "hover", *FAST, "--out", str(out)]) == 0
    before = (out / "metrics.json").read_text()
    capsys.readouterr()
    assert main(["simulate", "hover", *FAST, "--set", "gains.lambda=3", "--out", str(out)]) == 2
    _, err = _err_lines(capsys)
    assert len(err) == 1 and "--force" in err[0] and err[0].startswith("adaptquad: error:")
    assert (out / "metrics.json").read_text() == before  # untouched
    assert main(["simulate", "hover", *FAST, "--set", "gains.lambda=3", "--out", str(out),
                 "--force"]) == 0
    assert load_scenario(out / "scenario.toml").gains.lambda_ == (3.0,) * 4


def test_existing_variant_output_needs_force(tmp_path, capsys):
    out = tmp_path / "s2"
    assert main(["simulate", "sim2", *FAST, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["simulate", "sim2", *FAST, "--out", str(out)]) == 2
    _, err = _err_lines(capsys)
    assert len(err) == 1 and "--force" in err[0]


def test_diverging_flight_is_a_result(tmp_path, capsys):
    # with the rotor limits on, saturation keeps even k_d = 1e6 flying; without them it diverges
    out = tmp_path / "div"
    rc = main(["simulate", "hover", *FAST, "--set", "gains.k_d=1e6", "--set",
               "rotors.limits=false", "--out", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "diverged" in stdout and "t = " in stdout
    m = _check_flight_folder(out)
    assert m["status"] == "diverged"


def test_quiet_prints_nothing_on_stdout(tmp_path, capsys):
    assert main(["--quiet", "simulate", "hover", *FAST, "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().out == ""
    assert main(["simulate", "hover", *FAST, "--out", str(tmp_path / "b"), "-q"]) == 0
    assert capsys.readouterr().out == ""
    assert main(["-q", "scenarios"]) == 0
    assert capsys.readouterr().out == ""


def test_keyboard_interrupt_returns_130(tmp_path, monkeypatch, capsys):
    import importlib

    sim_mod = importlib.import_module("adaptquad.simulate")  # the attribute is the function

    def boom(sc, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim_mod, "simulate", boom)
    assert main(["simulate", "hover", *FAST, "--out", str(tmp_path / "o")]) == 130
    _, err = _err_lines(capsys)
    assert len(err) == 1 and "interrupted" in err[0]


# ------------------------------------------------------------------------------ bad input
BAD_SETS = [
    # (overrides, field named in the message)
    (["foo.bar=1"], "foo.bar"),                              # unknown section
    (["gains.foo=1"], "gains.foo"),                          # unknown key via --set
    (["vehicle.foo=1"], "vehicle.foo"),                      # unknown vehicle key
    (["gains.lambda=abc"], "gains.lambda"),                  # wrong type (bare word)
    (['simulation.duration_s="ten"'], "simulation.duration_s"),  # string for a number
    (["observer.enabled=1"], "observer.enabled"),            # number for a boolean
    (["gains.k_d=nan"], "gains.k_d"),                        # NaN
    (["gains.k_d=inf"], "gains.k_d"),                        # infinity
    (["gains.lambda=-inf"], "gains.lambda"),                 # -infinity
    (["vehicle.m=-1"], "vehicle.m"),                         # non-positive mass
    (["vehicle.m=0"], "vehicle.m"),
    (["vehicle.Ixx=0"], "vehicle.Ixx"),                      # non-positive inertia
    (["vehicle.Izz=-1e-3"], "vehicle.Izz"),
    (["gains.gamma1=0"], "gains.gamma1"),                    # non-positive gain
    (["gains.k_d=[1, 1, -1, 1]"], "gains.k_d"),
    (["gains.lambda=[1, 2]"], "gains.lambda"),               # wrong length
    (["vehicle.w_max=0"], "vehicle.w_max"),                  # rotor limits max <= min
    (["vehicle.w_min=300"], "w_min"),                        # min above max
    (["vehicle.w_max=100"], "vehicle.w_max"),                # cannot hover within its limits
    (["simulation.control_period_s=0.0015"], "simulation.control_period_s"),
    (["simulation.duration_s=-1"], "simulation.duration_s"),  # negative duration
    (["simulation.duration_s=0"], "simulation.duration_s"),
    (["simulation.dt_s=0"], "simulation.dt_s"),
    (["initial.attitude_deg=[95, 0, 0]"], "initial.attitude_deg"),
    (["observer.structure=\"fancy\""], "observer.structure"),
    (["gains.lambda"], "--set"),                             # no '='
]


@pytest.mark.parametrize(("sets", "field"), BAD_SETS, ids=[s[0][0] for s in BAD_SETS])
def test_bad_set_returns_2_with_one_line(sets, field, tmp_path, capsys):
    argv = ["simulate", "hover", "--out", str(tmp_path / "o")]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 2
    out, err = _err_lines(capsys)
    assert out == ""
    assert len(err) == 1, err
    assert err[0].startswith("adaptquad: error: ")
    assert field in err[0]
    assert "Traceback" not in err[0]
    assert not (tmp_path / "o").exists()  # nothing written


def _one_error(capsys, *needles):
    _, err = _err_lines(capsys)
    assert len(err) == 1, err
    assert err[0].startswith("adaptquad: error: ")
    for n in needles:
        assert n in err[0], err[0]


def test_missing_scenario_file(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.toml")]) == 2
    _one_error(capsys, "scenario", "nope.toml")


def test_toml_syntax_error(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[gains\nlambda = = 1\n")
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    _one_error(capsys, "TOML syntax error", "bad.toml")


def test_unknown_key_in_file(tmp_path, capsys):
    f = tmp_path / "unk.toml"
    f.write_text("[gains]\nlambda = 1.0\nlamda = 2.0\n")
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    _one_error(capsys, "gains.lamda", "unknown key")


def test_unknown_section_in_file(tmp_path, capsys):
    f = tmp_path / "unk.toml"
    f.write_text("[gainz]\nlambda = 1.0\n")
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    _one_error(capsys, "gainz")


def test_wrong_type_in_file(tmp_path, capsys):
    f = tmp_path / "t.toml"
    f.write_text('[vehicle]\nm = "heavy"\n')
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    _one_error(capsys, "vehicle.m")


def test_unknown_subcommand(capsys):
    assert main(["fly", "hover"]) == 2
    _one_error(capsys)


def test_bad_int_flag(capsys):
    assert main(["tune", "sim3", "--particles", "many"]) == 2
    _one_error(capsys, "--particles")


def test_workers_and_dask_are_exclusive(capsys):
    assert main(["tune", "sim3", "--workers", "2", "--dask", "tcp://x:8786"]) == 2
    _one_error(capsys, "--dask")


@pytest.mark.parametrize(("argv", "field"), [
    (["--set", "tuning.upper=[0,0,0]"], "tuning.upper"),        # empty box
    (["--set", "tuning.lower=[600,0,0]"], "tuning.upper"),      # inverted box
    (["--set", "tuning.upper=[1,2]"], "tuning.upper"),          # wrong length
    (["--set", "tuning.lower=[-1,0,0]"], "tuning.lower"),       # negative gains
    (["--particles", "0"], "tuning.particles"),
    (["--subregions", "0"], "tuning.subregions"),
    (["--iterations", "-1"], "tuning.iterations"),
    (["--set", "tuning.parameters=[\"lambda\", \"nope\"]"], "tuning.parameters"),
    (["--workers", "0"], "--workers"),
])
def test_tune_bad_input(argv, field, tmp_path, capsys):
    assert main(["tune", "sim3", *argv, "--out", str(tmp_path / "t")]) == 2
    _one_error(capsys, field)


def test_bench_bad_flights(capsys):
    assert main(["bench", "--flights", "0"]) == 2
    _one_error(capsys, "--flights")


# ------------------------------------------------------------------------------ results.py
def test_write_flight_refuses_to_overwrite_and_writes_figures(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from adaptquad.results import write_flight
    from adaptquad.scenario import apply_overrides
    from adaptquad.simulate import simulate

    def standard_figures(result):
        fig = Figure()
        fig.add_subplot().plot(result.t, result.outputs[:, 0])
        return {"altitude": fig}

    monkeypatch.setitem(sys.modules, "adaptquad.plots",
                        types.SimpleNamespace(standard_figures=standard_figures))
    sc = apply_overrides(load_scenario("hover"), {"simulation.duration_s": 0.2})
    r = simulate(sc)
    d = write_flight(r, tmp_path / "f", command=["x"])
    assert (d / "altitude.png").read_bytes()[:4] == b"\x89PNG"
    _check_flight_folder(d)
    with pytest.raises(ResultExistsError, match="--force"):
        write_flight(r, d)
    write_flight(r, d, force=True)


# --------------------------------------------------------------- tune / reproduce / bench
TINY_TUNE = ["--set", "simulation.duration_s=0.5", "--subregions", "1", "--particles", "2",
             "--iterations", "1", "--seed", "3"]


def test_tune_writes_result_and_resumes(tmp_path, capsys):
    out = tmp_path / "tune"
    assert main(["tune", "sim3", *TINY_TUNE, "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "best J" in stdout
    res = json.loads((out / "result.json").read_text())
    assert set(res["best_gains"]) == {"lambda", "gamma1", "k_d"}
    assert (out / "provenance.json").is_file()
    # same spec again: resumes (everything finished -> same result), no --force needed
    assert main(["tune", "sim3", *TINY_TUNE, "--out", str(out)]) == 0
    assert json.loads((out / "result.json").read_text()) == res
    capsys.readouterr()
    # a different spec in the same folder needs --force
    other = [a if a != "3" else "4" for a in TINY_TUNE]
    assert main(["tune", "sim3", *other, "--out", str(out)]) == 2
    _one_error(capsys, "--force")
    assert main(["tune", "sim3", *other, "--out", str(out), "--force"]) == 0
    assert json.loads((out / "result.json").read_text())["seed"] == 4


def test_tune_passes_settings(tmp_path, monkeypatch, capsys):
    import adaptquad.objective

    seen = {}

    class Res:
        best_gains = {"lambda": 1.0}
        best_cost = 2.0

        def to_json_dict(self):
            return {"best_gains": self.best_gains, "best_cost": self.best_cost}

    def fake(sc, out_dir, workers=None, dask=None, progress=None, force=False):
        seen.update(sc=sc, out_dir=out_dir, workers=workers, dask=dask, force=force,
                    progress=progress)
        return Res()

    monkeypatch.setattr(adaptquad.objective, "tune_scenario", fake)
    out = tmp_path / "t"
    assert main(["tune", "sim3", "--subregions", "2", "--particles", "3", "--iterations", "4",
                 "--seed", "5", "--workers", "2", "--out", str(out), "--force"]) == 0
    t = seen["sc"].tuning
    assert (t.subregions, t.particles, t.iterations, t.seed) == (2, 3, 4, 5)
    assert seen["workers"] == 2 and seen["dask"] is None and seen["force"] is True
    assert seen["progress"] is None  # stderr is not a terminal under pytest
    assert json.loads((out / "result.json").read_text())["best_cost"] == 2.0


def test_reproduce_wiring(tmp_path, monkeypatch, capsys):
    import adaptquad.report

    seen = {}

    def fake(out_dir, quick=False, progress=True, force=False):
        seen.update(out_dir=out_dir, quick=quick, progress=progress, force=force)
        return out_dir

    monkeypatch.setattr(adaptquad.report, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--quick"]) == 0
    assert seen == {"out_dir": tmp_path / "r", "quick": True, "progress": False, "force": False}
    assert str(tmp_path / "r") in capsys.readouterr().out
    monkeypatch.chdir(tmp_path)
    assert main(["-q", "reproduce", "--force"]) == 0
    assert str(seen["out_dir"]) == "reproduction" and seen["force"] is True
    assert capsys.readouterr().out == ""


def test_reproduce_existing_needs_force(tmp_path, monkeypatch, capsys):
    import adaptquad.report

    def fake(out_dir, quick=False, progress=True, force=False):
        raise ResultExistsError(f"{out_dir} already holds a reproduction; pass --force")

    monkeypatch.setattr(adaptquad.report, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path / "r")]) == 2
    _one_error(capsys, "--force")


@pytest.mark.parametrize("trig", ["libm", "auto"])
def test_bench_json(capsys, trig):
    assert main(["bench", "--flights", "4", "--json", "--trig", trig]) == 0
    data = json.loads(capsys.readouterr().out)
    assert isinstance(data, dict) and data
    # the trig flown: "auto" is the angle sum on sim3's eq. 6
    assert data["trig"] == {"auto": "angle-sum"}.get(trig, trig)
    # the baseline and the agreement check fly adaptquad.reference_model
    assert data["agreement_ok"] and data["max_abs_state_diff"] < 1e-6
    assert data["baseline_flights"] >= 1 and data["baseline_flight_steps_per_s"] > 0
    # the baseline's set flown 5 times, each beside a kernel call: the speedup is the pairs'
    # median
    assert data["baseline_repeats"] == len(data["baseline_wall_s_all"]) == 5
    ratios = data["speedup_vs_baseline_all"]
    assert len(ratios) == 5 and min(ratios) > 0
    assert data["speedup_vs_baseline"] == sorted(ratios)[2]


def test_bench_text(monkeypatch, capsys, tmp_path):
    import adaptquad.bench

    seen = {}

    def fake(n_flights=256, trig="auto"):
        seen.update(n_flights=n_flights, trig=trig)
        return {"n_flights": n_flights, "flight_steps_per_s": 1.0e6}

    monkeypatch.setattr(adaptquad.bench, "run_bench", fake)
    monkeypatch.setattr(adaptquad.bench, "format_report", lambda d: f"flights {d['n_flights']}\n")
    assert main(["bench", "--flights", "7"]) == 0
    assert seen == {"n_flights": 7, "trig": "auto"}
    assert capsys.readouterr().out.strip() == "flights 7"
    assert main(["bench", "--flights", "7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"n_flights": 7, "flight_steps_per_s": 1.0e6}
    assert main(["-q", "bench", "--flights", "7", "--json"]) == 0
    assert capsys.readouterr().out == ""
    out = tmp_path / "runs" / "b.json"  # --quiet prints nothing: --out keeps the figures
    assert main(["-q", "bench", "--flights", "7", "--out", str(out)]) == 0
    assert capsys.readouterr().out == ""
    assert json.loads(out.read_text()) == {"n_flights": 7, "flight_steps_per_s": 1.0e6}
    seen.clear()  # a folder for --out: one line naming it, exit 2, before any flight
    assert main(["bench", "--flights", "7", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "not a folder" in err and len(err.strip().splitlines()) == 1
    assert seen == {}


@pytest.mark.slow
def test_reproduce_quick_real(tmp_path, capsys):
    out = tmp_path / "repro"
    assert main(["-q", "reproduce", "--quick", "--out", str(out)]) == 0
    assert capsys.readouterr().out == ""
    reports = list(out.glob("*.md"))
    assert reports and reports[0].read_text().strip()
    text = reports[0].read_text()
    for section in ("## Robustness", "## Tuning beyond the paper", "paper's row-1 gains"):
        assert section in text
    assert (out / "robustness" / "summary.json").is_file()
    # a finished reproduction is not overwritten without --force
    assert main(["reproduce", "--quick", "--out", str(out)]) == 2
    _one_error(capsys, "force")


def test_divergence_penalty_old_name_is_cost_paper_penalty(tmp_path, capsys):
    """tuning.divergence_penalty (file or --set) is read as cost.paper_penalty, with a
    deprecation warning; the resolved scenario has only the new name."""
    f = tmp_path / "old.toml"
    f.write_text('name = "old"\n[simulation]\nduration_s = 0.5\n[tuning]\n'
                 'divergence_penalty = 5e8\n')
    assert main(["simulate", str(f), "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "tuning.divergence_penalty is deprecated" in err and "cost.paper_penalty" in err
    text = (tmp_path / "a" / "scenario.toml").read_text()
    assert "divergence_penalty" not in text
    assert load_scenario(str(tmp_path / "a" / "scenario.toml")).cost.paper_penalty == 5e8
    assert main(["simulate", "hover", *FAST, "--set", "tuning.divergence_penalty=2e9",
                 "--out", str(tmp_path / "b")]) == 0
    assert "deprecated" in capsys.readouterr().err
    assert load_scenario(str(tmp_path / "b" / "scenario.toml")).cost.paper_penalty == 2e9
    assert main(["simulate", "hover", *FAST, "--set", "tuning.divergence_penalty=2e9",
                 "--set", "cost.paper_penalty=1e9", "--out", str(tmp_path / "c")]) == 2
    assert "keep only that one" in capsys.readouterr().err


def test_user_facing_text_has_no_python_reprs():
    """Error messages show arrays and numpy numbers as plain numbers; REPORT.md states the
    budget in words (it printed ``Budget(subregions=5, ...)``)."""
    import numpy as np

    from adaptquad.errors import ConfigError
    from adaptquad.report import PAPER_BUDGET, PSO_FIELDS, QUICK_BUDGET, _report_text, with_budget
    from adaptquad.scenario import Initial

    msgs = [str(ConfigError("initial.position_m", np.zeros(3), "must be ...")),
            str(ConfigError("gains", [np.float64(1.5), np.int64(2)], "must be ..."))]
    for bad in ({"position_m": np.zeros(2)}, {"attitude_deg": np.array([95.0, 0.0, 0.0])}):
        with pytest.raises(ConfigError) as exc:
            Initial(**bad)
        msgs.append(str(exc.value))
    with pytest.raises(ConfigError) as exc:
        load_scenario("hover").replace(**{"initial.attitude_deg": np.array([95.0, 0.0, 0.0])})
    msgs.append(str(exc.value))
    for m in msgs:
        assert "array(" not in m and "np." not in m and "float64" not in m, m
    assert msgs[0].startswith("initial.position_m = [0.0, 0.0, 0.0]:")
    assert "[1.5, 2]" in msgs[1]
    for b in (PAPER_BUDGET, QUICK_BUDGET):
        head = _report_text([], b, 1.0).split("\n\n")[0]
        assert "Tuning(" not in head and "Budget(" not in head and "=" not in head, head
    assert "5^3 subregions x 8 particles x 101 swarm evaluations" in _report_text(
        [], PAPER_BUDGET, 1.0)
    t = with_budget(load_scenario("sim3"), QUICK_BUDGET, PSO_FIELDS).tuning
    assert (t.subregions, t.particles, t.iterations) == (2, 8, 15)


def test_tune_refuses_a_step_that_does_not_divide_the_control_period(tmp_path, capsys):
    """tune keeps the scenario's control period: tuning.dt_s must divide it (checked before
    the output folder is claimed); simulate does not care."""
    sets = ["--set", "simulation.duration_s=1.0", "--set", "simulation.control_period_s=0.005",
            "--set", "tuning.dt_s=0.002"]
    for scenario in ("hover", "sim3"):  # robust and paper-PSO paths
        out = tmp_path / scenario
        assert main(["tune", scenario, *sets, "--out", str(out)]) == 2
        assert "tuning.dt_s" in capsys.readouterr().err and not out.exists()
    assert main(["simulate", "hover", *sets, "--out", str(tmp_path / "s")]) == 0
