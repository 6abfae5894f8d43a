"""The driver generator's ``@specialise`` copies and the blocks ``fly_batch`` flies.

A copy with its flags as constants must call the copies of the functions it uses directly (so
that compiling the entry of one block's flags compiles only that path), and every block of a
batch must get the flags of its own flights.
"""

from __future__ import annotations

import re

import numpy as np

from adaptquad.kernels import _source, _specialise, kernel
from adaptquad.kernels import names as K
from adaptquad.scenario import load_scenario
from adaptquad.simulate import build_params

TEXT = '''
# @specialise: a
@njit(**_JIT)
def inner(x, a):
    return x + 1 if a else x


# @specialise: a, b
@njit(nogil=True, **_JIT)
def outer(x, a, b, y):
    u = inner(x, a)
    v = inner(x, b)
    w = inner(x, y)
    return u + v + w


def tail():
    pass
'''


def _body(text, name):
    m = re.search(rf"^def {name}\(.*?(?=^\S)", text, re.M | re.S)
    assert m, name
    return m.group(0)


def test_copies_call_copies():
    out = _specialise(TEXT)
    for a in (0, 1):
        for b in (0, 1):
            body = _body(out, f"outer__{a}{b}")
            assert f"u = inner__{a}(x)" in body
            assert f"v = inner__{b}(x)" in body
            assert "w = inner(x, y)" in body  # a run-time flag: the dispatcher
            assert f"    a = {bool(a)}\n    b = {bool(b)}\n" in body
    # the copies keep the decorator; the dispatchers exist under the original names
    assert "@njit(nogil=True, **_JIT)\ndef outer__10(x, y):" in out
    assert "def outer(x, a, b, y):" in out and "def inner(x, a):" in out
    assert "def tail():" in out


def test_driver_entries_use_only_their_path():
    _, text = _source("adaptive")
    # one entry per observer structure and trig; m1_used stays an argument
    for d in ("00", "01", "10", "11"):
        blk = _body(text, f"_fly_block__{d}")
        assert f"_deriv_lanes__{d[0]}(B, m1_used)" in blk
        assert f"_ctrl_lanes__{d[0]}(B, t, tc)" in blk
        assert f"_combine_lanes__{d[0]}(B, h6)" in blk
        assert f"_prepare_lanes__{d[0]}(B, t)" in blk
        # trig_sum a constant in each entry: the other trig's branches fold away
        assert f"    trig_sum = {d[1] == '1'}\n" in blk
        for f in ("_deriv_lanes", "_ctrl_lanes", "_combine_lanes", "_prepare_lanes"):
            assert f"{f}(" not in blk  # no dispatcher: it would compile every copy
        assert f"_fly_block__{d}(B," in _body(text, f"fly_block__{d}")
        assert f"def fly_block__{d}(P, dt, ratio, n_steps, record_every, S, R, order, start, " \
               "cnt, m1_used):" in text
    assert "fly_block__000" not in text and "_deriv_lanes__00" not in text


def test_plan_groups_blocks_by_their_flights():
    mod = kernel("adaptive")
    base = build_params(load_scenario("sim3"))
    n = 21
    P = np.tile(base, (n, 1))
    dense = np.zeros(n, bool)
    dense[[1, 4, 5, 9, 20]] = True
    P[dense, K.P_OBS_BLOCK] = 0.0
    m1 = np.zeros(n, bool)
    m1[[3, 5, 17]] = True
    P[m1, K.P_OBS_MODEL] = K.MODEL_ESTIMATE
    P[~m1, K.P_OBS_MODEL] = K.MODEL_TRUE
    order, blocks = mod.plan(P)
    assert sorted(order.tolist()) == list(range(n))
    assert order.tolist() == [i for i in range(n) if not dense[i]] + [i for i in range(n)
                                                                       if dense[i]]
    seen = []
    for start, cnt, d, used, ts in blocks:
        assert ts  # sim3's default trig, the angle sum (simulation.trig: test_trig_sum.py)
        fl = order[start:start + cnt]
        assert 1 <= cnt <= mod.W
        assert np.all(dense[fl] == d)
        assert used == bool(m1[fl].any())
        seen += fl.tolist()
    assert seen == order.tolist()
    assert mod.entry(True) is mod.fly_block__10 and mod.entry(False) is mod.fly_block__00


def test_warm_compiles_the_entry_the_built_in_scenarios_fly():
    # kernels.warm (compile_drivers, the background compilation) flies one row to compile a
    # driver's entry: it must be the entry of the built-in scenarios' rows, or a first run
    # compiles twice (with simulation.trig's default changed to the angle sum, warm still
    # compiled libm's entry, and the cold start of `reproduce --quick` rose from 28 to ~50 s)
    from adaptquad.kernels import warm_params
    from adaptquad.scenario import list_scenarios
    from adaptquad.simulate import driver_of

    seen = set()
    for name, _ in list_scenarios():
        sc = load_scenario(name)
        mod = kernel(driver_of(sc))
        (_, _, dense, _, ts), = mod.plan(build_params(sc)[None, :])[1]
        (_, _, wdense, _, wts), = mod.plan(warm_params(mod))[1]
        assert (dense, ts) == (wdense, wts), name
        seen.add(driver_of(sc))
    assert {"adaptive", "adaptive+rigid-body+position"} <= seen
