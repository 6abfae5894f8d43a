"""The documentation builds with warnings as errors, as README's "Documentation" command does:
a broken cross-reference, a public object without a docstring, a failing example or a bad
docstring fails this test. Built from a copy of docs/, examples/ and README.md so the source
tree stays clean."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_docs_build(tmp_path):
    for d in ("docs", "examples"):
        shutil.copytree(ROOT / d, tmp_path / d,
                        ignore=shutil.ignore_patterns("_build", "generated", "auto_examples",
                                                      "example-output", "__pycache__"))
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    out = tmp_path / "html"
    env = {**os.environ, "MPLBACKEND": "Agg", "ADAPTQUAD_EXAMPLE_QUICK": "1"}
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                          "html", "docs", str(out)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=1500)
    assert run.returncode == 0, run.stderr[-5000:]
    for page in ("index", "getting-started", "tutorial", "cli/simulate", "cli/tune",
                 "scenario-schema", "paper-deviations", "performance", "api/index",
                 "api/generated/adaptquad.simulate", "api/modules",
                 "api/generated/adaptquad.montecarlo.run_study",
                 "api/generated/adaptquad.optimizers.CMAES", "auto_examples/index"):
        assert (out / f"{page}.html").is_file(), page
    # the CLI pages come from the parser itself, the examples with their figures
    assert "--sample" in (out / "cli/simulate.html").read_text(encoding="utf-8")
    first = (out / "auto_examples/plot_first_flight.html").read_text(encoding="utf-8")
    assert "sphx_glr_plot_first_flight_001.png" in first
    assert (out / "_images/sphx_glr_plot_first_flight_001.png").is_file()
    api = (out / "api/generated/adaptquad.simulate.html").read_text(encoding="utf-8")
    assert "Examples" in api and "Parameters" in api
    # the study modules' page: the module adaptquad.montecarlo's members, not the function
    run_study = (out / "api/generated/adaptquad.montecarlo.run_study.html").read_text(
        encoding="utf-8")
    assert 'id="adaptquad.montecarlo.run_study"' in run_study and "Returns" in run_study
    assert "CHUNK" in (out / "api/modules.html").read_text(encoding="utf-8")
