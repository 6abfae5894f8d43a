"""The closed loop as parts: layouts derived from declarations, one driver per controller, and a
controller added from outside the package by the documented route (adaptquad.kernels.controllers).
"""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from adaptquad import kernels
from adaptquad.kernels import layout
from adaptquad.kernels import names as K
from adaptquad.kernels.controllers import adaptive as KA


def test_layout_is_derived_and_disjoint():
    regions = {"params": [], "states": [], "scratch": []}
    for part in (kernels.plant, kernels.reference, kernels.disturbance, kernels.observer,
                 kernels.index, kernels.rigid, kernels.tracking):
        regions["params"].append(part.PAR)
        if hasattr(part, "STATE"):
            regions["states"].append(part.STATE)
        regions["scratch"].append(part.SCR)
    for name, fields in regions.items():
        spans = sorted((f.start, f.stop) for f in fields if f.size)
        for (_a0, a1), (b0, _) in zip(spans, spans[1:], strict=False):
            assert a1 <= b0, (name, spans)
    # the common parameters end where the controller's begin, the state where the controller's
    assert layout.N_P_COMMON == max(f.stop for f in regions["params"])
    assert KA.PAR.start == layout.N_P_COMMON and KA.ST.start == layout.N_Y_COMMON == 20
    assert KA.N_Y == 28 and K.Y_KAPPA == 12 and KA.Y_AHAT == 20 and KA.Y_DHAT == 24
    # the variants' own states: the plant's and the reference's rows apart, after every
    # controller's, inside the state block
    ext_p, ext_r = kernels.rigid.EXT, kernels.tracking.EXT
    assert layout.EXT0 == ext_p.start == layout.N_Y_COMMON + layout.MAX_CTRL_STATES
    assert ext_p.stop <= ext_r.start == layout.EXT0 + layout.MAX_EXT_PLANT
    assert ext_r.stop <= layout.MAX_Y
    assert kernels.plant.N_EXT == kernels.reference.N_EXT == 0
    # every declared field has a unit and a meaning
    for part in (kernels.plant, kernels.index, kernels.rigid, kernels.tracking, KA):
        for f in part.PAR.fields.values():
            assert f.unit is not None and f.doc


def test_driver_is_generated_per_controller_and_keyed_by_sources(tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTQUAD_KERNEL_DIR", str(tmp_path))
    name, text = kernels._source("adaptive")
    assert "import adaptquad.kernels.controllers.adaptive as C" in text
    name_pid, text_pid = kernels._source("pid")
    assert name != name_pid and "import adaptquad.kernels.controllers.pid as C" in text_pid
    with pytest.raises(ValueError, match="unknown controller kind 'nope'"):
        kernels._source("nope")


def test_variant_drivers_swap_the_marked_modules():
    """A plant or reference variant is the same template with one import swapped; the key
    names them, in one order, and a variant's source keys only its own drivers."""
    assert kernels.driver_key("adaptive") == "adaptive"
    assert kernels.driver_key("pid", "rigid-body", "position") == "pid+rigid-body+position"
    assert kernels._split("smc+position") == ("smc", "paper", "position")
    with pytest.raises(ValueError, match="unknown plant dynamics"):
        kernels.driver_key("adaptive", "flexible")
    with pytest.raises(ValueError, match="bad driver key"):
        kernels._split("adaptive+position+rigid-body")
    name, text = kernels._source("adaptive")
    name_r, text_r = kernels._source("adaptive+rigid-body")
    name_t, text_t = kernels._source("adaptive+rigid-body+position")
    assert "import adaptquad.kernels.plant as plant  # @plant" in text
    assert "import adaptquad.kernels.rigid as plant" in text_r
    assert "import adaptquad.kernels.reference as reference  # @reference" in text_r
    assert "import adaptquad.kernels.tracking as reference" in text_t
    assert len({name, name_r, name_t}) == 3
    assert name_r.startswith("adaptquad_driver_adaptive_rigid_")
    assert name_t.startswith("adaptquad_driver_adaptive_rigid_tracking_")
    # the paper's driver does not depend on the variants' sources
    saved = dict(kernels._VARIANT_SRC)
    try:
        kernels._VARIANT_SRC["rigid"] = b"# changed"
        assert kernels._source("adaptive")[0] == name
        assert kernels._source("adaptive+rigid-body")[0] != name_r
    finally:
        kernels._VARIANT_SRC.update(saved)


def test_drivers_compile_side_by_side(monkeypatch):
    """compile_drivers: each driver made ready in a worker process, then loaded here; unknown
    kinds fail."""
    monkeypatch.setattr(kernels, "_loaded", {})  # none loaded: both go to the workers
    said = []
    took = kernels.compile_drivers(["adaptive", "pid"], workers=2, log=said.append)
    assert sorted(took) == ["adaptive", "pid"] and all(t >= 0.0 for t in took.values())
    assert sorted(m.split(" (")[0] for m in said) == ["kernel driver 'adaptive' ready",
                                                      "kernel driver 'pid' ready"]
    assert sorted(kernels._loaded) == ["adaptive", "pid"]
    assert kernels._loaded["pid"] is kernels.kernel("pid")
    with pytest.raises(ValueError, match="unknown controller kind 'nope'"):
        kernels.compile_drivers(["nope"])



def test_drivers_compile_in_background(monkeypatch):
    """compile_in_background: returns at once, the worker makes each driver ready in turn (noted
    as it is), wait() loads them here; cancel() stops the worker and wait() still delivers
    (compiling here what the worker did not); unknown kinds fail at once."""
    monkeypatch.setattr(kernels, "_loaded", {})
    said = []
    bg = kernels.compile_in_background(["pid", "lqr"], log=said.append)
    assert bg._proc is not None and bg._proc.is_alive()  # the worker runs; this call returned
    took = bg.wait()
    assert sorted(took) == ["lqr", "pid"] and all(t >= 0.0 for t in took.values())
    assert [m.split(" (")[0] for m in said] == ["kernel driver 'pid' ready",
                                                "kernel driver 'lqr' ready"]
    assert sorted(kernels._loaded) == ["lqr", "pid"]
    assert bg.wait() == took  # a second wait has nothing left to do
    monkeypatch.setattr(kernels, "_loaded", {})
    bg = kernels.compile_in_background(["smc"])
    bg.cancel()
    assert bg._proc is None
    assert sorted(bg.wait()) == ["smc"] and "smc" in kernels._loaded
    assert kernels.compile_in_background(["smc"])._proc is None  # loaded here: no worker
    with pytest.raises(ValueError, match="unknown controller kind 'nope'"):
        kernels.compile_in_background(["nope"])

TOY = '''
"""A toy controller: PD on the nominal model, written outside the package."""
from numba import njit

from adaptquad.kernels.controllers.defaults import (  # noqa: F401  (no states of its own)
    after_sample, after_step, deriv, estimate, init, record, reset, status)
from adaptquad.kernels.layout import Y, controller_layout, get, par
from adaptquad.kernels.plant import P_G, P_NOMINAL

NAME = "toy"
LAYOUT = controller_layout(NAME, params=[("kp", 4, "1/s^2", "stiffness"),
                                         ("kd", 4, "1/s", "damping")])
PAR = LAYOUT.params
N_P, N_Y, N_S, N_R, N_ROWS = LAYOUT.N_P, LAYOUT.N_Y, LAYOUT.N_S, LAYOUT.N_R, LAYOUT.N_ROWS
P_KP, P_KD = PAR["kp"], PAR["kd"]
GAINS = {"kp": P_KP, "kd": P_KD}
_INL = {"cache": True, "inline": "always"}


@njit(**_INL)
def _a(B, ln, i, qd, qd1, qd2):
    e = get(B, Y + 2 + i, ln) - qd[i]
    ed = get(B, Y + 8 + i, ln) - qd1[i]
    return qd2[i] - par(B, P_KP + i, ln) * e - par(B, P_KD + i, ln) * ed


@njit(**_INL)
def command(B, ln, qd, qd1, qd2):
    return (par(B, P_NOMINAL, ln) * (par(B, P_G, ln) + _a(B, ln, 0, qd, qd1, qd2)),
            par(B, P_NOMINAL + 1, ln) * _a(B, ln, 1, qd, qd1, qd2),
            par(B, P_NOMINAL + 2, ln) * _a(B, ln, 2, qd, qd1, qd2),
            par(B, P_NOMINAL + 3, ln) * _a(B, ln, 3, qd, qd1, qd2))


def fill(P, sc):
    P[..., PAR.slice("kp")] = 4.0
    P[..., PAR.slice("kd")] = 4.0


def results(y, r, p):
    return {}
'''


def test_a_controller_from_outside_the_package_flies(tmp_path, monkeypatch):
    """The documented route: one module, one registration; nothing else changes."""
    from adaptquad.kernels import controllers
    from adaptquad.scenario import load_scenario
    from adaptquad.simulate import build_params

    (tmp_path / "toy_ctrl.py").write_text(textwrap.dedent(TOY))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("ADAPTQUAD_KERNEL_DIR", str(tmp_path / "kernels"))
    monkeypatch.setattr(kernels, "_loaded", {})
    import toy_ctrl

    controllers.register("toy", toy_ctrl)
    try:
        kern = kernels.kernel("toy")
        sc = load_scenario("hover").replace(**{"simulation.duration_s": 4.0})
        common = build_params(sc)[:layout.N_P_COMMON]
        P = np.zeros((1, toy_ctrl.N_P))
        P[:, :layout.N_P_COMMON] = common
        toy_ctrl.fill(P, sc)
        S, R = kern.empty_outputs(1, 0)
        kern.fly_batch(P, 1e-3, 1, 4000, 1, S, R)
        assert S[0, K.S_STATUS] == K.ST_OK
        # PD with poles at -2, -2 from the hover scenario's start: z settles to z_d
        y = S[0, K.S_Y:]
        qd0 = sc.reference.evaluate([4.0])[0]
        assert abs(y[2] - qd0[0]) < 0.1 * max(1.0, abs(sc.initial.state()[2] - qd0[0]))
    finally:
        controllers._REGISTRY.pop("toy", None)
        sys.modules.pop("toy_ctrl", None)


def test_scenario_knows_each_kernel_controllers_gains():
    from adaptquad.kernels import controllers
    from adaptquad.scenario import CONTROLLER_GAINS, CONTROLLER_KINDS

    assert set(CONTROLLER_KINDS) <= set(controllers.names())
    for kind in CONTROLLER_KINDS:
        assert tuple(controllers.module(kind).GAINS) == CONTROLLER_GAINS[kind], kind


def test_tuning_parameters_must_belong_to_the_controller():
    from adaptquad.errors import ConfigError
    from adaptquad.scenario import load_scenario

    sc = load_scenario("sim3").replace(**{"controller.kind": "pid",
                                          "observer.compensate": False})
    with pytest.raises(ConfigError, match="controller.kind = 'pid' tunes ko, kp, ki, kd"):
        sc.check_tuning()
    sc.replace(**{"tuning.parameters": ["kp", "ki.z", "kd"]}).check_tuning()
