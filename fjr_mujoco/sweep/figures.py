"""A study's figures: error distribution, the worst cases re-simulated, error against each parameter."""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fjr_mujoco.sweep.tables import worst


class FigureColumns:
    """What the figures need, one record at a time (:meth:`add`): per finished (not invalid) sample its index,
    status, max|z1| over the run and the values of the varying parameters, as compact arrays."""

    def __init__(self, cfg):
        self.varying = [n for n in sorted(cfg.spec.parameters) if cfg.spec.parameters[n].varies]
        self.n = self.diverged = self.invalid = 0
        self._err = array("d")
        self._div = array("b")
        self._vals = {n: array("d") for n in self.varying}

    def add(self, r: dict) -> None:
        self.n += 1
        if r["status"] == "invalid":
            self.invalid += 1
            return
        self.diverged += r["status"] == "diverged"
        v = r["metrics"]["max_abs_error_total"]
        self._err.append(float("nan") if v is None else v)
        self._div.append(r["status"] == "diverged")
        for n in self.varying:
            self._vals[n].append(r["values"][n])

    @property
    def err(self) -> np.ndarray:
        return np.frombuffer(self._err, dtype=float) if len(self._err) else np.zeros(0)

    @property
    def diverged_mask(self) -> np.ndarray:
        return np.frombuffer(self._div, dtype=np.int8).astype(bool) if len(self._div) else np.zeros(0, bool)

    def values(self, name: str) -> np.ndarray:
        return np.frombuffer(self._vals[name], dtype=float) if len(self._vals[name]) else np.zeros(0)


def plot_sweep(cfg, records: list[dict] | FigureColumns, fdir: Path, *, resimulate: Callable, n_worst: int = 3,
               worst_records: list[dict] | None = None) -> None:
    """error_distribution.png, worst_cases.png (re-simulated by ``resimulate(cfg, index)``), error_vs_parameters.png.

    ``records``: the records, or their :class:`FigureColumns` (then ``worst_records``, the worst records worst
    first, e.g. :meth:`fjr_mujoco.sweep.tables.Summary.worst`, names the re-simulated ones)."""
    from fjr_mujoco.plots import _save, plot_errors, plt

    if isinstance(records, FigureColumns):
        cols = records
    else:
        cols = FigureColumns(cfg)
        for r in records:
            cols.add(r)
        worst_records = worst(records, n_worst)
    fdir.mkdir(parents=True, exist_ok=True)
    err = cols.err
    div = cols.diverged_mask
    # the distribution is of the runs that finished: a diverged sample's pre-divergence error is not a tracking
    # error of the same kind, so diverged samples are counted in the title, not binned
    tracked = err[~div]
    fig, ax = plt.subplots(figsize=(6, 4))
    fin = tracked[np.isfinite(tracked) & (tracked > 0)]
    if fin.size:
        ax.hist(np.log10(fin), bins=max(5, min(40, fin.size // 2)))
    ax.set_xlabel("log10 max |z1| over the run [rad] (samples that did not diverge)")
    ax.set_ylabel("samples")
    nd, ni = cols.diverged, cols.invalid
    ax.set_title(f"{cols.n} samples: {cols.n - nd - ni} shown, {nd} diverged (not binned)"
                 + (f", {ni} invalid" if ni else ""))
    fig.tight_layout()
    _save(fig, fdir / "error_distribution.png")
    runs = [(f"#{r['index']}", resimulate(cfg, r["index"])) for r in (worst_records or [])[:n_worst]]
    if runs:  # plot_errors marks and labels a diverged run itself
        plot_errors(runs, fdir / "worst_cases.png")
    varying = cols.varying
    if varying and err.size:
        cols_ = min(3, len(varying))
        rows = math.ceil(len(varying) / cols_)
        fig, axes = plt.subplots(rows, cols_, figsize=(4 * cols_, 3 * rows), squeeze=False)
        c = np.where(div, "r", "C0")
        for ax, name in zip(axes.ravel(), varying, strict=False):
            ax.scatter(cols.values(name), np.maximum(err, 1e-12), c=c, s=12)
            ax.set_yscale("log")
            ax.set_xlabel(name)
            ax.set_ylabel("max |z1| [rad]")
        for ax in axes.ravel()[len(varying):]:
            ax.axis("off")
        fig.tight_layout()
        _save(fig, fdir / "error_vs_parameters.png")
