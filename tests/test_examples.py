"""The example scripts of the documentation (examples/plot_*.py, rendered by sphinx-gallery): each
is short, has a gallery header, and runs at reduced size (ADAPTQUAD_EXAMPLE_QUICK=1) as a
subprocess in a fresh folder, with what it prints (``RESULT ...`` lines) and writes
(``example-output/<topic>/``) checked."""

from __future__ import annotations

import ast
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("plot_*.py"))
EXPECTED = ("plot_first_flight", "plot_batch", "plot_montecarlo", "plot_tune_custom_vehicle",
            "plot_custom_controller", "plot_dask_tuning")
MAX_LINES = 60
# each runs in seconds once the kernels are compiled; the first run of plot_custom_controller
# compiles its controller's driver (tens of seconds, longer beside the other tests)
TIMEOUT_S = 900
PNG = b"\x89PNG\r\n\x1a\n"


def test_the_expected_examples_exist():
    assert set(EXPECTED) <= {p.stem for p in SCRIPTS}, "an example is missing"
    assert (EXAMPLES / "my_controller.py").is_file()  # plot_custom_controller's module
    head = (EXAMPLES / "README.rst").read_text(encoding="utf-8").splitlines()
    assert head[0] == "Examples" and set(head[1]) == {"="} and len(head) > 3  # title + sentence


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.py")), ids=lambda p: p.stem)
def test_example_is_short_with_a_gallery_header(path):
    text = path.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_LINES, f"{path.name}: more than {MAX_LINES} lines"
    doc = ast.get_docstring(ast.parse(text))
    assert doc, f"{path.name}: no module docstring"
    if path.stem.startswith("plot_"):
        title, underline, blank, paragraph = doc.splitlines()[:4]
        assert title and set(underline) == {"="} and len(underline) >= len(title), path.name
        assert blank == "" and paragraph, path.name
        assert 'os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"' in text, path.name
        assert "matplotlib.use(" not in text, path.name  # the backend is the caller's choice


def _run(script: Path, cwd: Path) -> str:
    env = {**os.environ, "ADAPTQUAD_EXAMPLE_QUICK": "1", "MPLBACKEND": "Agg",
           "PYTHONDONTWRITEBYTECODE": "1"}  # (my_controller.py is imported from examples/)
    proc = subprocess.run([sys.executable, str(script)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0, (f"{script.name} exited with {proc.returncode}\n"
                                  f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")
    return proc.stdout


def _results(stdout: str) -> list[dict]:
    """``RESULT [label] key=value ...`` lines, as dicts (the label under ``""``)."""
    out = []
    for line in stdout.splitlines():
        if line.startswith("RESULT "):
            tokens = line.split()[1:]
            d = dict(t.split("=", 1) for t in tokens if "=" in t)
            d[""] = " ".join(t for t in tokens if "=" not in t)
            out.append(d)
    assert out, "no RESULT line"
    return out


def _png(path: Path) -> None:
    assert path.is_file() and path.read_bytes()[:8] == PNG and path.stat().st_size > 10_000, path


def check_first_flight(out: str, cwd: Path) -> None:
    (r,) = _results(out)
    # the paper's gains settle z inside the band (0.01 m) in 6.8 s (eq. 29), within the flight
    assert r["status"] == "ok" and float(r["duration"]) == 10.0
    assert 5.0 < float(r["settling_z"]) < float(r["duration"])
    for name in ("tracking.png", "estimates.png"):
        _png(cwd / "example-output" / "first-flight" / name)


def check_batch(out: str, cwd: Path) -> None:
    (r,) = _results(out)
    assert int(r["n"]) == 16 + 32
    # the paper's J on sim3 is lowest near its Table 2 Lambda (0.8193), ~3.06e6 (rotor energy)
    assert 0.3 < float(r["best_lambda"]) < 2.0
    assert 2e6 < float(r["best_j"]) < 4e6


def check_montecarlo(out: str, cwd: Path) -> None:
    res = {r[""]: r for r in _results(out)}
    assert set(res) == {"scenario", "stiffer"}
    d = cwd / "example-output" / "montecarlo"
    summary = json.loads((d / "summary.json").read_text())
    assert summary["n_samples"] == 64 and summary["scenario"] == "sim3-uncertain"
    for label, r in res.items():
        g = summary["gain_sets"][label]
        assert math.isclose(float(r["success"]), g["success_rate"], abs_tol=1e-6)
        assert math.isclose(float(r["mean_j"]), g["metrics"]["j"]["mean"], rel_tol=1e-6)
    assert summary["gain_sets"]["stiffer"]["gains"] == {"lambda": 3.0, "k_d": 4.0}
    # the stiffer gains settle more often than the paper's (docs: 11 % of flights for those)
    assert float(res["stiffer"]["success"]) > float(res["scenario"]["success"])
    assert len((d / "samples.csv").read_text().splitlines()) == 1 + 2 * 64
    _png(d / "ecdf.png")


def check_tune_custom_vehicle(out: str, cwd: Path) -> None:
    import adaptquad as aq

    d = cwd / "example-output" / "tune-custom-vehicle"
    veh = aq.load_vehicle(d / "my-vehicle.toml")
    assert veh.m == 0.845 and veh.w_max == 330.0 and veh.Ixx == 9.0e-3
    sc = aq.load_scenario(d / "my-quad.toml")  # the file refers to the vehicle file
    assert sc.name == "my-quad" and sc.vehicle == veh and sc.uncertainty.active
    res = json.loads((d / "tune" / "result.json").read_text())
    assert res["spec"]["budget"] == 600 and res["spec"]["validation_samples"] == 64
    assert list(res["best_gains"]) == list(aq.load_scenario("sim3-uncertain").tuning.parameters)
    tuned = aq.load_scenario(d / "tune" / "tuned.toml")  # exported exactly
    assert tuned.to_dict() == aq.apply_gains(aq.load_scenario(d / "my-quad.toml", {
        "tuning.budget": 600, "tuning.samples": 8, "tuning.rescore_top": 4,
        "tuning.rescore_samples": 16, "tuning.validation_samples": 64,
        "tuning.validate_top": 2, "simulation.duration_s": 6.0}), res["best_gains"]).to_dict()
    rows = {c["label"]: c for c in res["validation"]["candidates"]}
    # validated on the held-out flights, the tuned gains beat the paper's Table 2 row 1
    assert rows[res["chosen_label"]]["mean"] < rows["paper row 1"]["mean"]
    assert f"chosen ({res['chosen_label']})" in out


def check_custom_controller(out: str, cwd: Path) -> None:
    (r,) = _results(out)
    assert r["statuses"] == "ok,ok,ok"
    # the stiffest PD (poles at -8 rad/s) brings z near its 1 m set point, short of it
    assert 0.8 < float(r["final_z"]) < 1.1


def check_dask_tuning(out: str, cwd: Path) -> None:
    (r,) = _results(out)
    assert r["same"] == "True"  # the cluster's tuning equals the local one
    assert 0.0 < float(r["best_cost"]) < 10.0


CHECKS = {name: globals()[f"check_{name.removeprefix('plot_')}"] for name in EXPECTED}


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_example_runs(script, tmp_path):
    out = _run(script, tmp_path)
    check = CHECKS.get(script.stem)
    if check is not None:
        check(out, tmp_path)
