"""Figures: pure functions of results (matplotlib, Agg backend)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fjr_mujoco.atomic import atomic_path
from fjr_mujoco.result import Result


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None, **kw):
    """(figure, axes) as ``matplotlib.pyplot.subplots`` makes them, on an Agg canvas of its own: the figures here
    never need pyplot (its import costs a command about as much as the rest of matplotlib's)."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kw)


def __getattr__(name: str):
    if name == "plt":  # pyplot for the callers that draw their own figures, imported when first asked for
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        return plt
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _save(fig, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    try:
        with atomic_path(path, suffix=path.suffix) as tmp:
            fig.savefig(tmp, dpi=110, metadata={"Software": None})
    finally:
        if fig.canvas.manager is not None:  # a pyplot figure: pyplot holds it until closed
            import matplotlib.pyplot as plt
            plt.close(fig)
    return path


def _mark_divergence(ax, r: Result) -> None:
    if r.diverged:
        ax.axvline(r.time[-1] if r.time.size else 0.0, color="r", ls=":", lw=1)


def run_title(r: Result) -> str:
    """What ran, in one line: model, controller (and its law variant), control rate, torque limit, backend. The
    model is named by its folder or file name, never by an absolute path."""
    m = r.meta
    src = Path(str(m.get("model", "")))
    model = src.parent.name if src.name == "scene.xml" else (src.stem or "model")
    ctrl = m.get("controller") if isinstance(m.get("controller"), dict) else {}
    name = ctrl.get("name", "controller")
    opts = ctrl.get("options") if isinstance(ctrl.get("options"), dict) else {}
    law = opts.get("law") or opts.get("x3_law") or (ctrl["law"] if isinstance(ctrl.get("law"), str) else None)
    parts = [model, name + (f" ({law})" if law and law != "printed" else "")
             + (" [model-based]" if ctrl.get("model_based") else "")]
    period = m.get("control_period")
    if period:
        rate = 1.0 / float(period)
        parts.append(f"control {rate / 1e3:.3g} kHz" if rate >= 1e3 else f"control {rate:.3g} Hz")
    limit = m.get("torque_limit")
    if isinstance(limit, (list, tuple)) and all(v is None for v in limit):
        limit = None  # every motor unlimited
    parts.append("torque unlimited" if limit in (None, "none") else f"torque limit {limit} N m")
    if m.get("backend"):
        parts.append(f"{m['backend']} loop")
    return ", ".join(parts)


def plot_tracking(r: Result, path: str | os.PathLike[str], *, title: str = "") -> Path:
    """Per joint: q1 against qd, tracking error z1, motor torque u (and the applied torque where the record has
    it); theta-hat only for the controllers that have one. The title says what ran (:func:`run_title`)."""
    n = r["q1"].shape[1]
    has_theta = "theta_hat" in r.signals
    fig, axes = subplots(4 if has_theta else 3, 1, figsize=(8, 9 if has_theta else 7), sharex=True)
    t = r.time
    for j in range(n):
        name = (list(r.joint_names) or [f"joint{j + 1}"] * n)[j]
        axes[0].plot(t, r["q1"][:, j], label=f"q1 {name}")
        axes[0].plot(t, r["qd"][:, j], "--", color="k", lw=0.8)
        axes[1].plot(t, r["q1"][:, j] - r["qd"][:, j], label=name)
        line, = axes[2].plot(t, r["u"][:, j], label=name)
        if "u_applied" in r.signals:
            axes[2].plot(t, r["u_applied"][:, j], ":", color=line.get_color(), lw=1.0)
    if has_theta:
        axes[3].plot(t, r["theta_hat"])
        axes[3].set_ylabel("theta-hat [-]")
    axes[0].set_ylabel("q1, qd [rad]")
    axes[1].set_ylabel("z1 = q1 - qd [rad]")
    axes[2].set_ylabel("u [N m]" + (" (dotted: applied)" if "u_applied" in r.signals else ""))
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        _mark_divergence(ax, r)
    if n <= 8:
        axes[1].legend(fontsize=7, ncol=min(n, 4))
    status = " — DIVERGED at t = {:.4g} s ({})".format(r.time[-1], r.divergence["signal"]) if r.diverged else ""
    fig.suptitle((title or run_title(r)) + status, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_paper_figures(results: dict[str, Result], out_dir: str | os.PathLike[str]) -> list[Path]:
    """The paper's Figs. 1-3 for cases a and b: q1 against qd, theta-hat, u."""
    out_dir = Path(out_dir)
    paths = []
    specs = [("fig1_position.png", "q1", "link position q1 [rad]", True),
             ("fig2_theta_hat.png", "theta_hat", "parameter estimate theta-hat [-]", False),
             ("fig3_input.png", "u", "control input u [N m]", False)]
    for fname, sig, ylabel, with_ref in specs:
        fig, ax = subplots(figsize=(7, 4))
        for case, r in results.items():
            y = r[sig]
            y = y[:, 0] if y.ndim == 2 else y
            lbl = f"case {case}" + (f" (diverged at {r.time[-1]:.3g} s)" if r.diverged else "")
            ax.plot(r.time, y, label=f"{sig} {lbl}")
        if with_ref:
            longest = max(results.values(), key=lambda r: r.time.size)
            ax.plot(longest.time, longest["qd"][:, 0], "k--", lw=1, label="qd = 0.5 sin(0.5 t)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out_dir / fname))
    return paths


def plot_errors(results: Sequence[tuple[str, Result]], path: str | os.PathLike[str]) -> Path:
    """Tracking error of several runs on one axis (log scale of |z1|); diverged runs end in an x."""
    fig, ax = subplots(figsize=(11, 4.5))
    for label, r in results:
        e = np.maximum(np.max(np.abs(r["q1"] - r["qd"]), axis=1), 1e-12)
        if r.diverged:  # a diverged run is often a few ms long: mark where it stopped so it stays visible
            line, = ax.semilogy(r.time, e, label=f"{label} (diverged at {r.time[-1]:.3g} s)")
            ax.semilogy(r.time[-1:], e[-1:], "x", color=line.get_color(), ms=8)
        else:
            ax.semilogy(r.time, e, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max_j |z1| [rad]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    return _save(fig, path)


def plot_error_grid(panels: Sequence[tuple[str, Result]], path: str | os.PathLike[str], *, ncols: int = 2,
                    marks: dict[str, float | None] | None = None) -> Path:
    """Small multiples: one panel per run, max_j |z1| [rad] on a log scale against t [s]. A diverged run ends in a
    red x with its divergence time in the panel title; ``marks`` (label -> time [s] or None) draws a dotted
    vertical line (e.g. the continuous-time loop's escape time) in that panel."""
    n = len(panels)
    ncols = max(1, min(ncols, n))
    nrows = (n + ncols - 1) // ncols
    fig, axes = subplots(nrows, ncols, figsize=(3.6 * ncols, 2.3 * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax, (label, r) in zip(axes.ravel(), panels, strict=False):
        e = np.maximum(np.max(np.abs(r["q1"] - r["qd"]), axis=1), 1e-12) if r.time.size else np.array([])
        ax.semilogy(r.time, e, lw=0.9, color="C0")
        title = label
        if r.diverged:
            t_div = r.divergence["time"] if r.divergence else r.time[-1]
            if e.size:
                ax.semilogy(r.time[-1:], e[-1:], "x", color="r", ms=9, mew=2)
            title += f"\nDIVERGED at {t_div:.3g} s"
        t_mark = (marks or {}).get(label)
        if t_mark is not None:
            ax.axvline(t_mark, color="k", ls=":", lw=1)
        ax.set_title(title, fontsize=7, color="r" if r.diverged else "k")
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("|z1| [rad]", fontsize=7)
    fig.tight_layout()
    return _save(fig, path)
