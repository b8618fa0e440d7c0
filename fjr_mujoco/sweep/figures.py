"""A study's figures: error distribution, the worst cases re-simulated, error against each parameter."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fjr_mujoco.sweep.tables import worst


def plot_sweep(cfg, records: list[dict], fdir: Path, *, resimulate: Callable, n_worst: int = 3) -> None:
    """error_distribution.png, worst_cases.png (re-simulated by ``resimulate(cfg, index)``), error_vs_parameters.png."""
    from fjr_mujoco.plots import _save, plot_errors, plt

    fdir.mkdir(parents=True, exist_ok=True)
    ok = [r for r in records if r["status"] != "invalid"]
    err = np.array([r["metrics"]["max_abs_error_total"] for r in ok], dtype=float)
    # the distribution is of the runs that finished: a diverged sample's pre-divergence error is not a tracking
    # error of the same kind, so diverged samples are counted in the title, not binned
    tracked = np.array([r["metrics"]["max_abs_error_total"] for r in ok if r["status"] == "ok"], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 4))
    fin = tracked[np.isfinite(tracked) & (tracked > 0)]
    if fin.size:
        ax.hist(np.log10(fin), bins=max(5, min(40, fin.size // 2)))
    ax.set_xlabel("log10 max |z1| over the run [rad] (samples that did not diverge)")
    ax.set_ylabel("samples")
    nd = sum(r["status"] == "diverged" for r in records)
    ni = sum(r["status"] == "invalid" for r in records)
    ax.set_title(f"{len(records)} samples: {len(records) - nd - ni} shown, {nd} diverged (not binned)"
                 + (f", {ni} invalid" if ni else ""))
    fig.tight_layout()
    _save(fig, fdir / "error_distribution.png")
    runs = [(f"#{r['index']}", resimulate(cfg, r["index"])) for r in worst(records, n_worst)]
    if runs:  # plot_errors marks and labels a diverged run itself
        plot_errors(runs, fdir / "worst_cases.png")
    varying = [n for n in sorted(cfg.spec.parameters) if cfg.spec.parameters[n].varies]
    if varying and ok:
        cols = min(3, len(varying))
        rows = math.ceil(len(varying) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
        for ax, name in zip(axes.ravel(), varying, strict=False):
            x = np.array([r["values"][name] for r in ok])
            c = ["r" if r["status"] == "diverged" else "C0" for r in ok]
            ax.scatter(x, np.maximum(err, 1e-12), c=c, s=12)
            ax.set_yscale("log")
            ax.set_xlabel(name)
            ax.set_ylabel("max |z1| [rad]")
        for ax in axes.ravel()[len(varying):]:
            ax.axis("off")
        fig.tight_layout()
        _save(fig, fdir / "error_vs_parameters.png")
