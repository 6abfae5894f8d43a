"""Figures like the paper's (Figs. 2-9) from recorded flights and PSO histories.

Every function returns a :class:`matplotlib.figure.Figure` built directly (no pyplot, no global
state, no ``show``), so it works headless and in threads. Pass ``fig`` to draw into an existing
figure (it is cleared), or ``ax`` where a function draws a single panel. Angles are shown in
degrees; the results themselves are in radians.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_tracking", "plot_estimates", "plot_disturbance", "plot_hover_comparison",
           "plot_xy", "plot_rotors", "plot_lyapunov", "plot_pso_history", "plot_particles",
           "plot_ecdf", "plot_envelopes", "plot_sensitivity", "plot_tuning_history",
           "plot_outputs_overlay", "plot_path3d", "save_figure", "standard_figures"]

_OUT_LABELS = ("z [m]", r"$\phi$ [deg]", r"$\theta$ [deg]", r"$\psi$ [deg]")
_OUT_SCALE = np.array([1.0, 180 / np.pi, 180 / np.pi, 180 / np.pi])
_PARAM_LABELS = ("m [kg]", r"$I_{xx}$ [kg m$^2$]", r"$I_{yy}$ [kg m$^2$]", r"$I_{zz}$ [kg m$^2$]")
_DIST_LABELS = (r"$d_1$ [m/s$^2$]", r"$d_2$ [rad/s$^2$]", r"$d_3$ [rad/s$^2$]",
                r"$d_4$ [rad/s$^2$]")


def _grid(fig: Figure | None, nrows: int, ncols: int, figsize=(10.0, 7.0)):
    if fig is None:
        fig = Figure(figsize=figsize, layout="constrained")
    else:
        fig.clear()
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=False)
    return fig, axes.ravel()


def _single(ax, fig: Figure | None, figsize=(6.0, 5.0)):
    if ax is not None:
        return ax.figure, ax
    if fig is None:
        fig = Figure(figsize=figsize, layout="constrained")
    else:
        fig.clear()
    return fig, fig.add_subplot(1, 1, 1)


def _time_axis(ax, ylabel: str) -> None:
    """A time-series panel: t [s] on x, ``ylabel`` on y, light grid."""
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)


def _title(fig: Figure, result, what: str) -> None:
    sc = result.scenario
    extra = "" if result.status == "ok" else f" [{result.status_message}]"
    fig.suptitle(f"{what} - {sc.name}{extra}")


def plot_tracking(result, fig: Figure | None = None) -> Figure:
    """The outputs z, phi, theta, psi of a flight against their references (Figs. 2 and 8).

    Four panels over time, z [m] and the angles [deg], each with its reference q_d dashed;
    with sensor effects on (``plant.sensor_*``), what the controller measured too. The title
    names the scenario and, for a flight that did not complete, its status.

    Parameters
    ----------
    result : SimResult
        A recorded flight (:func:`adaptquad.simulate`).
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new 10 x 7 in figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown: save it with :func:`save_figure`).

    See Also
    --------
    adaptquad.SimResult.outputs, adaptquad.SimResult.reference : The data drawn.

    Examples
    --------
    >>> import adaptquad as aq
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> fig = aq.plots.plot_tracking(result)
    >>> [ax.get_ylabel() for ax in fig.axes][:1], len(fig.axes)
    (['z [m]'], 4)
    >>> fig.get_suptitle()
    'Tracking - sim3'
    >>> aq.plots.plot_tracking(result, fig=fig) is fig  # redraw into the same figure
    True
    """
    fig, axes = _grid(fig, 2, 2)
    q = result.outputs * _OUT_SCALE
    qd = result.reference * _OUT_SCALE
    meas = getattr(result, "measured", None)  # sensors: what the controller saw
    for i, ax in enumerate(axes):
        if meas is not None:
            ax.plot(result.t, meas[:, 2 + i] * _OUT_SCALE[i], "C1", lw=0.5, alpha=0.6,
                    label="measured")
        ax.plot(result.t, qd[:, i], "k--", lw=1.2, label="reference")
        ax.plot(result.t, q[:, i], "C0", lw=1.2, label="actual")
        _time_axis(ax, _OUT_LABELS[i])
    axes[0].legend(loc="best")
    _title(fig, result, "Tracking")
    return fig


def plot_outputs_overlay(runs, fig: Figure | None = None) -> Figure:
    """The four outputs of several flights overlaid, with the first flight's reference.

    Parameters
    ----------
    runs : list of (str, SimResult)
        Labelled recorded flights of one scenario (e.g. one per controller kind); the first
        one's reference is drawn dashed.
    fig : matplotlib.figure.Figure, optional
        Figure to draw into (cleared); a new one by default.

    Returns
    -------
    matplotlib.figure.Figure
        2 x 2 axes: z [m], phi, theta, psi [deg] against time [s].

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> fast = aq.simulate(sc, {"lambda": 2.0})
    >>> fig = aq.plots.plot_outputs_overlay([("paper", aq.simulate(sc)), ("lambda 2", fast)])
    >>> len(fig.axes)
    4
    """
    fig, axes = _grid(fig, 2, 2)
    first = runs[0][1]
    qd = first.reference * _OUT_SCALE
    for i, ax in enumerate(axes):
        ax.plot(first.t, qd[:, i], "k--", lw=1.2, label="reference")
        for j, (label, r) in enumerate(runs):
            ax.plot(r.t, r.outputs[:, i] * _OUT_SCALE[i], color=f"C{j}", lw=1.1, label=label)
        _time_axis(ax, _OUT_LABELS[i])
    axes[0].legend(loc="best", fontsize=7)
    _title(fig, first, "Controllers compared")
    return fig


def plot_estimates(result, *more_results, labels=None, fig: Figure | None = None) -> Figure:
    """The parameter estimates a_hat = [m, Ixx, Iyy, Izz] against the true values (Fig. 3).

    Four panels over time (m [kg], inertias [kg m^2]): the estimates of the adaptive law
    (eq. 23) of each result, overlaid, and the true parameters of the first result dashed.
    A baseline controller's "estimates" are its constant nominal model.

    Parameters
    ----------
    result : SimResult
        A recorded flight; its true parameters are drawn.
    *more_results : SimResult
        More flights overlaid (e.g. scalar against diagonal Gamma1, as in Fig. 3).
    labels : sequence of str, optional
        One legend label per result; default ``"estimate"``, or ``"estimate (<scenario
        name>)"`` for several.
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Raises
    ------
    ValueError
        ``labels`` of another length than the results.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim3", {"simulation.duration_s": 1.0})
    >>> scalar = aq.simulate(sc)
    >>> diagonal = aq.simulate(sc.replace(**{"gains.gamma1": [0.3193, 1000, 1000, 1000]}))
    >>> fig = aq.plots.plot_estimates(scalar, diagonal, labels=["scalar", "diagonal"])
    >>> len(fig.axes), fig.axes[0].get_ylabel()
    (4, 'm [kg]')
    >>> [line.get_label() for line in fig.axes[0].get_lines()]
    ['true', 'scalar', 'diagonal']
    """
    results = (result, *more_results)
    if labels is None:
        labels = [f"estimate ({r.scenario.name})" for r in results] if len(results) > 1 \
            else ["estimate"]
    if len(labels) != len(results):
        raise ValueError(f"{len(results)} results but {len(labels)} labels")
    fig, axes = _grid(fig, 2, 2)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.true_params[:, i], "k--", lw=1.5, label="true")
        for j, (r, lab) in enumerate(zip(results, labels, strict=True)):
            ax.plot(r.t, r.estimates[:, i], color=f"C{j}", lw=1.2, label=lab)
        _time_axis(ax, _PARAM_LABELS[i])
    axes[0].legend(loc="best", fontsize="small")
    _title(fig, result, "Parameter estimates")
    return fig


def plot_disturbance(result, fig: Figure | None = None) -> Figure:
    """Each disturbance d_i with the observer's estimate d_hat_i over time (Fig. 4).

    Four panels, d_1 [m/s^2] on z and d_2, d_3, d_4 [rad/s^2] on the angles (the
    disturbance of eq. 43 acts as accelerations, errata 9), with the estimate of the observer
    of eqs. 45-49 dashed (0 with the observer off).

    Parameters
    ----------
    result : SimResult
        A recorded flight.
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Examples
    --------
    >>> import adaptquad as aq
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> result.scenario.observer.enabled
    True
    >>> fig = aq.plots.plot_disturbance(result)
    >>> len(fig.axes), len(fig.axes[0].get_lines())  # d and d_hat in each panel
    (4, 2)
    """
    fig, axes = _grid(fig, 2, 2)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.disturbance[:, i], "k", lw=1.2, label="d")
        ax.plot(result.t, result.disturbance_estimate[:, i], "C1--", lw=1.2,
                label=r"$\hat d$")
        _time_axis(ax, _DIST_LABELS[i])
    axes[0].legend(loc="best")
    _title(fig, result, "Disturbance and observer estimate")
    return fig


def plot_hover_comparison(result_on, result_off, fig: Figure | None = None,
                          labels=("observer on", "observer off")) -> Figure:
    """The outputs of two flights, with and without the disturbance observer (Fig. 5).

    Four panels over time, z [m] and the angles [deg]: both flights' outputs and the
    reference (of ``result_on``), dotted.

    Parameters
    ----------
    result_on : SimResult
        The flight with the observer (drawn in blue, first label).
    result_off : SimResult
        The flight without it (red, second label).
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.
    labels : (str, str), default ("observer on", "observer off")
        Legend labels of the two flights (any two flights can be compared).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("sim2", {"simulation.duration_s": 1.0})
    >>> on = aq.simulate(sc)
    >>> off = aq.simulate(sc.replace(**{"observer.enabled": False}))
    >>> fig = aq.plots.plot_hover_comparison(on, off)
    >>> [line.get_label() for line in fig.axes[0].get_lines()]
    ['reference', 'observer off', 'observer on']
    """
    fig, axes = _grid(fig, 2, 2)
    for i, ax in enumerate(axes):
        ax.plot(result_on.t, result_on.reference[:, i] * _OUT_SCALE[i], "k:", lw=1.0,
                label="reference")
        ax.plot(result_off.t, result_off.outputs[:, i] * _OUT_SCALE[i], "C3", lw=1.2,
                label=labels[1])
        ax.plot(result_on.t, result_on.outputs[:, i] * _OUT_SCALE[i], "C0", lw=1.2,
                label=labels[0])
        _time_axis(ax, _OUT_LABELS[i])
    axes[0].legend(loc="best")
    _title(fig, result_on, "Hover with and without observer")
    return fig


def plot_xy(result_on, result_off=None, ax=None, fig: Figure | None = None,
            labels=("observer on", "observer off")) -> Figure:
    """The horizontal drift of one or two flights, y against x (Fig. 6).

    One panel, x [m] against y [m], with the start (square) and each flight's end (dot):
    the paper's controllers do not control x and y, so a tilted hover drifts.

    Parameters
    ----------
    result_on : SimResult
        A recorded flight (first label).
    result_off : SimResult, optional
        A second flight drawn beside it (second label).
    ax : matplotlib.axes.Axes, optional
        Draw into these axes (of an existing figure); default a new figure.
    fig : matplotlib.figure.Figure, optional
        Without ``ax``: draw into this figure (it is cleared).
    labels : (str, str), default ("observer on", "observer off")
        Legend labels of the two flights.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (that of ``ax`` when given).

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> import adaptquad as aq
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> fig = aq.plots.plot_xy(result, labels=("sim3", ""))
    >>> fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel()
    ('x [m]', 'y [m]')
    >>> panel = Figure().add_subplot(1, 2, 2)  # one panel of a larger figure
    >>> aq.plots.plot_xy(result, ax=panel) is panel.figure
    True
    """
    fig, ax = _single(ax, fig)
    ax.plot(result_on.states[:, 0], result_on.states[:, 1], "C0", lw=1.2, label=labels[0])
    ax.plot(result_on.states[-1, 0], result_on.states[-1, 1], "C0o")
    if result_off is not None:
        ax.plot(result_off.states[:, 0], result_off.states[:, 1], "C3", lw=1.2,
                label=labels[1])
        ax.plot(result_off.states[-1, 0], result_off.states[-1, 1], "C3o")
    ax.plot(result_on.states[0, 0], result_on.states[0, 1], "ks", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(f"x-y drift - {result_on.scenario.name}")
    return fig


def plot_path3d(result, fig: Figure | None = None) -> Figure:
    """3-D tracking: the flown path against the position reference, and the position error.

    Parameters
    ----------
    result : SimResult
        A recorded flight of a scenario with a ``[trajectory]`` (3-D position tracking, e.g.
        ``figure8`` or ``waypoints``), so that ``result.position_reference`` is set.
    fig : matplotlib.figure.Figure, optional
        Figure to draw into; a new one by default.

    Returns
    -------
    matplotlib.figure.Figure
        Left: the path p(t) and p_d(t) in 3-D [m]. Right: the error norm ``abs(p - p_d)`` and
        its x, y, z parts [m] against time [s].

    Examples
    --------
    >>> import adaptquad as aq
    >>> sc = aq.load_scenario("figure8", {"simulation.duration_s": 1.0})
    >>> fig = aq.plots.plot_path3d(aq.simulate(sc))
    >>> len(fig.axes) >= 2
    True
    """
    if fig is None:
        fig = Figure(figsize=(12.0, 5.0), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    p, pd = result.states[:, :3], result.position_reference
    ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", lw=1.0, label="reference")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "C0", lw=1.2, label="flown")
    ax.plot([p[0, 0]], [p[0, 1]], [p[0, 2]], "ks", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    both = np.vstack([p, pd])
    span = np.ptp(both, axis=0)
    ax.set_box_aspect(np.maximum(span, 0.1 * max(span.max(), 1e-3)))  # equal scales
    ax.legend(loc="best", fontsize="small")
    ax2 = fig.add_subplot(1, 2, 2)
    err = p - pd
    for i, name in enumerate("xyz"):
        ax2.plot(result.t, err[:, i], f"C{i + 1}", lw=1.0, label=f"{name} - {name}_d")
    ax2.plot(result.t, np.linalg.norm(err, axis=1), "k", lw=1.4, label="|p - p_d|")
    _time_axis(ax2, "position error [m]")
    ax2.legend(loc="best", fontsize="small")
    _title(fig, result, "3-D tracking")
    return fig


def plot_rotors(result, fig: Figure | None = None) -> Figure:
    """The commanded and applied rotor speeds with their limits (Fig. 9).

    Four panels, one per rotor, over time [rad/s]: the commanded speed (which may leave the
    limits, eqs. 26-28), the applied one, and ``vehicle.w_min``, ``vehicle.w_max`` as
    dotted lines; the title says whether the limits were applied (``rotors.limits``).

    Parameters
    ----------
    result : SimResult
        A recorded flight.
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Examples
    --------
    >>> import adaptquad as aq
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> fig = aq.plots.plot_rotors(result)
    >>> len(fig.axes), fig.get_suptitle()
    (4, 'Rotor speeds (limits applied) - sim3')
    """
    fig, axes = _grid(fig, 2, 2)
    v = result.scenario.vehicle
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.w_cmd[:, i], "C0", lw=1.2, label="commanded")
        ax.plot(result.t, result.w_app[:, i], "C1--", lw=1.2, label="applied")
        ax.axhline(v.w_max, color="r", lw=1.0, ls=":", label=r"$\omega_{max}$")
        ax.axhline(v.w_min, color="m", lw=1.0, ls=":", label=r"$\omega_{min}$")
        _time_axis(ax, rf"$\omega_{i + 1}$ [rad/s]")
    axes[0].legend(loc="best", fontsize="small")
    lim = "applied" if result.scenario.rotors.limits else "not applied"
    _title(fig, result, f"Rotor speeds (limits {lim})")
    return fig


def plot_lyapunov(result, ax=None, fig: Figure | None = None) -> Figure:
    """The Lyapunov function V of eq. 13 (with D = 0) over time, on a log scale.

    V = 1/2 s' H s + 1/2 a~' Gamma1^-1 a~ (mixed units); only its positive values are drawn,
    and it is NaN (nothing drawn) for the controllers other than the adaptive one.

    Parameters
    ----------
    result : SimResult
        A recorded flight.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.
    fig : matplotlib.figure.Figure, optional
        Without ``ax``: draw into this figure (it is cleared).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Examples
    --------
    >>> import adaptquad as aq
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> fig = aq.plots.plot_lyapunov(result)
    >>> fig.axes[0].get_yscale()
    'log'
    """
    fig, ax = _single(ax, fig)
    V = np.asarray(result.lyapunov, dtype=float)
    pos = V > 0
    ax.semilogy(result.t[pos], V[pos], "C0", lw=1.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"V (eq. 13, mixed units: $\frac{1}{2}s^T H s + \frac{1}{2}\tilde a^T "
                  r"\Gamma_1^{-1}\tilde a$)")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"Lyapunov function - {result.scenario.name}")
    return fig


def plot_pso_history(*histories, labels=None, particles: int | None = None, ax=None,
                     fig: Figure | None = None) -> Figure:
    """The PSO's best cost against function evaluations, one line per run (Fig. 7, left).

    Steps of the best cost J found so far (eqs. 32-39), on a log scale when every value is
    positive.

    Parameters
    ----------
    *histories : array_like, shape (iterations + 1,)
        The best cost after the initial swarm and after each iteration, one array per run:
        e.g. ``result["subregions"][k]["history"]`` of a paper tuning's result
        (:func:`adaptquad.tune`).
    labels : sequence of str, optional
        One legend label per history; default ``"run 1"``, ``"run 2"``, ...
    particles : int, optional
        Swarm size: the x axis is then the number of function evaluations,
        particles x (k + 1); otherwise the iteration k.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.
    fig : matplotlib.figure.Figure, optional
        Without ``ax``: draw into this figure (it is cleared).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Raises
    ------
    ValueError
        ``labels`` of another length than the histories.

    Examples
    --------
    >>> import adaptquad as aq
    >>> fig = aq.plots.plot_pso_history([9.0, 4.0, 4.0, 2.5], [8.0, 6.0, 3.0, 3.0],
    ...                                 labels=["subregion 0", "subregion 1"], particles=8)
    >>> ax = fig.axes[0]
    >>> ax.get_xlabel(), ax.get_yscale()
    ('function evaluations', 'log')
    >>> ax.get_lines()[0].get_xdata().tolist()  # 8 particles x (k + 1)
    [8, 16, 24, 32]
    """
    fig, ax = _single(ax, fig, figsize=(7.0, 4.5))
    if labels is None:
        labels = [f"run {i + 1}" for i in range(len(histories))]
    if len(labels) != len(histories):
        raise ValueError(f"{len(histories)} histories but {len(labels)} labels")
    use_log = True
    for h, lab in zip(histories, labels, strict=True):
        h = np.asarray(h, dtype=float).ravel()
        k = np.arange(h.size)
        x = particles * (k + 1) if particles else k
        ax.plot(x, h, drawstyle="steps-post", lw=1.4, label=lab)
        finite = h[np.isfinite(h)]
        if finite.size == 0 or np.any(finite <= 0):
            use_log = False
    if use_log:
        ax.set_yscale("log")
    ax.set_xlabel("function evaluations" if particles else "iteration")
    ax.set_ylabel("best cost J")
    ax.grid(True, which="both", alpha=0.3)
    if len(histories) > 1 or labels != ["run 1"]:
        ax.legend(loc="best")
    ax.set_title("PSO convergence")
    return fig


def plot_particles(history_positions, names, fig: Figure | None = None) -> Figure:
    """Every particle's position over the PSO's iterations, one panel per gain (Fig. 7, right).

    Parameters
    ----------
    history_positions : array_like, shape (iterations + 1, n_particles, dim)
        The swarm's positions after the initial swarm and after each iteration (a tuning's
        per-subregion history file holds them).
    names : sequence of str
        The ``dim`` gain names (panel labels).
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one, 2.4 in tall per gain.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Raises
    ------
    ValueError
        ``history_positions`` not 3-D, or not as many names as dimensions.

    Examples
    --------
    >>> import numpy as np
    >>> import adaptquad as aq
    >>> rng = np.random.default_rng(0)
    >>> positions = rng.uniform(0.0, 500.0, size=(11, 8, 3))  # 10 iterations, 8 particles
    >>> fig = aq.plots.plot_particles(positions, ["lambda", "gamma1", "k_d"])
    >>> len(fig.axes), fig.get_suptitle()
    (3, 'Particle positions (8 particles)')
    """
    pos = np.asarray(history_positions, dtype=float)
    if pos.ndim != 3:
        raise ValueError("history_positions must have shape (iters+1, n_particles, dim)")
    names = list(names)
    if len(names) != pos.shape[2]:
        raise ValueError(f"{pos.shape[2]} dimensions but {len(names)} names")
    dim = pos.shape[2]
    fig, axes = _grid(fig, dim, 1, figsize=(8.0, 2.4 * dim + 0.8))
    k = np.arange(pos.shape[0])
    for j, ax in enumerate(axes):
        for p in range(pos.shape[1]):
            ax.plot(k, pos[:, p, j], lw=0.9, alpha=0.8)
        ax.set_ylabel(f"{names[j]} [-]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("iteration")
    fig.suptitle(f"Particle positions ({pos.shape[1]} particles)")
    return fig


# ------------------------------------------------------------------------------ Monte-Carlo
_ECDF_METRICS = (("j", "J (eq. 31)", 1.0), ("settling_z_s", "z settling time [s]", 1.0),
                 ("max_abs_phi", r"max $|e_\phi|$ [deg]", 180 / np.pi),
                 ("rms_z", "RMS $e_z$ [m]", 1.0))


def _wide(values) -> bool:
    """True when the positive finite values span more than two decades (use a log axis)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size) and v.max() / v.min() > 100


def plot_ecdf(study, metrics=_ECDF_METRICS, fig: Figure | None = None) -> Figure:
    """The empirical CDFs of key metrics of a Monte-Carlo study, one curve per gain set.

    Four panels, each the fraction of flights (y) with a metric at most x, a logarithmic x
    axis where the values span more than two decades. The default metrics: the study's
    ``"j"`` (the scenario's index, ``cost.form``), the settling time of z [s], the largest
    abs(e_phi) [deg] and the RMS error of z [m]. This is ``ecdf.png`` of
    ``adaptquad montecarlo``.

    Parameters
    ----------
    study : Study
        From :func:`adaptquad.montecarlo`.
    metrics : sequence of (str, str, float), optional
        Up to four ``(key, axis label, scale)``: a metric of ``study.tables[label]``, its
        axis label, and the factor it is multiplied by (``180 / pi`` shows radians in
        degrees).
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    See Also
    --------
    adaptquad.summarise : The same metrics' statistics.

    Examples
    --------
    >>> import adaptquad as aq
    >>> study = aq.montecarlo(aq.load_scenario("sim3-uncertain"), 16,
    ...                       gains={"slow": {"lambda": 0.4}}, record=4)
    >>> fig = aq.plots.plot_ecdf(study)
    >>> len(fig.axes), fig.axes[1].get_xlabel()
    (4, 'z settling time [s]')
    >>> [line.get_label() for line in fig.axes[0].get_lines()]
    ['scenario', 'slow']
    >>> fig = aq.plots.plot_ecdf(study, metrics=[("rms_psi", "RMS e_psi [deg]", 57.3)])
    """
    fig, axes = _grid(fig, 2, 2, figsize=(10.0, 7.0))
    n = study.n_samples
    for ax, (key, label, scale) in zip(axes, metrics, strict=False):
        if key == "j" and label == _ECDF_METRICS[0][1]:
            label = ("J, the paper's index (eq. 31)" if study.scenario.cost.form == "paper"
                     else "J, the tracking index")
        for g in study.gain_sets:
            x = np.sort(np.asarray(study.tables[g.label][key], dtype=float) * scale)
            ax.step(x, np.arange(1, n + 1) / n, where="post", label=g.label)
        if _wide(np.concatenate([np.asarray(study.tables[g.label][key]) * scale
                                 for g in study.gain_sets])):
            ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of flights")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"ECDF over {n} samples - {study.scenario.name} (seed {study.seed})")
    return fig


def plot_envelopes(study, fig: Figure | None = None) -> Figure | None:
    """The time envelopes of a study's recorded flights: median and 5-95 % band, per gain set.

    Four panels over time, z [m] and the angles [deg]: for each gain set the median and
    the 5-95 % percentile band over its recorded samples (the first ``record`` samples of
    :func:`adaptquad.montecarlo`), and the reference of sample 0 dashed. This is
    ``envelopes.png`` of ``adaptquad montecarlo``.

    Parameters
    ----------
    study : Study
        From :func:`adaptquad.montecarlo` with ``record`` > 0.
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure; None when the study recorded no flights (``record = 0``).

    Examples
    --------
    >>> import adaptquad as aq
    >>> study = aq.montecarlo(aq.load_scenario("sim3-uncertain"), 16,
    ...                       gains={"slow": {"lambda": 0.4}}, record=4)
    >>> fig = aq.plots.plot_envelopes(study)
    >>> fig.get_suptitle()
    'Envelopes of the first 4 samples - sim3-uncertain'
    >>> aq.plots.plot_envelopes(aq.montecarlo(study.scenario, 8, record=0)) is None
    True
    """
    if not study.envelopes:
        return None
    fig, axes = _grid(fig, 2, 2)
    for gi, g in enumerate(study.gain_sets):
        env = study.envelopes.get(g.label)
        if env is None:
            continue
        t = env["t"]
        ok = np.isfinite(t)
        q = env["q"][:, ok] * _OUT_SCALE
        color = f"C{gi}"
        for i, ax in enumerate(axes):
            lo, med, hi = np.nanpercentile(q[:, :, i], [5, 50, 95], axis=0)
            ax.fill_between(t[ok], lo, hi, color=color, alpha=0.2, lw=0)
            ax.plot(t[ok], med, color=color, lw=1.2,
                    label=f"{g.label} (median, 5-95 %)" if i == 0 else None)
            if gi == 0:
                ax.plot(t[ok], env["qd"][0, ok, i] * _OUT_SCALE[i], "k--", lw=0.8,
                        label="reference" if i == 0 else None)
            _time_axis(ax, _OUT_LABELS[i])
    axes[0].legend(fontsize="small")
    n_rec = next(iter(study.envelopes.values()))["q"].shape[0]
    fig.suptitle(f"Envelopes of the first {n_rec} samples - {study.scenario.name}")
    return fig


def plot_sensitivity(study, metric: str = "j", fig: Figure | None = None) -> Figure | None:
    """A metric against the drawn quantity it depends on most, one scatter per gain set.

    The quantity is the one of largest absolute Spearman rank correlation with ``metric``
    over the first gain set's flights; the title gives it and the next three. A
    logarithmic y axis where the values span more than two decades. This is
    ``sensitivity.png`` of ``adaptquad montecarlo``.

    Parameters
    ----------
    study : Study
        From :func:`adaptquad.montecarlo`.
    metric : str, default "j"
        A metric of ``study.tables[label]`` (``"j"``, ``"settling_z_s"``, ``"rms_phi"``,
        ...).
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (it is cleared); default a new one.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure; None when no drawn quantity (or the metric) varies over the samples.

    Examples
    --------
    >>> import adaptquad as aq
    >>> study = aq.montecarlo(aq.load_scenario("sim3-uncertain"), 16,
    ...                       gains={"slow": {"lambda": 0.4}}, record=4)
    >>> fig = aq.plots.plot_sensitivity(study, "settling_z_s")
    >>> ax = fig.axes[0]
    >>> ax.get_ylabel(), ax.get_title().startswith("most influential: ")
    ('settling_z_s', True)
    """
    from .montecarlo import rank_correlations

    first = study.gain_sets[0].label
    ranks = rank_correlations(study, first, metric)
    if not ranks:
        return None
    name, rho = ranks[0]
    base, _, ch = name.partition(".")
    from .scenario import OUTPUTS

    v = study.values[base]
    x = v[:, OUTPUTS.index(ch)] if ch else v
    fig, ax = _single(None, fig, figsize=(7.0, 5.0))
    for gi, g in enumerate(study.gain_sets):
        y = np.asarray(study.tables[g.label][metric], dtype=float)
        ax.scatter(x, y, s=4, alpha=0.5, color=f"C{gi}", label=g.label)
    if _wide(np.concatenate([np.asarray(study.tables[g.label][metric])
                             for g in study.gain_sets])):
        ax.set_yscale("log")
    ax.set_xlabel(name)
    ax.set_ylabel(metric)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    others = ", ".join(f"{n} {r:+.2f}" for n, r in ranks[1:4])
    ax.set_title(f"most influential: {name} (Spearman rho = {rho:+.2f}, {first})\n"
                 f"next: {others}", fontsize="small")
    return fig


def plot_tuning_history(histories: dict, title: str = "", ax=None,
                        fig: Figure | None = None) -> Figure:
    """A robust tuning's best-so-far training score against flights, one line per run.

    Steps of the best mean J found so far against the number of flights flown, on a log
    scale.

    Parameters
    ----------
    histories : dict of str to dict
        Label -> a robust tuning result's ``"history"`` (:func:`adaptquad.tune`), a dict of
        ``"flights"`` (cumulative flights) and ``"best_cost"`` (the best training score so
        far), two lists of the same length; an empty one is skipped.
    title : str, optional
        Figure title; default ``"Best-so-far against flights"``.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.
    fig : matplotlib.figure.Figure, optional
        Without ``ax``: draw into this figure (it is cleared).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Examples
    --------
    >>> import adaptquad as aq
    >>> runs = {"de": {"flights": [16, 32, 48], "best_cost": [2.0, 1.1, 0.9]},
    ...         "cmaes": {"flights": [16, 32, 48], "best_cost": [1.5, 1.4, 0.7]}}
    >>> fig = aq.plots.plot_tuning_history(runs, title="sim3-uncertain")
    >>> [line.get_label() for line in fig.axes[0].get_lines()]
    ['de', 'cmaes']
    >>> fig.get_suptitle()
    'sim3-uncertain'
    """
    fig, ax = _single(ax, fig, figsize=(7.0, 4.5))
    for label, h in histories.items():
        if h["flights"]:
            ax.step(h["flights"], h["best_cost"], where="post", label=label)
    ax.set_xlabel("flights")
    ax.set_ylabel("best training score (mean J)")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.suptitle(title or "Best-so-far against flights")
    return fig


def save_figure(fig: Figure, path) -> Path:
    """Write a figure to a PNG file, creating the parent folders.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure of this module (or any matplotlib figure).
    path : str or path
        The file to write; it is PNG at 120 dpi whatever its suffix.

    Returns
    -------
    pathlib.Path
        ``path``, as a :class:`~pathlib.Path`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import adaptquad as aq
    >>> result = aq.simulate(aq.load_scenario("sim3", {"simulation.duration_s": 1.0}))
    >>> fig = aq.plots.plot_tracking(result)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = aq.plots.save_figure(fig, pathlib.Path(tmp) / "figures" / "tracking.png")
    ...     print(path.name, path.is_file(), path.read_bytes()[1:4])
    tracking.png True b'PNG'
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=120, format="png")
    return p


def standard_figures(result) -> dict:
    """The figures ``adaptquad simulate`` writes for one flight, by file stem.

    Parameters
    ----------
    result : SimResult
        A recorded flight.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        ``tracking``, ``estimates``, ``rotors``, ``xy`` and ``lyapunov``; ``disturbance``
        (with its estimate) when the observer is on; ``path3d`` for 3-D tracking.

    Examples
    --------
    >>> import adaptquad as aq
    >>> figs = aq.plots.standard_figures(aq.simulate(aq.load_scenario("sim3", {
    ...     "simulation.duration_s": 1.0})))
    >>> sorted(figs)
    ['disturbance', 'estimates', 'lyapunov', 'rotors', 'tracking', 'xy']
    """
    figs = {
        "tracking": plot_tracking(result),
        "estimates": plot_estimates(result),
        "rotors": plot_rotors(result),
        "xy": plot_xy(result),
        "lyapunov": plot_lyapunov(result),
    }
    if result.scenario.observer.enabled:
        figs["disturbance"] = plot_disturbance(result)
    if result.position_reference is not None:
        figs["path3d"] = plot_path3d(result)
    return figs
