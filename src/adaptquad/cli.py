"""Command-line interface: ``adaptquad scenarios | simulate | montecarlo | tune | reproduce |
bench``.

The exit status of :func:`main`: 0 success, 2 bad input, an output folder that holds other results
or is in use, 1 other errors, 130 interrupted (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT); it never
raises and never prints a traceback.
Errors are one line on stderr, ``adaptquad: error: <message>``. A diverging flight is a result
(printed with its status), not an error. ``--quiet`` silences stdout and the progress bars;
bars are also off when stderr is not a terminal.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import __version__
from .errors import AdaptquadError, ConfigError, WorkerStartError

PROG = "adaptquad"


class _UsageError(Exception):
    """An argparse usage error, reported as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D102 - argparse hook
        raise _UsageError(message)


class _Console:
    """stdout/stderr writer honouring ``--quiet``."""

    def __init__(self, quiet: bool):
        self.quiet = quiet

    def out(self, text: str = "") -> None:
        if not self.quiet:
            print(text, file=sys.stdout, flush=True)

    def warn(self, text: str) -> None:
        if not self.quiet:
            print(f"{PROG}: warning: {text}", file=sys.stderr, flush=True)

    @property
    def bars(self) -> bool:
        """Progress bars wanted: not quiet and stderr is a terminal."""
        try:
            tty = sys.stderr.isatty()
        except (AttributeError, ValueError):
            tty = False
        return not self.quiet and tty


# ------------------------------------------------------------------------------ helpers
def parse_sets(items: list[str] | None) -> dict[str, Any]:
    """``["gains.lambda=0.8", ...]`` -> ``{"gains.lambda": 0.8}`` (values parsed as TOML)."""
    from .scenario import parse_value

    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("--set", item, "must be KEY=VALUE, e.g. --set gains.lambda=0.8")
        out[key] = parse_value(text.strip(), field=key)
    return out


def _out_dir(args, default: Path) -> Path:
    """``--out`` (not empty), else the default folder."""
    if args.out is None:
        return default
    if not args.out.strip():
        raise ConfigError("--out", args.out, "must be a folder path")
    return Path(args.out)


def _load(source: str, sets: dict[str, Any]):
    from .scenario import apply_overrides, load_scenario

    return apply_overrides(load_scenario(source), sets)


def _progress_bar(con: _Console, desc: str, total: int | None = None, unit: str = "subregion"
                  ) -> tuple[Callable[[int, int], None] | None, Callable[[], None]]:
    """A ``progress(n_done, n_total)`` callable driving a tqdm bar (with time left), and its
    closer; ``(None, no-op)`` when bars are off."""
    if not con.bars:
        return None, lambda: None
    from tqdm import tqdm

    state: dict[str, Any] = {}

    def make(n: int | None):
        return tqdm(total=n, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)

    if total is not None:
        state["bar"] = make(total)

    def progress(done: int, n_total: int) -> None:
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = make(n_total)
        if bar.total != n_total:
            bar.total = n_total
        bar.update(done - bar.n)

    def close() -> None:
        if "bar" in state:
            state["bar"].close()

    return progress, close


def _flight_line(label: str, result, folder: Path) -> str:
    import math

    from .performance import flight_metrics

    m = flight_metrics(result)

    def mx(name: str, scale: float = 1.0) -> str:
        v = m["outputs"][name]["max_abs_error"]
        return "n/a" if v is None or not math.isfinite(v) else f"{v * scale:.3g}"

    deg = 180.0 / math.pi
    form = m["index"]["form"]
    return (f"{label}: {m['status']} ({m['status_message']}), J ({form}) = "
            f"{m['index']['j']:.6g}, "
            f"max |e| z {mx('z')} m, phi {mx('phi', deg)} deg, theta {mx('theta', deg)} deg, "
            f"psi {mx('psi', deg)} deg -> {folder}")


# ------------------------------------------------------------------------------ commands
def _cmd_scenarios(args, con: _Console) -> int:
    from .scenario import list_scenarios

    rows = list_scenarios()
    width = max((len(n) for n, _ in rows), default=0)
    for name, desc in rows:
        con.out(f"{name:<{width}}  {desc}")
    return 0


def _cmd_simulate(args, con: _Console, argv: list[str]) -> int:
    from .outdir import open_output
    from .results import now_iso, write_flight
    from .scenario import apply_overrides
    from .simulate import build_params, check_flight_memory, simulate

    sc = _load(args.scenario, parse_sets(args.set))
    flights = [(None, sc)]
    if sc.variants:
        chosen = args.variant or [v.name for v in sc.variants]
        known = {v.name: v for v in sc.variants}
        for name in chosen:
            if name not in known:
                raise ConfigError("--variant", name,
                                  f"not a variant of {sc.name}; it has: {', '.join(known)}")
        flights = []
        for name in chosen:
            vsc = apply_overrides(sc, dict(known[name].set))
            flights.append((name, dataclasses.replace(vsc, variants=())))
    elif args.variant:
        raise ConfigError("--variant", args.variant[0], f"{sc.name} has no variants")
    if args.seed is not None and args.sample is None:
        raise ConfigError("--seed", args.seed, "is the seed of --sample; give --sample K too")
    if args.sample is not None:
        from .uncertainty import MAX_SAMPLES

        if not 0 <= args.sample < MAX_SAMPLES:
            raise ConfigError("--sample", args.sample, f"must be an integer in [0, "
                              f"{MAX_SAMPLES})")
        if args.seed is not None and args.seed < 0:
            raise ConfigError("--seed", args.seed, "must be an integer >= 0")
        if not sc.uncertainty.active:
            raise ConfigError("--sample", args.sample,
                              f"{sc.name} has no [uncertainty] section to draw samples from")
    default = sc.name if args.sample is None else f"{sc.name}-sample{args.sample}"
    out = _out_dir(args, Path("adaptquad-out") / default)
    for _, fsc in flights:  # every flight's inputs and memory, before the folder is touched
        build_params(fsc)
        check_flight_memory(fsc)
    command = [PROG, *argv]
    with open_output(out, "simulate", force=args.force) as claim:
        for name, fsc in flights:
            folder = out if name is None else out / name
            started = now_iso()
            result = simulate(fsc, sample=args.sample, seed=args.seed)
            write_flight(result, folder, command=command, force=args.force, started=started,
                         warn=con.warn)
            _warn_fallback_cost(result, con)
            con.out(_flight_line(sc.name if name is None else f"{sc.name}/{name}", result,
                                 folder))
        claim.complete()
    return 0


def _warn_fallback_cost(result, con: _Console) -> None:
    """Say so when the kernel replaced a non-finite J of a completed flight by its fallback
    (3 x the penalty); for a diverged flight the status says it."""
    import math

    from .kernels import names as K

    S = result.summary.raw[0]
    terms = float(S[K.S_SIVCL]) + float(S[K.S_SST]) + float(S[K.S_SLRS])
    if result.status_code == K.ST_OK and not math.isfinite(terms):
        con.warn(f"a term of J overflowed in this flight; J is reported as 3 x "
                 f"cost.paper_penalty = {result.cost:.6g}")


def _cmd_montecarlo(args, con: _Console, argv: list[str]) -> int:
    from .montecarlo import check_study_args, load_gain_set, run_study, write_study
    from .outdir import open_output
    from .results import now_iso

    sc = _load(args.scenario, parse_sets(args.set))
    seed = sc.uncertainty.seed if args.seed is None else args.seed
    check_study_args(args.samples, seed)
    if args.record < 0:
        raise ConfigError("--record", args.record, "must be an integer >= 0")
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", args.workers, "must be an integer >= 1")
    sets = [load_gain_set(p) for p in args.gains or []]
    if not sc.uncertainty.active:
        con.warn(f"{sc.name} has no [uncertainty] section: every sample is the same flight")
    out = _out_dir(args, Path("adaptquad-out") / f"{sc.name}-montecarlo")
    started = now_iso()
    n_sets = 1 + len(sets)
    with open_output(out, "montecarlo", force=args.force, resume=True) as claim:
        bar, close = _progress_bar(con, f"montecarlo {sc.name}", None, unit="chunk")
        try:
            study = run_study(sc, args.samples, seed=seed, gain_sets=sets, record=args.record,
                              workers=args.workers, dask=args.dask, out_dir=out, progress=bar)
        finally:
            close()
        summary = write_study(study, out, command=[PROG, *argv], started=started)
        claim.complete()
    con.out(f"{sc.name}: {args.samples} samples x {n_sets} gain set(s), seed {seed} -> {out}")
    for label, e in summary["gain_sets"].items():
        lo, hi = e["success_interval95"]
        j = e["metrics"]["j"]
        tz = e["metrics"]["settling_z_s"]
        con.out(f"  {label}: success {100 * e['success_rate']:.1f} % [{100 * lo:.1f}, "
                f"{100 * hi:.1f}], diverged {e['diverged']}, J mean {j['mean']:.6g} CVaR95 "
                f"{j['cvar95']:.6g}, z settling median {tz['median']:.3g} s p95 "
                f"{tz['p95']:.3g} s; worst J: sample {j['worst_sample']}")
    return 0


_TUNING_FLAGS = ("subregions", "particles", "iterations", "seed", "method", "budget")


def _gains_text(g: dict) -> str:
    """``lambda = 0.8, ...``; per-channel gains equal on all four channels shown once; design
    choices by name."""
    from .robust import describe

    groups: dict[str, list] = {}
    for k, v in g.items():
        groups.setdefault(k.partition(".")[0], []).append((k, v))
    parts = []
    for base, items in groups.items():
        vals = {v for _, v in items}
        if len(items) == 4 and len(vals) == 1 and all("." in k for k, _ in items):
            parts.append(f"{base} = {items[0][1]:.4g}")
        else:
            parts.append(describe(dict(items)))
    return ", ".join(parts)


def _tune_robust(args, con: _Console, argv: list[str], sc, out: Path) -> int:
    from .fileio import write_json
    from .outdir import open_output
    from .results import now_iso, provenance
    from .robust import check_budget, tune_robust

    sc.check_tuning()  # before the folder is touched
    check_budget(sc)
    started = now_iso()
    with open_output(out, "tune", force=args.force, resume=True, rerun_complete=True) as claim:
        bar, close = _progress_bar(con, f"tune {sc.name} ({sc.tuning.method})", None,
                                   unit="flight")
        try:
            res = tune_robust(sc, out, workers=args.workers, dask=args.dask, progress=bar,
                              force=args.force)
        finally:
            close()
        claim.begin()
        tuned = _write_tuned(out, sc, res["chosen_gains"], con)
        write_json(out / "provenance.json",
                   provenance(command=[PROG, *argv], scenario=sc.name, seed=sc.tuning.seed,
                              started=started))
        claim.complete()
    con.out(f"{sc.name}: {sc.tuning.method}, {res['flights_used']} flights "
            f"({res['candidates_evaluated']} candidates x {res['samples_per_candidate']} "
            f"samples), best training {res['aggregate']} J = {res['best_cost']:.6g}")
    val = res.get("validation")
    if val:
        con.out(f"validated on {val['samples']} held-out samples (stream {val['stream']}, "
                f"seed {val['seed']}), {val['aggregate']} of J (cost.form = "
                f"{sc.cost.form}):")
        for r in val["candidates"]:
            mark = "*" if r["label"] == val["chosen"]["label"] else " "
            con.out(f" {mark} {r['label']:<12} mean {r['mean']:.5g}  CVaR95 {r['cvar95']:.5g}  "
                    f"success {100 * r['success_rate']:.1f} %  diverged {r['diverged']}  "
                    f"({_gains_text(r['gains'])})")
    con.out(f"chosen: {_gains_text(res['chosen_gains'])} -> {out / 'result.json'}")
    if tuned:
        con.out(f"the tuned scenario: {tuned} (adaptquad simulate {tuned})")
    return 0


def _write_tuned(out: Path, sc, gains: dict, con: _Console) -> Path | None:
    """``out/tuned.toml`` (api.write_tuned); None, with a warning line, when a scenario file
    cannot hold the gains (a gain of 0)."""
    from .api import write_tuned

    try:
        return write_tuned(out, sc, gains)
    except ConfigError as exc:
        con.warn(f"no tuned.toml: {_one_line(exc)}")
        return None


def _cmd_tune(args, con: _Console, argv: list[str]) -> int:
    from .fileio import write_json
    from .outdir import open_output
    from .results import now_iso, provenance

    sets = parse_sets(args.set)
    for flag in _TUNING_FLAGS:
        v = getattr(args, flag)
        if v is not None:
            sets[f"tuning.{flag}"] = v
    sc = _load(args.scenario, sets)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", args.workers, "must be an integer >= 1")
    out = _out_dir(args, Path("adaptquad-out") / f"{sc.name}-tune")
    from .objective import tuning_ratio

    tuning_ratio(sc, sc.tuning.dt_s)  # before the folder is touched
    if sc.tuning.robust:
        return _tune_robust(args, con, argv, sc, out)
    from .objective import check_tuning_memory, tune_scenario

    check_tuning_memory(sc, args.workers, "--workers")
    started = now_iso()
    n_sub = sc.tuning.subregions ** len(sc.tuning.parameters)
    with open_output(out, "tune", force=args.force, resume=True, rerun_complete=True) as claim:
        progress, close = _progress_bar(con, f"tune {sc.name}", n_sub)
        try:
            result = tune_scenario(sc, out, workers=args.workers, dask=args.dask,
                                   progress=progress, force=args.force)
        finally:
            close()
        claim.begin()
        data = result.to_json_dict()
        write_json(out / "result.json", data)
        tuned = _write_tuned(out, sc, result.best_gains, con)
        write_json(out / "provenance.json",
                   provenance(command=[PROG, *argv], scenario=sc.name, seed=sc.tuning.seed,
                              started=started))
        claim.complete()
    gains_text = ", ".join(f"{k} = {v:.6g}" for k, v in result.best_gains.items())
    con.out(f"{sc.name}: best J = {result.best_cost:.6g} at {gains_text} -> "
            f"{out / 'result.json'}")
    if tuned:
        con.out(f"the tuned scenario: {tuned} (adaptquad simulate {tuned})")
    return 0


def _cmd_reproduce(args, con: _Console, argv: list[str]) -> int:
    out = _out_dir(args, Path("reproduction"))
    from .report import reproduce

    path = reproduce(out, quick=args.quick, progress=con.bars, force=args.force)
    con.out(f"reproduction written to {path}")
    return 0


def _cmd_bench(args, con: _Console, argv: list[str]) -> int:
    if args.flights is not None and args.flights < 1:
        raise ConfigError("--flights", args.flights, "must be an integer >= 1")
    from . import bench

    kwargs: dict[str, Any] = {}
    if args.flights is not None:
        bench.check_bench_memory(args.flights, "--flights")
        kwargs["n_flights"] = args.flights
    if args.out and Path(args.out).is_dir():
        raise ConfigError("--out", args.out, "must be a file to write the JSON to, not a folder")
    data = bench.run_bench(trig=args.trig, **kwargs)
    if args.json:
        from .fileio import json_text

        con.out(json_text(data).rstrip("\n"))
    else:
        con.out(bench.format_report(data).rstrip("\n"))
    if args.out:  # after printing: a write that fails loses nothing
        from .fileio import write_json

        write_json(args.out, data)  # also under --quiet
    return 0


# ------------------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    """The argument parser (usage errors raise instead of exiting)."""
    p = _Parser(prog=PROG, description="Robust adaptive control of quadrotors: simulate the "
                "paper's flights, study them under uncertainty, tune the gains, reproduce the "
                "paper.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="print nothing on stdout and show no progress bar")
    # the same flag after the subcommand; SUPPRESS keeps the global value when it is absent
    quiet = _Parser(add_help=False)
    quiet.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                       help="print nothing on stdout and show no progress bar")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    sub.add_parser("scenarios", parents=[quiet], help="list the built-in scenarios",
                   description="One line per built-in scenario: name and description.")

    def scenario_args(sp):
        sp.add_argument("scenario", metavar="SCENARIO|FILE.toml",
                        help="a built-in scenario name (see 'adaptquad scenarios') or a TOML file")
        sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a field, e.g. --set gains.lambda=0.8 "
                             "(value in TOML syntax; repeatable)")
        sp.add_argument("--out", metavar="DIR", help="output folder")
        sp.add_argument("--force", action="store_true",
                        help="replace the content of the output folder (results of any earlier "
                             "run; never merged with them)")

    def executor_args(sp):
        ex = sp.add_mutually_exclusive_group()
        ex.add_argument("--workers", type=int, metavar="N", help="local worker processes")
        ex.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address")

    sp = sub.add_parser("simulate", parents=[quiet], help="run a scenario's flight(s)",
                        description="Run the flight of a scenario, or each of its variants "
                        "(each into its own sub-folder), and write the result folder(s). "
                        "Default output: adaptquad-out/<scenario-name>.")
    scenario_args(sp)
    sp.add_argument("--variant", action="append", metavar="NAME",
                    help="run only this variant (repeatable; default: all)")
    sp.add_argument("--sample", type=int, metavar="K",
                    help="fly sample K of the scenario's [uncertainty] (as in montecarlo)")
    sp.add_argument("--seed", type=int, metavar="S",
                    help="seed of --sample (default: uncertainty.seed)")

    sp = sub.add_parser("montecarlo", parents=[quiet], help="Monte-Carlo robustness study",
                        description="Fly N samples of the scenario's [uncertainty] with its own "
                        "gains and every --gains set (the same samples for each), and write "
                        "samples.csv, summary.json and figures. Rerunning on an unfinished "
                        "folder resumes it. Default output: "
                        "adaptquad-out/<scenario-name>-montecarlo.")
    scenario_args(sp)
    sp.add_argument("--samples", type=int, default=1000, metavar="N",
                    help="number of samples (default 1000)")
    sp.add_argument("--seed", type=int, metavar="S", help="seed (default: uncertainty.seed)")
    sp.add_argument("--gains", action="append", metavar="FILE",
                    help="a tune result.json or a TOML file of gains (repeatable)")
    sp.add_argument("--record", type=int, default=200, metavar="N",
                    help="record the first N samples for the envelope figure (default 200)")
    executor_args(sp)

    sp = sub.add_parser("tune", parents=[quiet], help="tune the gains",
                        description="Search the gains over the scenario's [tuning] space with "
                        "tuning.method (the flags override its fields): robust scoring on the "
                        "scenario's [uncertainty] and held-out validation against the paper's "
                        "gains, or, for method paper-pso with a linear scale, the paper's "
                        "subregion PSO. Writes DIR/result.json; rerunning on a folder with an "
                        "unfinished run resumes it. "
                        "Default output: adaptquad-out/<scenario-name>-tune.")
    scenario_args(sp)
    sp.add_argument("--subregions", type=int, metavar="K", help="divisions per axis")
    sp.add_argument("--particles", type=int, metavar="N", help="particles per subregion")
    sp.add_argument("--iterations", type=int, metavar="N", help="PSO iterations")
    sp.add_argument("--seed", type=int, metavar="S", help="random seed")
    sp.add_argument("--method", metavar="NAME",
                    help="cmaes | de | spso | random | paper-pso (tuning.method)")
    sp.add_argument("--budget", type=int, metavar="FLIGHTS",
                    help="flights to spend (tuning.budget; robust tuning)")
    executor_args(sp)

    sp = sub.add_parser("reproduce", parents=[quiet], help="reproduce the paper's results",
                        description="Run the paper's simulations and tuning and write figures, "
                        "tables and a report into one folder (default: reproduction).")
    sp.add_argument("--out", metavar="DIR", help="output folder")
    sp.add_argument("--quick", action="store_true", help="a reduced, fast run")
    sp.add_argument("--force", action="store_true",
                    help="replace an existing reproduction (its folder's content)")

    sp = sub.add_parser("bench", parents=[quiet], help="benchmark the batch kernel",
                        description="Time the compiled batch simulation.")
    sp.add_argument("--flights", type=int, metavar="N", help="number of flights")
    sp.add_argument("--json", action="store_true", help="print the result as JSON")
    sp.add_argument("--out", metavar="FILE",
                    help="also write the result as JSON to FILE (even with --quiet)")
    sp.add_argument("--trig", choices=("auto", "libm", "angle-sum"), default="auto",
                    help="the kernel's simulation.trig (default auto: the angle sum on sim3's "
                         "eq. 6)")
    return p


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class _Terminated(KeyboardInterrupt):
    """SIGTERM, SIGHUP or SIGQUIT, raised in the main thread so that the run stops as on Ctrl-C
    (workers terminated, folders left resumable)."""


def _raise_terminated(signum, frame):  # noqa: ARG001 - signal handler signature
    signal.signal(signum, signal.SIG_DFL)  # a second one ends the process at once
    raise _Terminated(signal.Signals(signum).name)


@contextlib.contextmanager
def _signals_as_interrupts():
    """SIGTERM, SIGHUP and SIGQUIT raise _Terminated while the command runs (main thread
    only)."""
    saved = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None), getattr(signal, "SIGQUIT", None)):
        if sig is None:
            continue
        try:
            saved[sig] = signal.signal(sig, _raise_terminated)
        except ValueError:  # not the main thread
            pass
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _quiet_numerics(con: _Console):
    """Numpy floating-point warnings and third-party warnings never reach the terminal (the
    numeric parts report overflows as statuses or validation errors); adaptquad's own warnings
    are one line each."""
    import warnings

    import numpy as np

    from .errors import AdaptquadWarning

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
        con.warn(_one_line(message) if isinstance(message, BaseException) else
                 " ".join(str(message).split()))

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", AdaptquadWarning)
        warnings.showwarning = show
        yield


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    con = _Console(args.quiet)
    commands = {"scenarios": lambda: _cmd_scenarios(args, con),
                "simulate": lambda: _cmd_simulate(args, con, argv),
                "tune": lambda: _cmd_tune(args, con, argv),
                "montecarlo": lambda: _cmd_montecarlo(args, con, argv),
                "reproduce": lambda: _cmd_reproduce(args, con, argv),
                "bench": lambda: _cmd_bench(args, con, argv)}
    try:
        with _signals_as_interrupts(), _quiet_numerics(con):
            return commands[args.command]()
    except WorkerStartError as exc:  # not bad input: a worker died or could not start
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except AdaptquadError as exc:  # ConfigError, ResultExistsError, ...
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        why = f" ({exc.args[0]})" if isinstance(exc, _Terminated) and exc.args else ""
        print(f"{PROG}: interrupted{why}; results written so far are kept and a rerun resumes "
              "or replaces them", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except (MemoryError, OverflowError) as exc:  # e.g. a huge simulation.duration_s / dt_s
        print(f"{PROG}: error: the run is too large ({type(exc).__name__}: {_one_line(exc)}); "
              "reduce simulation.duration_s or raise simulation.dt_s / record_every",
              file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: still one line, never a traceback on the terminal
        print(f"{PROG}: error: internal error, please report it: {type(exc).__name__}: "
              f"{_one_line(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
