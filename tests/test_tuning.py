"""Tests of the subregion search (Remark 2): split, lockstep, executors, resume, interrupts."""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from adaptquad.errors import ConfigError, ResultExistsError
from adaptquad.parallel import (
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)
from adaptquad.pso import ParticleSwarm
from adaptquad.tuning import (
    TuningSpec,
    json_float,
    load_tuning,
    run_chunk,
    run_tuning,
    split_box,
)

# ----------------------------------------------------------------------------- objectives
# Top-level, picklable classes so that worker processes can unpickle them.


class Rastrigin:
    """Shifted Rastrigin objective ``(X, pbest) -> (n,)``, per-row pure."""

    def __init__(self, shift=0.3):
        self.shift = shift

    def __call__(self, X, pbest):
        Z = np.asarray(X) - self.shift
        return 10.0 * Z.shape[1] + np.sum(Z**2 - 10.0 * np.cos(2.0 * np.pi * Z), axis=1)


class EarlyStopRastrigin(Rastrigin):
    """Returns pbest + 1 for rows that do not improve (a legal early-terminated value)."""

    def __call__(self, X, pbest):
        f = super().__call__(X, pbest)
        return np.where(f < pbest, f, pbest + 1.0)


class Counting(Rastrigin):
    """Counts its calls; raises KeyboardInterrupt on call number ``interrupt_at`` (1-based)."""

    def __init__(self, interrupt_at=None):
        super().__init__()
        self.calls = 0
        self.rows = 0
        self.interrupt_at = interrupt_at

    def __call__(self, X, pbest):
        self.calls += 1
        self.rows += len(X)
        if self.interrupt_at is not None and self.calls == self.interrupt_at:
            raise KeyboardInterrupt
        return super().__call__(X, pbest)


class NaNSometimes(Rastrigin):
    def __call__(self, X, pbest):
        f = super().__call__(X, pbest)
        return np.where(X[:, 0] > 0.5, np.nan, f)


class BadShape:
    def __call__(self, X, pbest):
        return np.zeros(len(X) + 1)


class Sphere:
    """Sphere centred at ``centre`` (per-row pure)."""

    def __init__(self, centre=0.3):
        self.centre = centre

    def __call__(self, X, pbest):
        return np.sum((np.asarray(X) - self.centre) ** 2, axis=1)


def small_spec(**kw):
    base = dict(
        names=("lambda", "gamma1", "k_d"),
        lower=(0.0, 0.0, 0.0),
        upper=(2.0, 2.0, 2.0),
        k=2,
        n_particles=4,
        max_iter=10,
        seed=42,
    )
    base.update(kw)
    return TuningSpec(**base)


def assert_same(a, b):
    """Two TuningResults identical bit for bit (including the full histories)."""
    assert json.dumps(a.to_json_dict()) == json.dumps(b.to_json_dict())
    assert len(a.subregions) == len(b.subregions)
    for sa, sb in zip(a.subregions, b.subregions, strict=True):
        assert sa.index == sb.index
        np.testing.assert_array_equal(sa.pso.history_positions, sb.pso.history_positions)
        np.testing.assert_array_equal(sa.pso.history_costs, sb.pso.history_costs)
        np.testing.assert_array_equal(sa.best_position, sb.best_position)


def result_json(out):
    return (out / "result.json").read_text()


# ----------------------------------------------------------------------------- split_box
def test_split_box_counts_and_order():
    boxes = split_box([0, 0, 0], [500, 500, 500], 5)
    assert len(boxes) == 125  # the paper's 125 subregions
    np.testing.assert_array_equal(boxes[0][0], [0, 0, 0])
    np.testing.assert_array_equal(boxes[0][1], [100, 100, 100])  # where the paper's best is
    np.testing.assert_array_equal(boxes[1][0], [0, 0, 100])  # last axis fastest (C order)
    np.testing.assert_array_equal(boxes[5][0], [0, 100, 0])
    np.testing.assert_array_equal(boxes[25][0], [100, 0, 0])  # axis 0 slowest
    np.testing.assert_array_equal(boxes[-1][1], [500, 500, 500])
    vol = sum(np.prod(hi - lo) for lo, hi in boxes)
    assert vol == pytest.approx(500.0**3)


def test_split_box_edges_exact_and_k1():
    boxes = split_box([-1.0, 0.1], [1.0, 0.7], 3)
    assert len(boxes) == 9
    for lo, hi in boxes:
        assert np.all(lo < hi)
    # adjacent cells share edges exactly; outer edges are exactly the box
    assert boxes[0][1][1] == boxes[1][0][1]
    assert boxes[2][1][1] == 0.7 and boxes[6][1][0] == 1.0
    ((lo, hi),) = split_box([0, 1], [2, 3], 1)
    np.testing.assert_array_equal(lo, [0, 1])
    np.testing.assert_array_equal(hi, [2, 3])


@pytest.mark.parametrize(
    "args, field",
    [
        (([0], [1], 0), "tuning.k"),
        (([0], [1], 1.5), "tuning.k"),
        (([1], [0], 2), "tuning.box"),
        (([0], [np.inf], 2), "tuning.box"),
        (([0, 0], [1], 2), "tuning.box"),
    ],
)
def test_split_box_validation(args, field):
    with pytest.raises(ConfigError) as e:
        split_box(*args)
    assert e.value.field == field


def test_spec_validation_and_paper():
    s = TuningSpec.paper()
    assert s.n_subregions == 125 and s.evaluations_per_subregion == 808
    assert s.names == ("lambda", "gamma1", "k_d")
    with pytest.raises(ConfigError, match="tuning.box"):
        small_spec(lower=(0, 0), upper=(1, 1))
    with pytest.raises(ConfigError, match="tuning.chunk_size"):
        small_spec(chunk_size=0)
    with pytest.raises(ConfigError, match="tuning.names"):
        small_spec(names=("a", "a", "b"))
    assert TuningSpec.from_json_dict(json.loads(json.dumps(s.to_json_dict()))) == s


# ----------------------------------------------------------------------------- lockstep
def test_lockstep_equals_each_subregion_alone():
    spec = small_spec()
    obj = Rastrigin()
    together = run_chunk((spec, obj, list(range(8))))
    seeds = np.random.SeedSequence(spec.seed).spawn(8)
    boxes = split_box(spec.lower, spec.upper, spec.k)
    for i in range(8):
        s = ParticleSwarm(*boxes[i], n_particles=4, rng=seeds[i])
        for _ in range(spec.max_iter + 1):
            X = s.ask()
            s.tell(obj(X, s.personal_best_cost))
        r = s.result()
        np.testing.assert_array_equal(r.history_positions, together[i].pso.history_positions)
        np.testing.assert_array_equal(r.history_costs, together[i].pso.history_costs)
        assert r.fun == together[i].best_cost
        assert np.all(r.history_positions >= boxes[i][0])
        assert np.all(r.history_positions <= boxes[i][1])


def test_chunk_sizes_identical():
    obj = Rastrigin()
    r1 = run_tuning(small_spec(chunk_size=1), obj)
    r5 = run_tuning(small_spec(chunk_size=5), obj)
    r8 = run_tuning(small_spec(chunk_size=8), obj)
    assert_same(r1, r5)
    assert_same(r1, r8)
    assert r1.n_evaluations == 8 * 4 * 11


def test_objective_calls_per_chunk():
    obj = Counting()
    run_tuning(small_spec(chunk_size=3), obj)  # chunks of 3, 3, 2
    assert obj.calls == 3 * 11 and obj.rows == 8 * 4 * 11


def test_early_stopping_objective_same_result():
    a = run_tuning(small_spec(chunk_size=4), Rastrigin())
    b = run_tuning(small_spec(chunk_size=4), EarlyStopRastrigin())
    for sa, sb in zip(a.subregions, b.subregions, strict=True):
        np.testing.assert_array_equal(sa.pso.history_positions, sb.pso.history_positions)
        np.testing.assert_array_equal(sa.history, sb.history)
    assert a.best_gains == b.best_gains and a.best_cost == b.best_cost


def test_global_best_and_seed_dependence():
    r = run_tuning(small_spec(), Sphere(0.3))
    costs = [s.best_cost for s in r.subregions]
    # the optimum (0.3, 0.3, 0.3) is in box 0; elsewhere the cost is >= 0.7**2
    assert r.best_subregion == int(np.argmin(costs)) == 0 and r.best_cost < 0.49
    assert r.best_cost == min(costs)
    assert set(r.best_gains) == {"lambda", "gamma1", "k_d"}
    other = run_tuning(small_spec(seed=43), Sphere(0.3))
    assert other.to_json_dict() != r.to_json_dict()


def test_nan_costs_written_as_null(tmp_path):
    # every particle of subregions with x0 in [1, 2] gets nan -> inf
    r = run_tuning(small_spec(), NaNSometimes(), out_dir=tmp_path)
    assert r.subregions[4].best_cost == np.inf
    d = json.loads(result_json(tmp_path))
    assert d["subregions"][4]["best_cost"] is None  # null, as in metrics.json
    assert json_float(d["subregions"][4]["best_cost"]) == np.inf
    sub = json.loads((tmp_path / "subregions" / "0004.json").read_text())
    assert sub["best_cost"] is None and None in sub["history"]
    assert "Infinity" not in result_json(tmp_path) and '"inf"' not in result_json(tmp_path)
    assert_same(r, load_tuning(tmp_path))


def test_checkpoints_with_legacy_inf_strings_still_load(tmp_path):
    """Checkpoints of older versions wrote non-finite costs as "inf": still trusted."""
    r = run_tuning(small_spec(), NaNSometimes(), out_dir=tmp_path)
    path = tmp_path / "subregions" / "0004.json"
    d = json.loads(path.read_text())
    d["best_cost"] = "inf"
    d["history"] = ["inf" if v is None else v for v in d["history"]]
    path.write_text(json.dumps(d))
    assert_same(r, load_tuning(tmp_path))
    assert json_float("inf") == np.inf and json_float(2.5) == 2.5
    for bad in ("abc", True, [1.0]):
        with pytest.raises(ValueError):
            json_float(bad)


# ----------------------------------------------------------------------------- executors
def test_executors_give_identical_results(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = small_spec(chunk_size=3)
    obj = EarlyStopRastrigin()
    ref = run_tuning(spec, obj)
    with ProcessExecutor(2) as ex:
        pr = run_tuning(spec, obj, executor=ex, out_dir=tmp_path / "proc")
    assert_same(ref, pr)
    with (
        distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        with DaskExecutor(client=client) as ex:
            dr = run_tuning(spec, obj, executor=ex)
    assert_same(ref, dr)
    assert_same(ref, load_tuning(tmp_path / "proc"))


def test_make_executor():
    assert isinstance(make_executor(), SerialExecutor)
    assert isinstance(make_executor(0), SerialExecutor)
    assert isinstance(make_executor(1), SerialExecutor)
    ex = make_executor(3)
    assert isinstance(ex, ProcessExecutor) and ex.workers == 3
    ex.close()
    with pytest.raises(ConfigError):
        make_executor(-1)
    with pytest.raises(ConfigError):
        make_executor(2, dask="tcp://127.0.0.1:1")


def _square(x):
    return x * x


def _numba_env(_):
    return os.environ.get("NUMBA_NUM_THREADS")


def test_worker_numba_threads():
    with ProcessExecutor(2) as ex:
        got = dict(ex.map_unordered(_numba_env, [0, 1]))
    assert got == {0: str(max(1, os.cpu_count() // 2)), 1: str(max(1, os.cpu_count() // 2))}


def test_dask_missing_is_config_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # makes "import distributed" fail
    with pytest.raises(ConfigError, match=r"pip install 'adaptquad\[dask\]'"):
        make_executor(dask="tcp://127.0.0.1:8786")


def test_worker_exception_propagates_and_pool_recovers():
    with ProcessExecutor(2) as ex:
        with pytest.raises(ConfigError, match="objective"):
            run_tuning(small_spec(), BadShape(), executor=ex)
        assert dict(ex.map_unordered(_square, [4])) == {0: 16}
        with pytest.raises(ZeroDivisionError):  # picklable exceptions keep their type
            dict(ex.map_unordered(_inverse, [1, 0, 2]))


def _inverse(x):
    return 1 / x


def _slow_square(x):
    time.sleep(0.5)
    return x * x


def test_executor_yields_all_indices():
    with ProcessExecutor(2) as ex:
        got = dict(ex.map_unordered(_square, range(7)))
        assert got == {i: i * i for i in range(7)}
        # the pool is reusable
        assert dict(ex.map_unordered(_square, [3])) == {0: 9}
    assert list(SerialExecutor().map_unordered(_square, [2, 3])) == [(0, 4), (1, 9)]


def test_process_pool_abandoned_leaves_no_workers():
    ex = ProcessExecutor(2)
    it = ex.map_unordered(_slow_square, range(6))
    next(it)
    procs = list(ex._pool._processes.values())
    assert procs
    it.close()  # what happens on KeyboardInterrupt in the caller's loop
    for p in procs:
        assert not p.is_alive()
    assert ex._pool is None
    ex.close()


# ----------------------------------------------------------------------------- out_dir
def test_files_written(tmp_path):
    spec = small_spec()
    seen = []
    r = run_tuning(spec, Rastrigin(), out_dir=tmp_path, progress=lambda d, t: seen.append((d, t)))
    assert seen == [(i, 8) for i in range(1, 9)]
    assert json.loads((tmp_path / "spec.json").read_text()) == spec.to_json_dict()
    d = json.loads(result_json(tmp_path))
    assert d["best_cost"] == r.best_cost and d["best_subregion"] == r.best_subregion
    assert d["n_evaluations"] == 8 * 44 and d["seed"] == 42
    assert d["spec"] == spec.identity() and "chunk_size" not in d["spec"]
    assert len(d["subregions"]) == 8
    sub = json.loads((tmp_path / "subregions" / "0003.json").read_text())
    assert sub["index"] == 3
    assert sub["bounds"] == [[0.0, 1.0], [1.0, 2.0], [1.0, 2.0]]
    assert list(sub["best_gains"]) == ["lambda", "gamma1", "k_d"]
    assert len(sub["history"]) == 11 and sub["n_evaluations"] == 44
    with np.load(tmp_path / "subregions" / "0003.npz") as z:
        np.testing.assert_array_equal(z["positions"], r.subregions[3].pso.history_positions)
        assert z["costs"].shape == (11, 4)
    assert not [p for p in (tmp_path / "subregions").iterdir() if p.name.startswith(".")]


def test_resume_after_deleting_two_subregions(tmp_path):
    spec = small_spec()
    run_tuning(spec, Rastrigin(), out_dir=tmp_path)
    before = result_json(tmp_path)
    os.remove(tmp_path / "subregions" / "0002.json")
    os.remove(tmp_path / "subregions" / "0006.npz")
    obj = Counting()
    from adaptquad.errors import AdaptquadWarning

    with pytest.warns(AdaptquadWarning, match="0006.npz is missing"):  # a half-deleted pair
        again = run_tuning(
            small_spec(chunk_size=2),
            obj,
            out_dir=tmp_path,  # other chunking: same results
        )
    assert obj.calls == 11 and obj.rows == 2 * 4 * 11  # only the two missing ones, as one chunk
    assert result_json(tmp_path) == before
    assert_same(again, run_tuning(spec, Rastrigin()))


def test_interrupted_run_keeps_finished_and_resumes(tmp_path):
    spec = small_spec()
    ref = run_tuning(spec, Rastrigin(), out_dir=tmp_path / "ref")
    obj = Counting(interrupt_at=3 * 11 + 5)  # during subregion 3
    with pytest.raises(KeyboardInterrupt):
        run_tuning(spec, obj, out_dir=tmp_path / "run")
    files = sorted(p.name for p in (tmp_path / "run" / "subregions").iterdir())
    assert files == ["0000.json", "0000.npz", "0001.json", "0001.npz", "0002.json", "0002.npz"]
    assert not (tmp_path / "run" / "result.json").exists()
    obj2 = Counting()
    res = run_tuning(spec, obj2, out_dir=tmp_path / "run")
    assert obj2.calls == 5 * 11
    assert result_json(tmp_path / "run") == result_json(tmp_path / "ref")
    assert_same(ref, res)


def test_different_spec_raises_unless_force(tmp_path):
    run_tuning(small_spec(), Rastrigin(), out_dir=tmp_path)
    with pytest.raises(ResultExistsError, match="different spec"):
        run_tuning(small_spec(seed=1), Rastrigin(), out_dir=tmp_path)
    with pytest.raises(ResultExistsError):
        run_tuning(small_spec(metadata={"scenario": "other"}), Rastrigin(), out_dir=tmp_path)
    # chunk_size is not part of the identity
    run_tuning(small_spec(chunk_size=4), Rastrigin(), out_dir=tmp_path)
    r = run_tuning(small_spec(seed=1), Rastrigin(), out_dir=tmp_path, force=True)
    assert json.loads(result_json(tmp_path))["seed"] == 1
    assert_same(r, load_tuning(tmp_path))


def test_foreign_folder_without_spec(tmp_path):
    (tmp_path / "result.json").write_text("{}")
    with pytest.raises(ResultExistsError):
        run_tuning(small_spec(), Rastrigin(), out_dir=tmp_path)
