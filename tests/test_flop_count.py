"""bench/flop_count.py (the README's floor of a flight-step): the counted run is the kernel's
computation (its summaries equal the compiled kernel's bit for bit), and its counts are the ones
the equations say."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "bench" / "flop_count.py"


def test_flop_count_is_the_kernels_arithmetic():
    p = subprocess.run([sys.executable, str(SCRIPT), "--steps", "3"], capture_output=True,
                       text=True, check=False, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "equal the compiled kernel's bit for bit" in p.stdout
    per = {m.group(1): float(m.group(2))
           for m in re.finditer(r"^\s+(\S+)\s+([0-9.]+)$", p.stdout, re.M)}
    # sim3 flies x/y: cos and sin of phi, theta and psi at each of the 4 RK4 stages
    assert per["math.sin"] == 12.0 and per["math.cos"] == 12.0
    # a control sample per step (1 ms): the four rotor speeds from their squares (eq. 5)
    assert per["math.sqrt"] == 4.0
    assert per["add/sub"] > 100 and per["mul"] > 100 and per["div"] > 0
    # the polynomial sin/cos it prices the libm calls at, counted the same way
    assert "43 adds, 29 multiplications and 6 comparisons" in p.stdout
    assert re.search(r"floor: [0-9.]+ ns \(ideal overlap\) to [0-9.]+ ns \(none\)", p.stdout)
