"""The paper reproduction: Sims 1-3, the Table 2 tuning for its four weight settings, every figure
and a report (REPORT.md) with the paper's numbers beside ours, in one folder.

``reproduce(out_dir)`` runs the paper's budget (125 subregions x 8 particles x 101 swarm
evaluations per weight setting); ``quick=True`` a reduced one for a first look. Every step writes
its results as it finishes; running again on the same folder resumes the tuning runs.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .fileio import write_atomic
from .scenario import OUTPUTS, Tuning, load_scenario

# Table 2 of the paper, as printed (the 4th line of row 1 is missing in the paper; row 2's
# 4th line is printed in row 3's first line; see docs/paper-deviations.md).
PAPER_TABLE2 = [
    {"weights": (1, 1, 1), "lambda": 0.8193, "gamma1": 0.3193, "k_d": 0.5686,
     "best_cost": 1.1394e3, "lrc": [7.6490e5, 7.6461e5, 7.6483e5, None],
     "su": [0.0, 0.0, 0.0, None], "st": [6.0, 3.5, 3.5, None]},
    {"weights": (2, 1, 1), "lambda": 0.0092, "gamma1": 86.5552, "k_d": 49.9927,
     "best_cost": 1.1137e7, "lrc": [7.8468e5, 7.8415e5, 7.8457e5, 7.8403e5],
     "su": [0.0, 0.0, 0.0, 0.0], "st": [10.35, 10.5, 10.5, 9.45]},
    {"weights": (1, 2, 1), "lambda": 0.7736, "gamma1": 0.5856, "k_d": 0.7287,
     "best_cost": 3.0857e6, "lrc": [7.6491e5, 7.6461e5, 7.6484e5, 7.6455e5],
     "su": [8.2282e3, 6.3795e3, 5.6198e3, 6.5092e3], "st": [5.85, 3.70, 3.70, 3.71]},
    {"weights": (1, 1, 2), "lambda": 49.5278, "gamma1": 58.5297, "k_d": 35.1219,
     "best_cost": 5.8771e8, "lrc": [3.5155e6, 2.7896e6, 3.0906e6, 3.2080e6],
     "su": [1.8067e8, 1.0058e8, 1.3848e8, 1.4277e8], "st": [0.16, 0.06, 0.06, 0.06]},
]


# Sim 1 under limits: after 20 s the true mass (1.2-1.3 x) needs more than the rotors' 9.75 N at
# the bottom of the altitude sine, so tracking is compared on 5-20 s as well
SIM1_WINDOWS = {"5-20 s": (5.0, 20.0)}


# The reproduction's budget is a [tuning] section (scenario.Tuning, the one budget type): its
# subregion-PSO fields are set on the Table 2 runs, its robust-tuning fields on the "Tuning beyond
# the paper" runs. PAPER_BUDGET is the paper's (the Table 2 runs) and, for the robust runs, a
# budget below `adaptquad tune sim3-uncertain`'s default (80,000 flights, 32 raced, 10 validated)
# so that the reproduction's ten robust runs stay within minutes; QUICK_BUDGET a first look.
PSO_FIELDS = ("subregions", "particles", "iterations")
ROBUST_FIELDS = ("budget", "validation_samples", "rescore_top", "rescore_samples",
                 "validate_top")
PAPER_BUDGET = Tuning(subregions=5, particles=8, iterations=100, budget=30_000,
                      validation_samples=1000, rescore_top=16, rescore_samples=256,
                      validate_top=5)
QUICK_BUDGET = Tuning(subregions=2, particles=8, iterations=15, budget=6000,
                      validation_samples=300, rescore_top=8, rescore_samples=128,
                      validate_top=3)
ROBUST_SAMPLES = 1000  # Monte-Carlo samples of the robustness section


def with_budget(sc, budget: Tuning, names: tuple[str, ...]):
    """``sc`` with the ``names`` fields of its [tuning] section taken from ``budget``."""
    return sc.replace(**{f"tuning.{n}": getattr(budget, n) for n in names})


def budget_text(b: Tuning, robust_samples: int = ROBUST_SAMPLES) -> str:
    """The reproduction's budget in words (REPORT.md)."""
    return (f"{b.subregions}^3 subregions x {b.particles} particles x {b.iterations + 1} swarm "
            f"evaluations per Table 2 tuning run; {b.budget} flights per robust tuning run (the "
            f"best {b.rescore_top} candidates re-scored on {b.rescore_samples} samples, the "
            f"best {b.validate_top} of them validated on {b.validation_samples} held-out "
            f"samples); {robust_samples} "
            "Monte-Carlo samples per robustness configuration")


def _fmt(x, digits=4) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-2:
        return f"{x:.{digits}e}"
    return f"{x:.{digits}g}"


def _band(tol) -> str:
    """The settling band as text: "0.01 m / 0.01 rad" (z; the angles, one value if equal)."""
    z, *ang = (float(x) for x in tol)
    angles = f"{ang[0]:g} rad" if len(set(ang)) == 1 else " / ".join(f"{a:g}" for a in ang) \
        + " rad"
    return f"{z:g} m / {angles}"


class _Progress:
    """A tqdm bar over the steps of the reproduction (silent when disabled)."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="reproduce", unit="step")

    def step(self, label: str, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(label)
            self.bar.update(n)

    def subregions(self, label: str):
        """A progress callback (n_done, n_total) for one tuning run, on a second bar."""
        if self.bar is None:
            return None
        from tqdm import tqdm

        state = {}

        def update(n_done: int, n_total: int) -> None:
            bar = state.get("bar")
            if bar is None:
                bar = state["bar"] = tqdm(total=n_total, desc=label, unit="subregion",
                                          leave=False, position=1)
            bar.n = n_done
            bar.refresh()
            if n_done >= n_total:
                bar.close()

        return update

    def note(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _flight(result, folder: Path, command: str | None, windows=None):
    from .performance import flight_metrics
    from .results import write_flight

    write_flight(result, folder, command=command, force=True)
    return flight_metrics(result, windows=windows)


# trajectories of the reproduction are recorded every 10 ms (figures and CSV files); the
# whole-flight metrics and the index come from the kernel's online sums at every sample
RECORD_EVERY = 10


def _load(name: str):
    return load_scenario(name).replace(**{"simulation.record_every": RECORD_EVERY})


def reproduce(out_dir: str | Path = "reproduction", quick: bool = False, progress: bool = True,
              force: bool = False, budget: Tuning | None = None,
              settings: tuple[int, ...] = (0, 1, 2, 3), workers: int | None = None) -> Path:
    """Run the whole reproduction into ``out_dir``; return the path of REPORT.md.

    An interrupted reproduction is resumed (finished tuning subregions are kept); a finished
    one raises ResultExistsError unless ``force`` is true, which replaces the folder's content.
    The folder follows the output-folder protocol of :mod:`adaptquad.outdir`.
    """
    from .outdir import open_output

    out = Path(out_dir)
    with open_output(out, "reproduce", force=force, resume=True) as folder:
        path = _reproduce(out, quick, progress, budget, settings, workers)
        folder.complete()
    return path


def _reproduce(out: Path, quick: bool, progress: bool, budget: Tuning | None,
               settings: tuple[int, ...], workers: int | None) -> Path:
    from . import plots
    from .kernels import compile_drivers, compile_in_background
    from .objective import tune_scenario
    from .simulate import simulate

    report_path = out / "REPORT.md"
    out.mkdir(parents=True, exist_ok=True)
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    budget = budget or (QUICK_BUDGET if quick else PAPER_BUDGET)
    bar = _Progress(total=11 + 2 * len(settings), enabled=progress)
    started = time.time()
    sections: list[str] = []
    baselines = None
    try:
        compile_drivers(REPORT_CONTROLLERS[:1], log=bar.note)  # (with an empty cache ~17 s)
        # the baselines fly only in the last section: their drivers compile in a worker process
        # while this one flies the rest (started after the adaptive driver, which then has
        # both cores; the first sections fly single flights, on one)
        baselines = compile_in_background(REPORT_CONTROLLERS[1:], log=bar.note)
        bar.step("kernels")
        # ---------------- Sim 1 ----------------
        sc1 = _load("sim1")
        r1 = simulate(sc1)
        m1 = _flight(r1, out / "sim1" / "paper", "reproduce", windows=SIM1_WINDOWS)
        sc1d = sc1.replace(**{"gains.gamma1": [0.3193, 1000.0, 1000.0, 1000.0]})
        r1d = simulate(sc1d)
        m1d = _flight(r1d, out / "sim1" / "diagonal-gamma1", "reproduce")
        plots.save_figure(plots.plot_tracking(r1), figdir / "fig2_sim1_tracking.png")
        plots.save_figure(plots.plot_estimates(r1, r1d, labels=["Gamma1 = 0.3193 I",
                                                                "Gamma1 = diag(0.3193, 1000, "
                                                                "1000, 1000)"]),
                          figdir / "fig3_sim1_estimates.png")
        bar.step("sim1")
        # Sim 1 under rotor limits: without and with anti-windup (errata 13)
        lim_rows = []
        for aw in ("none", "freeze", "projection", "both"):
            sc = sc1.replace(**{"rotors.limits": True, "adaptation.antiwindup": aw})
            r = simulate(sc)
            m = _flight(r, out / "sim1" / f"limits-antiwindup-{aw}", "reproduce",
                        windows=SIM1_WINDOWS)
            lim_rows.append((aw, r, m))
        bar.step("sim1 limits")
        sections.append(_sim1_section(r1, m1, r1d, m1d, lim_rows))

        # ---------------- Sim 2 ----------------
        sc2 = _load("sim2")
        r_on = simulate(sc2.replace(**{"observer.enabled": True}))
        r_off = simulate(sc2.replace(**{"observer.enabled": False}))
        m_on = _flight(r_on, out / "sim2" / "observer-on", "reproduce")
        m_off = _flight(r_off, out / "sim2" / "observer-off", "reproduce")
        plots.save_figure(plots.plot_disturbance(r_on), figdir / "fig4_sim2_disturbance.png")
        plots.save_figure(plots.plot_hover_comparison(r_on, r_off), figdir / "fig5_sim2_hover.png")
        plots.save_figure(plots.plot_xy(r_on, r_off), figdir / "fig6_sim2_xy.png")
        bar.step("sim2")
        sections.append(_sim2_section(r_on, m_on, r_off, m_off))

        # ---------------- Sim 3: paper gains ----------------
        sc3 = _load("sim3")
        r3p = simulate(sc3)
        m3p = _flight(r3p, out / "sim3" / "paper-row1-gains", "reproduce")
        r3p_nd = simulate(sc3.replace(**{"disturbance.enabled": False}))
        m3p_nd = _flight(r3p_nd, out / "sim3" / "paper-row1-gains-no-disturbance", "reproduce")
        bar.step("sim3 paper gains")

        # ---------------- Table 2: tuning ----------------
        rows = []
        for idx in settings:
            paper = PAPER_TABLE2[idx]
            a, b, c = paper["weights"]
            sc = with_budget(sc3.replace(**{"cost.a": float(a), "cost.b": float(b),
                                            "cost.c": float(c)}), budget, PSO_FIELDS)
            tdir = out / "table2" / f"setting-{idx + 1}"
            res = tune_scenario(sc, tdir, workers=workers, force=False,
                                progress=bar.subregions(f"Table 2 row {idx + 1}"))
            resd = res.to_json_dict()
            bar.step(f"tuning {idx + 1}")
            gains = {k: float(v) for k, v in resd["best_gains"].items()}
            rb = simulate(sc, gains=gains)
            mb = _flight(rb, tdir / "best-flight", "reproduce")
            if idx == settings[0]:
                plots.save_figure(plots.plot_tracking(rb), figdir / "fig8_sim3_outputs.png")
                plots.save_figure(plots.plot_rotors(rb), figdir / "fig9_sim3_rotors.png")
                _fig7(res, figdir, plots)
            rows.append((idx, paper, resd, mb, _landmarks(sc, paper)))
            bar.step(f"best flight {idx + 1}")
        # the normalised index (errata 16): each term divided by a reference value
        scn = with_budget(sc3.replace(**{"cost.normalise": True, **normalised_refs(sc3)}),
                          budget, PSO_FIELDS)
        ndir = out / "table2" / "normalised"
        resn = tune_scenario(scn, ndir, workers=workers, force=False,
                             progress=bar.subregions("normalised index"))
        resnd = resn.to_json_dict()
        rn = simulate(scn, gains={k: float(v) for k, v in resnd["best_gains"].items()})
        mn = _flight(rn, ndir / "best-flight", "reproduce")
        plots.save_figure(plots.plot_tracking(rn), figdir / "fig8n_sim3_outputs_normalised.png")
        plots.save_figure(plots.plot_rotors(rn), figdir / "fig9n_sim3_rotors_normalised.png")
        bar.step("normalised index")
        sections.append(_sim3_section(m3p, m3p_nd, rows, budget))
        sections.append(_normalised_section(scn, resnd, mn, _landmarks(scn, None)))
        sections.append(_robustness_section(out, figdir, ROBUST_SAMPLES))
        bar.step("robustness")
        text, tuned = _tuning_section(out, figdir, budget)
        sections.append(text)
        bar.step("tuning beyond the paper")
        baselines.wait()
        sections.append(_controllers_section(out, figdir, budget, tuned))
        bar.step("controllers")
        plots.save_figure(plots.plot_tracking(r3p), figdir / "sim3_paper_gains_outputs.png")
        plots.save_figure(plots.plot_rotors(r3p), figdir / "sim3_paper_gains_rotors.png")
        bar.step("figures")
    finally:
        if baselines is not None:
            baselines.cancel()
        bar.close()
    text = _report_text(sections, budget, time.time() - started)
    write_atomic(report_path, lambda fh: fh.write(text))
    return report_path


ROBUST_CONFIGS = (
    ("observer on (estimate model)", {}),
    ("observer on (nominal model)", {"observer.model": "nominal", "observer.gamma_model":
                                     "nominal"}),
    ("observer off", {"observer.enabled": False}),
    ("oracle observer (true model)", {"observer.model": "true",
                                      "uncertainty.oracle_observer": True}),
)


def _robustness_section(out: Path, figdir: Path, n: int) -> str:
    """The paper's Table 2 row-1 gains on sim3-uncertain, observer variants on the same
    samples: summary table and ECDF / envelope figures."""
    from . import plots
    from .montecarlo import combine, run_study, write_study

    base = _load("sim3-uncertain")
    studies = {}
    for label, sets in ROBUST_CONFIGS:
        studies[label] = run_study(base.replace(**sets), n)
    st = combine(studies)
    summary = write_study(st, out / "robustness", command="reproduce", figures=False)
    plots.save_figure(plots.plot_ecdf(st), figdir / "robustness_ecdf.png")
    env = plots.plot_envelopes(st)
    if env is not None:
        plots.save_figure(env, figdir / "robustness_envelopes.png")
    unc = ", ".join(f"{k} {v}" for k, v in base.uncertainty.dists().items())
    lines = ["## Robustness: the paper's gains under uncertainty", "",
             f"Table 2 row-1 gains (Lambda = 0.8193, Gamma1 = 0.3193, K_D = 0.5686) on "
             f"`sim3-uncertain`, {n} samples (seed {st.seed}), every configuration on the same "
             f"samples. Drawn: {unc}. The controller's initial estimates stay 0.8 x nominal; "
             "the observer's model is the live estimate a_hat unless stated. The oracle row "
             "hands the observer the drawn plant (what sim3's `model = \"true\"` does): a "
             "bound, not a controller one could build.", "",
             "| configuration | success [95 % CI] | diverged | settled z / phi / theta / psi |"
             " z settling median / p95 [s] | J mean | J CVaR95 | worst sample |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for label, e in summary["gain_sets"].items():
        lo, hi = e["success_interval95"]
        sr = e["settled_rate"]
        tz = e["metrics"]["settling_z_s"]
        j = e["metrics"]["j"]
        lines.append(
            f"| {label} | {100 * e['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
            f"{e['diverged']} | " + " / ".join(f"{100 * sr[o]:.0f} %" for o in sr)
            + f" | {tz['median']:.2f} / {tz['p95']:.2f} | {_fmt(j['mean'])} | "
            f"{_fmt(j['cvar95'])} | {j['worst_sample']} |")
    lines += ["", "A flight succeeds when it completes and all four outputs end inside the "
              f"settling band ({_band(base.settling_tolerances())}); a never-settled output counts "
              f"the full {base.simulation.duration_s:g} s. "
              "Replay any sample with `adaptquad simulate sim3-uncertain --sample K` (add the "
              "configuration's `--set` overrides). Per-flight rows: `robustness/samples.csv`; "
              "statistics: `robustness/summary.json`.", "",
              "![ECDF](figures/robustness_ecdf.png)", "",
              "![envelopes](figures/robustness_envelopes.png)"]
    return "\n".join(lines)


TUNING_METHODS = ("cmaes", "de", "spso", "random", "paper-pso")


def _tuning_section(out: Path, figdir: Path, budget: Tuning) -> tuple[str, dict]:
    """Robust tuning on sim3-uncertain: every method at the same flight budget, validated on
    the same held-out samples, against the paper's row-1 gains."""
    from .robust import describe, tune_robust

    base = with_budget(_load("sim3-uncertain"), budget, ROBUST_FIELDS)
    from .robust import ablation

    rows, hist = [], {}
    paper = None
    default = base.tuning.method
    runs = [(m, "full") for m in TUNING_METHODS] + [(default, "no-adaptation"),
                                                   (default, "no-observer")]
    for m, ab in runs:
        label = m if ab == "full" else f"{m}, {ab.replace('-', ' ')}"
        r = tune_robust(ablation(base, ab).replace(**{"tuning.method": m}),
                        out / "tuning" / label.replace(", ", "-").replace(" ", "-"))
        ch = r["validation"]["chosen"]
        if ab == "full":
            paper = next(c for c in r["validation"]["candidates"]
                         if c["label"] == "paper row 1")
            hist[m] = r["history"]
        rows.append((label, r, ch))
    from . import plots

    plots.save_figure(plots.plot_tuning_history(
        hist, "Best-so-far against flights, sim3-uncertain"), figdir / "tuning_history.png")
    t = base.tuning
    lines = ["## Tuning beyond the paper", "",
             f"`adaptquad tune sim3-uncertain --method M --budget {budget.budget}` for "
             f"each method over sim3-uncertain's search space ({', '.join(t.parameters)}: the "
             f"gains on a log scale in [{t.lower[0]:g}, {t.upper[0]:g}] and four design "
             f"choices, docs/tuning.md), each candidate scored by the mean of the "
             f"tracking index (docs/tuning.md) over {t.samples} training samples of the "
             f"uncertainty (stream 1), the best {budget.rescore_top} re-scored on "
             f"{budget.rescore_samples}, the best {t.validate_top} of those validated on "
             f"{budget.validation_samples} held-out samples (stream 2), all on the same samples. "
             "The study over seeds behind the default method: docs/tuning.md.", "",
             "| method | flights | validated mean J | CVaR95 | success | diverged | chosen "
             "|", "| --- | --- | --- | --- | --- | --- | --- |"]
    for m, r, ch in rows:
        lines.append(f"| {m} | {r['flights_used']} | {_fmt(ch['mean'])} | "
                     f"{_fmt(ch['cvar95'])} | {100 * ch['success_rate']:.1f} % | "
                     f"{ch['diverged']} | {describe(ch['gains'])} |")
    lines.append(f"| paper's row-1 gains | - | {_fmt(paper['mean'])} | {_fmt(paper['cvar95'])} "
                 f"| {100 * paper['success_rate']:.1f} % | {paper['diverged']} | lambda = "
                 "0.8193, gamma1 = 0.3193, k_d = 0.5686 (the scenario's design) |")
    lines += ["", f"The last two rows tune the same controller ({default}, same budget) with "
              "the adaptation switched off (a_hat held at its initial value: PD with gravity "
              "compensation) and with the observer switched off. Success (complete, all four "
              f"outputs inside the {_band(base.settling_tolerances())} band at the end) is "
              "bounded by physics "
              "here: in about 9 % of the samples the drawn mass, thrust coefficient and "
              "disturbance amplitude ask for more upward acceleration than the rotors can give "
              "at 279 rad/s, and z cannot stay within 1 cm (docs/tuning.md).", "",
              "![history](figures/tuning_history.png)"]
    return "\n".join(lines), {m: r for m, r, _ in rows}


# the controllers compared on sims 1-3 (label, overrides); the baselines fly their documented
# hand gains (docs/controllers.md) without composite control, which is the adaptive one's
CONTROLLERS = (
    ("adaptive (paper)", {}),
    ("adaptive, adaptation off", {"adaptation.enabled": False}),
    ("PID", {"controller.kind": "pid", "observer.compensate": False}),
    ("LQR", {"controller.kind": "lqr", "observer.compensate": False}),
    ("SMC", {"controller.kind": "smc", "observer.compensate": False}),
)


# each baseline's robust-tuning space on sim3-uncertain (log scale): its gains, and the rotor
# desaturation choice the adaptive controller's space also has
REPORT_CONTROLLERS = ("adaptive", "pid", "lqr", "smc")  # the comparison's rows, in order
BASELINE_SPACES = {
    "pid": (["ko", "kp", "ki", "kd", "rotors.priority"],
            [0.1, 0.1, 0.01, 0.001, 0.0], [50.0, 200.0, 100.0, 10.0, 1.0]),
    "lqr": (["q_pos.z", "q_pos.phi", "q_pos.theta", "q_pos.psi", "q_vel.z", "q_vel.phi",
             "q_vel.theta", "q_vel.psi", "rotors.priority"],
            [1e-4] * 4 + [1e-6] * 4 + [0.0], [1e4] * 4 + [1e3] * 4 + [1.0]),
    "smc": (["lambda", "k", "eta", "phi", "rotors.priority"],
            [0.1, 0.01, 0.01, 0.01, 0.0], [50.0, 50.0, 50.0, 5.0, 1.0]),
}


def baseline_tuning_scenario(base, kind: str):
    """``base`` (a tuning scenario of the adaptive controller) for baseline ``kind``: its own
    search space (:data:`BASELINE_SPACES`), the same method, budget and samples."""
    names, lo, hi = BASELINE_SPACES[kind]
    scale = ["linear" if "." in n and n.split(".")[0] == "rotors" else "log" for n in names]
    return base.replace(**{"controller.kind": kind, "observer.compensate": False,
                           "tuning.parameters": names, "tuning.scale": scale,
                           "tuning.lower": lo, "tuning.upper": hi,
                           "tuning.subregions": 1})  # (the paper PSO's split; unused here)


def _controllers_tuned(out: Path, budget: Tuning, tuned: dict) -> list[str]:
    """Each controller tuned on sim3-uncertain with the same method, budget and samples as the
    adaptive one of the tuning section (whose run ``tuned[method]`` is reused), validated on
    the same held-out samples."""
    from .robust import describe, tune_robust

    base = with_budget(_load("sim3-uncertain"), budget, ROBUST_FIELDS)
    t = base.tuning
    lines = ["", "### Each controller tuned the same way", "",
             f"`adaptquad tune sim3-uncertain` with method {t.method}, {t.budget} flights, "
             f"{t.samples} training samples, validated on {t.validation_samples} held-out "
             "samples (the same for every row): the adaptive controller over its space, each "
             "baseline over its gains and the rotor desaturation choice (log scale; "
             "`report.BASELINE_SPACES`). Validated mean J of the tracking index, CVaR95, "
             "success (completed and settled), divergences.", "",
             "| controller | validated mean J | CVaR95 | success | diverged | tuned |",
             "| --- | --- | --- | --- | --- | --- |"]
    scores = {}
    for kind in REPORT_CONTROLLERS:
        if kind == "adaptive" and t.method in tuned:
            r = tuned[t.method]
        else:
            sc = base if kind == "adaptive" else baseline_tuning_scenario(base, kind)
            r = tune_robust(sc, out / "controllers" / "tuned" / kind)
        ch = r["validation"]["chosen"]
        scores[kind] = ch["mean"]
        lines.append(f"| {kind} | {_fmt(ch['mean'])} | {_fmt(ch['cvar95'])} | "
                     f"{100 * ch['success_rate']:.1f} % | {ch['diverged']} | "
                     f"{describe(ch['gains'])} |")
    order = sorted(scores, key=scores.get)
    verdict = ("the adaptive controller scores best" if order[0] == "adaptive" else
               f"the adaptive controller loses: {order[0]} scores best "
               f"({_fmt(scores[order[0]])} against {_fmt(scores['adaptive'])})")
    lines += ["", f"Ranking by validated mean J: {', '.join(order)}; {verdict}."]
    return lines


def _controllers_section(out: Path, figdir: Path, budget: Tuning, tuned: dict) -> str:
    """Sims 1-3 flown with every controller on the same plant, limits and index: a table of
    settling times, RMS errors, SIVCL, LRC and J, and one figure of the outputs per sim."""
    from . import plots
    from .simulate import simulate

    lines = ["## The adaptive controller against the baselines", "",
             "Sims 1-3 as above, each flown by the paper's adaptive controller (its scenario "
             "gains), the same controller with adaptation off, and the three baselines of "
             "docs/controllers.md (cascaded PID, LQR on the hover linearisation, sliding mode "
             "with a boundary layer) with their documented hand gains (pole placement on the "
             "linearisation, not tuned). All fly the same plant, allocation, rotor limits and "
             "index; the baselines know the nominal model a_n (the initial estimates) and run "
             "without composite control (the observer's compensation belongs to the adaptive "
             "controller). J is each scenario's index (sim1, sim2: the tracking form; sim3: the "
             "paper's eq. 31). Settling times and RMS errors of z [m] and phi [rad].", "",
             "| sim | controller | status | z settling [s] | phi settling [s] | z RMS [m] | "
             "phi RMS [rad] | SIVCL | LRC [rad^2/s] | J |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    best: dict[str, tuple[str, float]] = {}
    for sim in ("sim1", "sim2", "sim3"):
        base = _load(sim)
        runs = []
        for label, over in CONTROLLERS:
            r = simulate(base.replace(**over))
            slug = label.split(" (")[0].replace(",", "").replace(" ", "-").lower()
            m = _flight(r, out / "controllers" / sim / slug, "reproduce")
            runs.append((label, r))
            o = m["outputs"]
            lrc = sum(x for x in m["rotors"]["integral_w2"] if x is not None)
            j = m["index"]["j"]
            lines.append(f"| {sim} | {label} | {m['status']} | "
                         f"{_fmt(o['z']['settling_time_s'])} | "
                         f"{_fmt(o['phi']['settling_time_s'])} | {_fmt(o['z']['rms_error'])} | "
                         f"{_fmt(o['phi']['rms_error'])} | {_fmt(m['cost']['sivcl'])} | "
                         f"{_fmt(lrc)} | {_fmt(j)} |")
            if j is not None and (sim not in best or j < best[sim][1]):
                best[sim] = (label, j)
        plots.save_figure(plots.plot_outputs_overlay(runs), figdir / f"controllers_{sim}.png")
    lines += ["", "Lowest J per simulation: " + "; ".join(
        f"{sim}: {lab} ({_fmt(j)})" for sim, (lab, j) in best.items()) + ". Where a baseline "
        "scores lower than the adaptive controller, the adaptive controller loses on that "
        "scenario's index with these gains; the figures `figures/controllers_sim1.png` ... "
        "overlay the outputs."]
    lines += _controllers_tuned(out, budget, tuned)
    return "\n".join(lines)


def _fig7(res, figdir: Path, plots) -> None:
    """Figure 7: best cost vs function evaluations; particle positions of the best subregion."""
    sub = next(s for s in res.subregions if s.index == res.best_subregion)
    plots.save_figure(plots.plot_pso_history(np.asarray(sub.pso.history_best_cost)),
                      figdir / "fig7a_pso_best_cost.png")
    plots.save_figure(plots.plot_particles(np.asarray(sub.pso.history_positions),
                                           list(res.spec.names)),
                      figdir / "fig7bcd_pso_particles.png")


def _out_table(metrics: dict) -> list[str]:
    rows = ["| output | settling time [s] | RMS error | max abs error | final error |",
            "| --- | --- | --- | --- | --- |"]
    for o in OUTPUTS:
        d = metrics["outputs"][o]
        rows.append(f"| {o} | {_fmt(d['settling_time_s'])} | {_fmt(d['rms_error'])} | "
                    f"{_fmt(d['max_abs_error'])} | {_fmt(d['final_error'])} |")
    return rows


def _sim1_section(r1, m1, r1d, m1d, lim_rows) -> str:
    lines = ["## Simulation 1: tracking with time-varying parameters (paper Figs. 2-3)", "",
             "z_d = 10 sin(0.5 t) m, angles 10 sin(0.5 t) deg; m and I rise by 10 % every 10 s; "
             "initial estimates twice the true values; no rotor limits (as in the paper). "
             "Gains: Table 2 row 1.", "", f"Status: {m1['status']} ({m1['status_message']}).",
             ""]
    lines += _out_table(m1)
    lines += ["", "![tracking](figures/fig2_sim1_tracking.png)", "",
              "Final estimates against the true values (errata 18: a scalar Gamma1 hardly "
              "moves the inertia estimates; a diagonal Gamma1 identifies all four):", "",
              "| | m [kg] | Ixx | Iyy | Izz [kg m^2] |", "| --- | --- | --- | --- | --- |"]
    tp = m1["true_params_final"] if "true_params_final" in m1 else None
    if tp:
        lines.append("| true (t = 40 s) | " + " | ".join(_fmt(tp[k]) for k in
                                                        ("m", "Ixx", "Iyy", "Izz")) + " |")
    for label, m in (("Gamma1 = 0.3193 I", m1), ("Gamma1 = diag(0.3193, 1000, 1000, 1000)", m1d)):
        e = m["estimates_final"]
        lines.append(f"| {label} | " + " | ".join(_fmt(e[k]) for k in
                                                 ("m", "Ixx", "Iyy", "Izz")) + " |")
    lines += ["", "![estimates](figures/fig3_sim1_estimates.png)", "",
              "### Sim 1 under rotor limits 0..279 rad/s (errata 13)", "",
              "| anti-windup | status | RMS z [m] | RMS z, 5-20 s [m] | RMS phi [rad] | final "
              "m_hat [kg] | time at limits [s] |", "| --- | --- | --- | --- | --- | --- | --- |"]
    lines.append(f"| (no limits, reference) | {m1['status']} | "
                 f"{_fmt(m1['outputs']['z']['rms_error'])} | "
                 f"{_fmt(m1['outputs']['z']['windows']['5-20 s']['rms_error'])} | "
                 f"{_fmt(m1['outputs']['phi']['rms_error'])} | "
                 f"{_fmt(m1['estimates_final']['m'])} | 0 |")
    for aw, _r, m in lim_rows:
        lines.append(f"| {aw} | {m['status']} ({m['status_message']}) | "
                     f"{_fmt(m['outputs']['z']['rms_error'])} | "
                     f"{_fmt(m['outputs']['z']['windows']['5-20 s']['rms_error'])} | "
                     f"{_fmt(m['outputs']['phi']['rms_error'])} | "
                     f"{_fmt(m['estimates_final']['m'])} | "
                     f"{_fmt(m['rotors']['time_limits_active_s'])} |")
    return "\n".join(lines)


def _sim2_section(r_on, m_on, r_off, m_off) -> str:
    lines = ["## Simulation 2: hover under the disturbance of eq. 44 (paper Figs. 4-6)", "",
             "Hover at 1 m; disturbance (chi_0 corrected, errata 7) acting for 0 <= t < 7.5 s; "
             "observer with two gains per channel, error poles at -10, -10 (errata 8).", ""]
    lines += ["| output | RMS error, observer on | RMS error, observer off | ratio |",
              "| --- | --- | --- | --- |"]
    for o in OUTPUTS:
        a = m_on["outputs"][o]["rms_error"]
        b = m_off["outputs"][o]["rms_error"]
        lines.append(f"| {o} | {_fmt(a)} | {_fmt(b)} | {_fmt(a / b if b else float('nan'))} |")
    lines += ["", "![disturbance](figures/fig4_sim2_disturbance.png)", "",
              "![hover](figures/fig5_sim2_hover.png)", "", "![xy](figures/fig6_sim2_xy.png)"]
    return "\n".join(lines)


def _sim3_section(m3p, m3p_nd, rows, budget: Tuning) -> str:
    lines = ["## Simulation 3 and Table 2: PSO tuning under rotor limits", "",
             f"Budget per weight setting: {budget.subregions}^3 subregions x "
             f"{budget.particles} particles x {budget.iterations + 1} swarm evaluations. "
             f"Cost: eq. 31 as printed (SIVCL in rad/s s, SST in s with the "
             f"{m3p['settling']['mode']} {_band(m3p['settling']['tolerances'])} band, "
             "SLRS the integral of the squared commanded rotor speeds over 15 s).", "",
             "### The paper's Table 2 row-1 gains flown here", "",
             "| | J | LRC_1..4 [rad^2/s] | Su_1..4 | St (z, phi, theta, psi) [s] |",
             "| --- | --- | --- | --- | --- |"]
    p = PAPER_TABLE2[0]
    lines.append(f"| paper | {_fmt(p['best_cost'])} | "
                 f"{', '.join(_fmt(x) for x in p['lrc'])} | {', '.join(_fmt(x) for x in p['su'])}"
                 f" | {', '.join(_fmt(x) for x in p['st'])} |")
    for label, m in (("ours, with disturbance", m3p), ("ours, no disturbance", m3p_nd)):
        lines.append(f"| {label} | {_fmt(m['cost']['total'])} | "
                     f"{', '.join(_fmt(x) for x in m['rotors']['integral_w2'])} | "
                     f"{', '.join(_fmt(x) for x in m['rotors']['ivcl'])} | "
                     f"{', '.join(_fmt(m['outputs'][o]['settling_time_s']) for o in OUTPUTS)} |")
    lines += ["", "### Table 2: best gains per weight setting", "",
              "| weights (a, b, c) | | Lambda | Gamma1 | K_D | best cost | LRC_1..4 | SIVCL | "
              "St (z, phi, theta, psi) [s] |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for _idx, paper, resd, mb, _lm in rows:
        w = paper["weights"]
        g = resd["best_gains"]
        lines.append(f"| {w} | paper | {_fmt(paper['lambda'])} | {_fmt(paper['gamma1'])} | "
                     f"{_fmt(paper['k_d'])} | {_fmt(paper['best_cost'])} | "
                     f"{', '.join(_fmt(x) for x in paper['lrc'])} | "
                     f"{', '.join(_fmt(x) for x in paper['su'])} | "
                     f"{', '.join(_fmt(x) for x in paper['st'])} |")
        lines.append(f"| {w} | ours | {_fmt(g.get('lambda'))} | {_fmt(g.get('gamma1'))} | "
                     f"{_fmt(g.get('k_d'))} | {_fmt(resd['best_cost'])} | "
                     f"{', '.join(_fmt(x) for x in mb['rotors']['integral_w2'])} | "
                     f"{_fmt(mb['cost']['sivcl'])} | "
                     f"{', '.join(_fmt(mb['outputs'][o]['settling_time_s']) for o in OUTPUTS)} |")
    lines += ["", "The same J evaluated at landmarks (our model, 1 ms), beside the tuned best: "
              "the paper's own gains for the setting, and the corner (0, 0, 0) of the box where "
              "nothing is controlled and the vehicle sinks (errata 16):", "",
              "| weights (a, b, c) | tuned best | at the paper's gains | at (0, 0, 0) |",
              "| --- | --- | --- | --- |"]
    for _idx, paper, resd, _mb, lm in rows:
        lines.append(f"| {paper['weights']} | {_fmt(resd['best_cost'])} | {_fmt(lm[0])} | "
                     f"{_fmt(lm[1])} |")
    lines += ["", "Differences from the paper are discussed in docs/paper-deviations.md "
              "(Table 2 is only partly self-consistent: errata 10, 16, 17).", "",
              "![pso](figures/fig7a_pso_best_cost.png)", "",
              "![particles](figures/fig7bcd_pso_particles.png)", "",
              "![outputs](figures/fig8_sim3_outputs.png)", "",
              "![rotors](figures/fig9_sim3_rotors.png)"]
    return "\n".join(lines)


def _landmarks(sc, paper: dict | None) -> tuple[float, float]:
    """J at the paper's gains (if given) and at the corner (0, 0, 0), with sc's index."""
    from .objective import ScenarioObjective

    obj = ScenarioObjective(sc, dt=sc.simulation.dt_s, early_stop=False)
    g = [paper["lambda"], paper["gamma1"], paper["k_d"]] if paper else PAPER_ROW1
    j = obj(np.array([g, [0.0, 0.0, 0.0]]))
    return float(j[0]), float(j[1])


PAPER_ROW1 = [0.8193, 0.3193, 0.5686]


def normalised_refs(sc) -> dict:
    """Reference values of the normalised index for a scenario (overrides of cost.*_ref).

    SIVCL: all four rotors a full w_max beyond their limits for the whole flight; SST: all four
    outputs never settling (4 T); SLRS: four rotors at hover speed for the whole flight.
    """
    v = sc.vehicle
    T = sc.simulation.duration_s
    return {"cost.sivcl_ref": 4.0 * v.w_max * T, "cost.sst_ref": 4.0 * T,
            "cost.slrs_ref": 4.0 * v.hover_speed**2 * T}


def _normalised_section(scn, resd, m, lm) -> str:
    c = scn.cost
    g = resd["best_gains"]
    lines = ["### Tuning for the normalised index (errata 16)", "",
             "With the index as printed, SLRS (~3e6) outweighs SST (~16 s) so much that the best "
             "gains are those that let the vehicle sink with the least thrust (the search box's "
             "corner at 0). Dividing each term by a reference value "
             f"(SIVCL by {c.sivcl_ref:.4g} rad, SST by {c.sst_ref:.4g} s, SLRS by "
             f"{c.slrs_ref:.4g} rad^2/s: the scales of a fully violated limit, of outputs that "
             "never settle and of hovering for the whole flight) puts them on comparable "
             "scales. What the tuner found with this budget, and the same index at the paper's "
             f"row-1 gains ({_fmt(lm[0])}) and at (0, 0, 0) ({_fmt(lm[1])}):", "",
             "| Lambda | Gamma1 | K_D | J (normalised) | SIVCL | SST | SLRS | St (z, phi, "
             "theta, psi) [s] |", "| --- | --- | --- | --- | --- | --- | --- | --- |",
             f"| {_fmt(g.get('lambda'))} | {_fmt(g.get('gamma1'))} | {_fmt(g.get('k_d'))} | "
             f"{_fmt(resd['best_cost'])} | {_fmt(m['cost']['sivcl'])} | {_fmt(m['cost']['sst'])}"
             f" | {_fmt(m['cost']['slrs'])} | "
             f"{', '.join(_fmt(m['outputs'][o]['settling_time_s']) for o in OUTPUTS)} |", "",
             "![outputs](figures/fig8n_sim3_outputs_normalised.png)", "",
             "![rotors](figures/fig9n_sim3_rotors_normalised.png)"]
    return "\n".join(lines)


def _report_text(sections: list[str], budget: Tuning, elapsed: float) -> str:
    from . import __version__

    head = [f"# adaptquad {__version__}: reproduction of the paper", "",
            "\"Robust Optimal Adaptive Trajectory Tracking Control of Quadrotor Helicopter\", "
            "with the corrections in docs/paper-deviations.md.", "",
            f"Wall time: {elapsed:.0f} s. Budget: {budget_text(budget)}.", ""]
    return "\n".join(head) + "\n" + "\n\n".join(sections) + "\n"

