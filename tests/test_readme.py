"""The README's Python snippets run as they are (each in a fresh interpreter, in an empty
folder), so a snippet that stops working fails the suite."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SNIPPETS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_readme_has_snippets():
    assert len(SNIPPETS) >= 3  # one flight, a batch, tuning and a study


@pytest.mark.slow
@pytest.mark.parametrize("i", range(len(SNIPPETS)))
def test_readme_snippet_runs(i, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    run = subprocess.run([sys.executable, "-"], input=SNIPPETS[i], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, f"snippet {i}:\n{SNIPPETS[i]}\n{run.stderr[-3000:]}"
    assert run.stdout.strip(), "every snippet prints what it computed"
