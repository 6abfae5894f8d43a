"""Hostile input (issue 14): no traceback on any input, no mixed or lost results, no process left
behind, no path outside the output folder.

Every test here failed before the hardening: a traceback, a silently accepted contradiction, a
mixed folder, an orphaned worker or a run that did not fit in memory found out too late.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptquad.cli import main

D = ["--set", "simulation.duration_s=0.5"]
TINY = ["--subregions", "1", "--particles", "2", "--iterations", "1"]
CLI = [sys.executable, "-c", "import sys; from adaptquad.cli import main; sys.exit(main())"]


def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def _one_error(capsys, *needles) -> str:
    cap = capsys.readouterr()
    err = _lines(cap.err)
    assert len(err) == 1, err
    assert err[0].startswith("adaptquad: error: "), err
    assert "Traceback" not in cap.err
    for n in needles:
        assert n in err[0], err[0]
    return err[0]


# ------------------------------------------------------------------------- bad input: files
def _files(tmp: Path) -> dict[str, Path]:
    """Hostile scenario files, by case name."""
    deep = "[" * 3000 + "]" * 3000
    cases = {
        "utf16-bom": 'name = "x"\n'.encode("utf-16"),
        "ff-fe": b"\xff\xfe",
        "latin1": 'description = "caf\xe9"\n'.encode("latin-1"),
        "bad-continuation": b'name = "\xc3\x28"\n',
        "deep-array": f"[disturbance]\nA = {deep}\n".encode(),
        "deep-inline-table": ("x = " + "{a = " * 1000 + "1" + "}" * 1000 + "\n").encode(),
        "nested-description": ("description = " + "[" * 60 + "]" * 60 + "\n").encode(),
        "too-large": b"# " + b"x" * (2 << 20) + b"\n",
        "vehicle-file-number": b"vehicle = { file = 5 }\n",
        "vehicle-not-utf8": b'vehicle = "v.toml"\n',
        "vehicle-deep": b'vehicle = "deep-vehicle.toml"\n',
        "duplicate-variants": b'[[variants]]\nname = "a"\n[[variants]]\nname = "a"\n',
        "variant-escapes": b'[[variants]]\nname = "../escaped"\n',
        "variant-absolute": f'[[variants]]\nname = "{tmp / "abs-escaped"}"\n'.encode(),
        "variant-bad-set": b'[[variants]]\nname = "a"\n[[variants]]\nname = "b"\n'
                           b'set = { "gains.lambda" = -1 }\n',
    }
    (tmp / "v.toml").write_bytes(b"m = 0.65 # \xff\n")
    (tmp / "deep-vehicle.toml").write_text(f"m = {deep}\n")
    out = {}
    for name, data in cases.items():
        p = tmp / f"{name}.toml"
        p.write_bytes(data)
        out[name] = p
    return out


FILE_CASES = [  # (case, words the message must contain)
    ("utf16-bom", ["not UTF-8"]),
    ("ff-fe", ["not UTF-8"]),
    ("latin1", ["not UTF-8"]),
    ("bad-continuation", ["not UTF-8"]),
    ("deep-array", ["nested deeper"]),
    ("deep-inline-table", ["nested deeper"]),
    ("nested-description", ["nested deeper"]),
    ("too-large", ["bytes"]),
    ("vehicle-file-number", ["vehicle.file"]),
    ("vehicle-not-utf8", ["vehicle file", "not UTF-8"]),
    ("vehicle-deep", ["vehicle file", "nested deeper"]),
    ("duplicate-variants", ["variants.name", "unique"]),
    ("variant-escapes", ["variants[0].name", "folder name"]),
    ("variant-absolute", ["variants[0].name", "folder name"]),
    ("variant-bad-set", ["variants[1] (b): gains.lambda"]),
]


@pytest.mark.parametrize(("case", "needles"), FILE_CASES, ids=[c for c, _ in FILE_CASES])
def test_hostile_file_is_one_line(case, needles, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = _files(tmp_path)[case]
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    _one_error(capsys, *needles)
    assert not (tmp_path / "o").exists()
    assert not (tmp_path / "escaped").exists()
    assert not (tmp_path / "abs-escaped").exists()


# ------------------------------------------------------------------------- bad input: --set
BAD = [  # (command and flags, field in the message)
    (["simulate", "hover", *D, "--set", "disturbance.A=" + "[" * 3000 + "]" * 3000],
     "disturbance.A"),
    (["simulate", "hover", *D, "--set", "gains.lambda=" + "{a=" * 1000 + "1" + "}" * 1000],
     "gains.lambda"),
    (["simulate", "hover", *D, "--set", "description=" + "[" * 200 + "]" * 200],
     "description"),
    (["simulate", "hover", "--set", "simulation.duration_s=1",
      "--set", "simulation.control_period_s=2"], "simulation.control_period_s"),
    (["simulate", "hover", *D, "--set", "simulation.dt_s=5e-324"], "simulation.dt_s"),
    (["simulate", "hover", *D, "--set", "tuning.dt_s=0.4"], "tuning.dt_s"),
    (["tune", "sim3", *D, *TINY, "--set", "tuning.dt_s=0.3"], "tuning.dt_s"),
    (["tune", "sim3", *D, *TINY, "--set", "tuning.dt_s=10"], "tuning.dt_s"),
    (["tune", "sim3", *D, *TINY, "--set", 'tuning.parameters=["lambda", "lambda.z"]',
      "--set", "tuning.lower=[0, 0]", "--set", "tuning.upper=[1, 1]"], "tuning.parameters"),
    (["tune", "sim3", *D, *TINY, "--set", 'tuning.parameters=["gamma1.phi", "gamma1"]',
      "--set", "tuning.lower=[0, 0]", "--set", "tuning.upper=[1, 1]"], "tuning.parameters"),
    (["simulate", "hover", *D, "--set", "cost.c=1e308"], "cost.c"),
    (["simulate", "hover", *D, "--set", "cost.a=[1e300, 1, 1, 1]"], "cost.a"),
    (["simulate", "hover", *D, "--set", "cost.normalise=true",
      "--set", "cost.sivcl_ref=1e-300"], "cost.sivcl_ref"),
    (["simulate", "hover", *D, "--set", "tuning.divergence_penalty=1e308"],
     "tuning.divergence_penalty"),
    (["simulate", "hover", *D, "--set", "cost.paper_penalty=1e308"], "cost.paper_penalty"),
    (["simulate", "hover", *D, "--set", "tuning.alpha=2"], "tuning.alpha"),
    (["simulate", "hover", *D, "--set", "tuning.w0=1e300"], "tuning.w0"),
    (["simulate", "hover", *D, "--set", "tuning.upper=[1e300, 1, 1]"], "tuning.upper"),
    (["simulate", "hover", *D, "--set", "limits.max_angle_deg=5"], "initial.attitude_deg"),
    (["simulate", "hover", *D, "--set", "limits.max_estimate_factor=0.5"],
     "limits.max_estimate_factor"),
    (["simulate", "hover", *D, "--set", "disturbance.enabled=true",
      "--set", "disturbance.t_on_s=5"], "disturbance.t_on_s"),
    (["simulate", "hover", *D, "--set", "estimates.factor=1e-300"], "estimates.factor"),
    (["simulate", "hover", *D, "--set",
      "disturbance.A=" + str([[1e300 if i == j else 0.0 for j in range(8)] for i in range(8)])],
     "disturbance.A"),
    (["simulate", "hover", *D, "--set", "description=[1]"], "description"),
    (["simulate", "hover", *D, "--set", 'name="a\\u0000b"'], "name"),
    (["tune", "sim3", *D, "--particles", "1000000000"], "tuning.particles"),
    (["tune", "sim3", *D, "--particles", "1" + "0" * 400], "tuning.particles"),
    (["bench", "--flights", "1000000000"], "--flights"),
    (["simulate", "hover", *D, "--set", "simulation.record_every=" + "9" * 30],
     "simulation.record_every"),
    (["tune", "sim3", *D, "--subregions", "3", "--particles", "2", "--iterations", "1",
      "--set", "tuning.upper=[5e-324, 5e-324, 5e-324]"], "tuning.upper"),
]


@pytest.mark.parametrize(("argv", "field"), BAD, ids=[f"{a[0]}-{f}-{i}" for i, (a, f)
                                                     in enumerate(BAD)])
def test_bad_input_is_one_line(argv, field, tmp_path, capsys):
    argv = [*argv, "--out", str(tmp_path / "o")] if argv[0] != "bench" else argv
    assert main(argv) == 2
    _one_error(capsys, field)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ['"../escaped"', '".."', '""', '"a/b"', '"a\\\\b"', '" x"'])
def test_scenario_name_cannot_leave_the_output_folder(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "hover", *D, "--set", f"name={name}"]) == 2
    _one_error(capsys, "name")
    assert list(tmp_path.iterdir()) == []


def test_empty_out_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "hover", *D, "--out", ""]) == 2
    _one_error(capsys, "--out")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------- output folders
def _manifest(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def test_force_replaces_the_folder_never_merges(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "hover", *D, "--set", "observer.enabled=true", "--out",
                 str(out)]) == 0
    assert (out / "disturbance.png").is_file()
    assert main(["simulate", "hover", *D, "--out", str(out), "--force"]) == 0
    assert not (out / "disturbance.png").exists()  # no leftover of the previous run
    assert (out / "tracking.png").is_file()
    assert _manifest(out)["command"] == "simulate" and _manifest(out)["state"] == "complete"


def test_a_command_refuses_another_commands_folder(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "hover", *D, "--out", str(out)]) == 0
    before = (out / "provenance.json").read_text()
    capsys.readouterr()
    assert main(["tune", "sim3", *D, *TINY, "--out", str(out)]) == 2
    _one_error(capsys, "adaptquad simulate", "--force")
    assert (out / "provenance.json").read_text() == before
    assert not (out / "spec.json").exists()
    tune = tmp_path / "t"
    assert main(["tune", "sim3", *D, *TINY, "--out", str(tune)]) == 0
    capsys.readouterr()
    assert main(["simulate", "hover", *D, "--out", str(tune)]) == 2
    _one_error(capsys, "adaptquad tune")
    assert main(["simulate", "hover", *D, "--out", str(tune), "--force"]) == 0
    assert not (tune / "spec.json").exists() and _manifest(tune)["command"] == "simulate"


def test_foreign_folder_is_never_cleared(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for extra in ([], ["--force"]):
        assert main(["simulate", "hover", *D, "--out", str(out), *extra]) == 2
        _one_error(capsys, "did not write")
    assert (out / "notes.txt").read_text() == "mine"


def test_interrupted_simulate_folder_is_accepted_by_a_rerun(tmp_path, capsys, monkeypatch):
    import importlib

    sim_mod = importlib.import_module("adaptquad.simulate")  # the attribute is the function
    real = sim_mod.simulate
    calls = []

    def interrupted(sc, gains=None, **kwargs):
        calls.append(sc)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(sc, gains, **kwargs)

    out = tmp_path / "s2"
    monkeypatch.setattr(sim_mod, "simulate", interrupted)
    assert main(["simulate", "sim2", *D, "--out", str(out)]) == 130
    assert _manifest(out)["state"] == "incomplete"
    monkeypatch.setattr(sim_mod, "simulate", real)
    capsys.readouterr()
    assert main(["simulate", "sim2", *D, "--out", str(out)]) == 0  # no --force needed
    assert _manifest(out)["state"] == "complete"
    for v in ("observer-on", "observer-off"):
        assert (out / v / "trajectory.csv").is_file()


def test_failure_while_writing_leaves_an_incomplete_folder(tmp_path, capsys, monkeypatch):
    import adaptquad.results

    def oom(path, result):
        raise MemoryError

    out = tmp_path / "o"
    monkeypatch.setattr(adaptquad.results, "_write_csv", oom)
    assert main(["simulate", "hover", *D, "--out", str(out)]) == 1
    assert _manifest(out)["state"] == "incomplete"  # metrics.json alone does not say complete
    monkeypatch.undo()
    assert main(["simulate", "hover", *D, "--out", str(out)]) == 0
    assert (out / "trajectory.csv").is_file() and _manifest(out)["state"] == "complete"


def test_unreadable_manifest_is_judged_by_the_files(tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["tune", "sim3", *D, *TINY, "--out", str(out)]) == 0
    before = (out / "result.json").read_text()
    for text in ("[]", '{"command": 5, "state": "complete"}', '{"command": "tune"}', "{", ""):
        (out / "manifest.json").write_text(text)
        assert main(["tune", "sim3", *D, *TINY, "--out", str(out)]) == 0  # resumed
        assert _manifest(out)["state"] == "complete"
        assert (out / "result.json").read_text() == before


def test_lock_file_symlink_is_not_followed(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    out = tmp_path / "o"
    out.mkdir()
    (out / ".adaptquad.lock").symlink_to(victim)
    assert main(["simulate", "hover", *D, "--out", str(out)]) == 2
    _one_error(capsys, "output folder")
    assert victim.read_text() == "keep"


def test_lock_refuses_a_second_writer(tmp_path, capsys):
    from adaptquad.outdir import open_output

    out = tmp_path / "t"
    script = ("import sys, time; from adaptquad.outdir import open_output\n"
              f"with open_output({str(out)!r}, 'tune'):\n"
              "    print('locked', flush=True); time.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(["tune", "sim3", *D, *TINY, "--out", str(out), "--force"]) == 2
        _one_error(capsys, "in use by another adaptquad run", f"pid {holder.pid}")
        with pytest.raises(Exception, match="in use"):
            with open_output(out, "tune", force=True):
                pass
    finally:
        holder.kill()
        holder.wait()
    # the lock dies with its process (even SIGKILL): the folder can be used again
    assert main(["tune", "sim3", *D, *TINY, "--out", str(out), "--force"]) == 0


def test_two_tune_runs_never_mix(tmp_path, capsys):
    """The issue's case: a second tune with another seed and --force while the first runs."""
    out = tmp_path / "t"
    first = subprocess.Popen([*CLI, "-q", "tune", "sim3", "--set", "simulation.duration_s=1",
                              "--subregions", "2", "--particles", "8", "--iterations", "60",
                              "--seed", "1", "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "manifest.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert main(["tune", "sim3", *D, *TINY, "--seed", "2", "--out", str(out),
                     "--force"]) == 2
        _one_error(capsys, "in use")
        _, err = first.communicate(timeout=120)
    finally:
        first.kill()
    assert first.returncode == 0, err
    res = json.loads((out / "result.json").read_text())
    assert res["seed"] == 1 and json.loads((out / "spec.json").read_text())["seed"] == 1
    sids = {json.loads(p.read_text())["spec_sha256"] for p in (out / "subregions").glob("*.json")}
    assert sids == {res["spec_sha256"]}
    assert _manifest(out)["state"] == "complete"


# ------------------------------------------------------------------------- checkpoints
def _sphere_spec(**kw):
    from adaptquad.tuning import TuningSpec

    base = dict(names=("lambda", "gamma1"), lower=(0.0, 0.0), upper=(2.0, 2.0), k=2,
                n_particles=4, max_iter=6, seed=7)
    base.update(kw)
    return TuningSpec(**base)


class _Sphere:
    def __call__(self, X, pbest):
        return np.sum((np.asarray(X) - 0.3) ** 2, axis=1)


def _corrupt(sub: Path, how: str) -> None:
    j, n = sub / "0003.json", sub / "0003.npz"
    d = json.loads(j.read_text())
    if how == "truncated-npz":
        n.write_bytes(n.read_bytes()[: n.stat().st_size // 2])
    elif how == "empty-npz":
        n.write_bytes(b"")
    elif how == "json-list":
        j.write_text("[]")
    elif how == "json-null":
        j.write_text("null")
    elif how == "json-truncated":
        j.write_text(j.read_text()[:40])
    elif how == "lacks-key":
        del d["best_cost"]
        j.write_text(json.dumps(d))
    elif how == "wrong-type":
        d["best_cost"] = "abc"
        j.write_text(json.dumps(d))
    elif how == "short-best-position":
        d["best_position"] = d["best_position"][:1]
        j.write_text(json.dumps(d))
    elif how == "best-cost-not-its-own":
        d["best_cost"] = -1.0  # better than anything: was taken as the global best
        j.write_text(json.dumps(d))
    elif how == "history-not-its-own":
        d["history"] = [0.0] * len(d["history"])
        j.write_text(json.dumps(d))
    elif how == "other-spec":  # a subregion of a run with another seed
        d["spec_sha256"] = _sphere_spec(seed=8).identity_sha256()
        j.write_text(json.dumps(d))
    elif how == "npz-of-other-spec":
        with np.load(n) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["spec_sha256"] = np.array("0" * 64)
        np.savez(n, **arrays)
    elif how == "no-spec-identity":
        del d["spec_sha256"]
        j.write_text(json.dumps(d))
    elif how == "json-is-a-folder":
        j.unlink()
        j.mkdir()
    elif how == "npz-is-a-folder":
        n.unlink()
        n.mkdir()
    else:  # pragma: no cover
        raise AssertionError(how)


CORRUPTIONS = ["truncated-npz", "empty-npz", "json-list", "json-null", "json-truncated",
               "lacks-key", "wrong-type", "short-best-position", "best-cost-not-its-own",
               "history-not-its-own", "other-spec", "npz-of-other-spec", "no-spec-identity",
               "json-is-a-folder", "npz-is-a-folder"]


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_corrupt_checkpoint_is_reported_and_recomputed(how, tmp_path):
    from adaptquad.tuning import load_tuning, run_tuning

    spec = _sphere_spec()
    ref = run_tuning(spec, _Sphere(), out_dir=tmp_path / "ref")
    out = tmp_path / "run"
    run_tuning(spec, _Sphere(), out_dir=out)
    _corrupt(out / "subregions", how)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        again = run_tuning(spec, _Sphere(), out_dir=out)
    lines = [str(w.message) for w in seen]
    assert len(lines) == 1 and "0003" in lines[0] and "\n" not in lines[0], lines
    assert json.dumps(again.to_json_dict()) == json.dumps(ref.to_json_dict())
    assert (out / "result.json").read_text() == (tmp_path / "ref" / "result.json").read_text()
    assert json.dumps(load_tuning(out).to_json_dict()) == json.dumps(ref.to_json_dict())


def test_corrupt_spec_json_is_rewritten(tmp_path):
    from adaptquad.tuning import run_tuning

    spec = _sphere_spec()
    ref = run_tuning(spec, _Sphere(), out_dir=tmp_path)
    for text in ("", "[]", "null", '{"names": 5}', "[" * 5000):
        (tmp_path / "spec.json").write_text(text)
        lines: list[str] = []
        again = run_tuning(spec, _Sphere(), out_dir=tmp_path, warn=lines.append)
        assert len(lines) == 1 and "spec.json" in lines[0]
        assert json.dumps(again.to_json_dict()) == json.dumps(ref.to_json_dict())


@pytest.mark.parametrize("damage", ["subregions-is-a-file", "spec-is-a-folder",
                                    "result-is-a-folder", "manifest-is-a-folder"])
def test_damaged_tuning_folder_is_repaired(damage, tmp_path):
    import shutil

    from adaptquad.tuning import run_tuning

    spec = _sphere_spec()
    ref = run_tuning(spec, _Sphere(), out_dir=tmp_path)
    name, kind = damage.split("-is-a-")
    target = tmp_path / {"spec": "spec.json", "result": "result.json",
                         "manifest": "manifest.json", "subregions": "subregions"}[name]
    shutil.rmtree(target) if target.is_dir() else target.unlink()
    target.write_text("x") if kind == "file" else target.mkdir()
    again = run_tuning(spec, _Sphere(), out_dir=tmp_path, warn=lambda line: None)
    assert json.dumps(again.to_json_dict()) == json.dumps(ref.to_json_dict())
    assert json.loads((tmp_path / "manifest.json").read_text())["state"] == "complete"


def test_cli_corrupt_checkpoint_is_one_warning_line(tmp_path, capsys):
    out = tmp_path / "t"
    tiny = [*D, "--subregions", "2", "--particles", "2", "--iterations", "1",
            "--set", 'tuning.parameters=["lambda"]', "--set", "tuning.lower=[0]",
            "--set", "tuning.upper=[2]"]
    assert main(["tune", "sim3", *tiny, "--out", str(out)]) == 0
    before = json.loads((out / "result.json").read_text())
    (out / "subregions" / "0001.npz").write_bytes(b"PK\x03\x04")
    (out / "subregions" / "0000.json").write_text('{"best_cost": 1.0}')
    capsys.readouterr()
    assert main(["tune", "sim3", *tiny, "--out", str(out)]) == 0
    cap = capsys.readouterr()
    err = _lines(cap.err)
    assert len(err) == 1 and err[0].startswith("adaptquad: warning: 2 subregion"), err
    assert json.loads((out / "result.json").read_text()) == before
    # --force clears a corrupt folder too
    (out / "subregions" / "0000.npz").write_bytes(b"")
    assert main(["tune", "sim3", *tiny, "--out", str(out), "--force"]) == 0
    assert json.loads((out / "result.json").read_text()) == before


# ------------------------------------------------------------------------- memory budgets
def _limited(argv: list[str], limit_bytes: int, cwd: Path) -> subprocess.CompletedProcess:
    code = ("import resource, sys\n"
            f"resource.setrlimit(resource.RLIMIT_AS, ({limit_bytes}, {limit_bytes}))\n"
            "from adaptquad.cli import main\nsys.exit(main())\n")
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def test_memory_limit_is_refused_up_front(tmp_path):
    limit = 1_500_000_000
    # 20 min of flight at 1 ms: ~2.9 GB of record, copies and result files; fits the machine,
    # not a 1.5 GB address space
    r = _limited(["simulate", "hover", "--set", "simulation.duration_s=1200", "--out", "o"],
                 limit, tmp_path)
    assert r.returncode == 2, r.stderr
    err = _lines(r.stderr)
    assert len(err) == 1 and "simulation.duration_s" in err[0] and "memory" in err[0], err
    assert not (tmp_path / "o").exists()
    # one swarm of 300,000 particles: ~2.9 GB of kernel rows
    r = _limited(["tune", "sim3", *D, "--subregions", "1", "--iterations", "0", "--particles",
                  "300000", "--out", "t"], limit, tmp_path)
    assert r.returncode == 2, r.stderr
    err = _lines(r.stderr)
    assert len(err) == 1 and "tuning.particles" in err[0] and "memory" in err[0], err
    assert not (tmp_path / "t").exists()


# ------------------------------------------------------------------------- processes
def _group(pgid: int) -> list[int]:
    """Live (non-zombie) processes of a process group, from /proc."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                rest = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(rest[2]) == pgid and rest[0] not in ("Z", "X"):
            pids.append(int(d))
    return pids


LONG_TUNE = ["tune", "sim3", "--set", "simulation.duration_s=2", "--subregions", "2",
             "--particles", "8", "--iterations", "400", "--workers", "2"]


def _default_sigint() -> None:
    # a shell's background job (`cmd &` without job control) starts with SIGINT ignored, and
    # every child inherits that, so the CLI would never see the Ctrl-C this test sends (seen
    # when CI was started that way): the CLI starts with the default, as from a terminal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_with_workers(tmp_path: Path):
    p = subprocess.Popen([*CLI, *LONG_TUNE, "--out", str(tmp_path / "t")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # parent, resource tracker, forkserver, 2 workers
        if len(_group(p.pid)) >= 5:
            break
        assert p.poll() is None, p.communicate()
        time.sleep(0.1)
    else:
        p.kill()
        pytest.fail(f"the workers did not start: {_group(p.pid)}")
    return p


def _wait_gone(pgid: int, seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        left = _group(pgid)
        if not left:
            return []
        time.sleep(0.1)
    return _group(pgid)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_kill_9_of_the_parent_leaves_no_process(tmp_path):
    p = _start_with_workers(tmp_path)
    try:
        os.kill(p.pid, signal.SIGKILL)
        left = _wait_gone(p.pid, 10)
        assert left == [], f"processes left behind: {left}"
        out, err = p.communicate(timeout=5)  # nobody holds the pipes open any more
        assert "leaked" not in err
    finally:
        for pid in _group(p.pid):
            os.kill(pid, signal.SIGKILL)
    assert _manifest(tmp_path / "t")["state"] == "incomplete"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
@pytest.mark.parametrize(("sig", "group"), [("SIGTERM", False), ("SIGHUP", True),
                                            ("SIGQUIT", False), ("SIGINT", True)])
def test_signals_to_the_parent_clean_up(sig, group, tmp_path):
    """SIGTERM, SIGQUIT to the parent; a terminal's hang-up or Ctrl-C to the process group."""
    from adaptquad.tuning import TuningSpec, _check_subregion

    p = _start_with_workers(tmp_path)
    try:
        (os.killpg if group else os.kill)(p.pid, getattr(signal, sig))
        out, err = p.communicate(timeout=20)
        assert p.returncode == 130
        assert len(_lines(err)) == 1 and "interrupted" in err, err
        assert _wait_gone(p.pid, 10) == []
    finally:
        for pid in _group(p.pid):
            os.kill(pid, signal.SIGKILL)
    t = tmp_path / "t"
    assert _manifest(t)["state"] == "incomplete"  # clearly incomplete, and resumable:
    spec = TuningSpec.from_json_dict(json.loads((t / "spec.json").read_text()))
    for f in (t / "subregions").glob("*.json") if (t / "subregions").exists() else []:
        assert _check_subregion(t, spec, int(f.stem))[1] is None


_SIGNAL_DURING_START = textwrap.dedent("""
    import multiprocessing.forkserver as fs, os, signal, sys, threading, time
    from adaptquad.parallel import ProcessExecutor

    read = fs.read_signed
    def slow_reply(fd):  # widen the window: the worker is forked, its pid not read yet
        time.sleep(0.3)
        return read(fd)
    fs.read_signed = slow_reply

    def raise_interrupt(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, raise_interrupt)
    threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGTERM)).start()
    try:
        with ProcessExecutor(2) as ex:
            for _ in ex.map_unordered(time.sleep, [3, 3, 3]):
                pass
    except KeyboardInterrupt:
        print("interrupted")
    time.sleep(0.3)  # an orphaned worker would still be here (and print once the pool is gone)
    here = set()
    for d in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{d}/stat") as fh:
                rest = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(rest[2]) == os.getpgid(0) and rest[0] not in "ZX":
            here.add(int(rest[1]))  # parents of the group's live processes
    fs_pid = fs._forkserver._forkserver_pid
    print("forkserver children:", int(fs_pid in here))
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_signal_while_workers_start_leaves_no_worker(tmp_path):
    """Seen in CI: a SIGTERM inside Process.start() left a worker the pool did not know (it
    printed a traceback once the pool's semaphores were gone). The forkserver's reply is slowed
    here so that the signal lands in that window every time."""
    script = tmp_path / "start.py"
    script.write_text(_SIGNAL_DURING_START)
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       timeout=60, start_new_session=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[:2] == ["interrupted", "forkserver children: 0"], r.stdout
    assert r.stderr == ""


def test_worker_count_is_capped_by_the_tasks():
    from adaptquad.parallel import ProcessExecutor

    with ProcessExecutor(16) as ex:
        assert dict(ex.map_unordered(abs, [-1, -2])) == {0: 1, 1: 2}
        assert ex._pool_size == 2 and len(ex._pool._processes) <= 2


README_TUNE = """
from adaptquad.objective import tune_scenario
from adaptquad.scenario import load_scenario
sc = load_scenario("sim3").replace(**{"simulation.duration_s": 0.5, "tuning.subregions": 2,
                                      "tuning.particles": 2, "tuning.iterations": 1})
res = tune_scenario(sc, "out/tune", workers=2)
print("best", res.best_cost)
"""

USER_OBJECTIVE = """
import numpy as np
from adaptquad.parallel import ProcessExecutor
from adaptquad.tuning import TuningSpec, run_tuning
{prelude}
class Sphere:
    def __call__(self, X, pbest):
        return np.sum(X ** 2, axis=1)
spec = TuningSpec(names=("a", "b"), lower=(0, 0), upper=(1, 1), k=2, n_particles=2, max_iter=2)
with ProcessExecutor(2) as ex:
    print("best", run_tuning(spec, Sphere(), executor=ex).best_cost)
"""

STARTS_NUMBA = """
from adaptquad.scenario import load_scenario
from adaptquad.simulate import simulate
simulate(load_scenario("hover").replace(**{"simulation.duration_s": 0.1}))
"""


@pytest.mark.parametrize("how", ["script", "stdin"])
@pytest.mark.parametrize("code", ["readme", "user-objective"])
def test_workers_without_main_guard(how, code, tmp_path):
    src = textwrap.dedent(README_TUNE if code == "readme" else USER_OBJECTIVE.format(prelude=""))
    if how == "script":
        (tmp_path / "s.py").write_text(src)
        r = subprocess.run([sys.executable, "s.py"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=120)
    else:
        r = subprocess.run([sys.executable, "-"], input=src, cwd=tmp_path, capture_output=True,
                           text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("best ")


def test_workers_that_cannot_start_say_what_to_do(tmp_path):
    # an objective class from standard input, after numba's threads have started: the workers
    # can neither import nor fork it
    src = USER_OBJECTIVE.format(prelude=STARTS_NUMBA)
    r = subprocess.run([sys.executable, "-"], input=src, cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode != 0
    last = _lines(r.stderr)[-1]
    assert last.startswith("adaptquad.errors.WorkerStartError:") and "__main__" in last
    assert "BrokenProcessPool" not in r.stderr


def test_figures_that_cannot_be_drawn_are_skipped_with_a_warning(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "hover", *D, "--set", "vehicle.m=1e308", "--set",
                 "rotors.limits=false", "--out", str(out)]) == 0
    err = _lines(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("adaptquad: warning: figures skipped"), err
    assert (out / "trajectory.csv").is_file() and _manifest(out)["state"] == "complete"


# ------------------------------------------------------------------------- numpy warnings
def test_numpy_warnings_do_not_reach_the_terminal(tmp_path):
    # (subprocesses: a real terminal, where the warnings module is not intercepted by pytest)
    # an overflow in the kernel's inputs printed a RuntimeWarning: now a validation error
    r = subprocess.run([*CLI, "simulate", "hover", *D, "--set", "estimates.factor=1e-320",
                        "--out", "o"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert len(_lines(r.stderr)) == 1 and "estimates.factor" in r.stderr, r.stderr
    # a flight that diverges with huge numbers everywhere, with figures: a status, no warning
    r = subprocess.run([*CLI, "simulate", "hover", *D, "--set", "gains.k_d=1e200", "--set",
                        "gains.lambda=1e200", "--set", "rotors.limits=false", "--set",
                        "observer.enabled=true", "--out", "o"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr == "", r.stderr
    assert "diverged" in r.stdout
