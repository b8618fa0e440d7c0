"""Figures say what ran and show only the panels that apply."""

from __future__ import annotations

import pytest

from fjr_mujoco import plots
from fjr_mujoco.run import RunSpec, build_run, plan_run


@pytest.fixture(scope="module")
def runs():
    out = {}
    for c in ("dsc", "pd_gravity"):
        out[c] = build_run(plan_run(RunSpec.from_options(model="two_link_paper", controller=c, duration=0.05,
                                                         backend="python"))).simulate()
    return out


def test_title_names_model_controller_rate_and_limit_not_a_path(runs):
    title = plots.run_title(runs["pd_gravity"])
    assert title.startswith("two_link_paper, pd_gravity [model-based], control 1 kHz")
    assert "torque" in title and "/" not in title  # the model by name, never the absolute scene path
    assert "(feedforward_scaled)" in plots.run_title(runs["dsc"])  # the arms' default DSC variant


def test_theta_hat_panel_only_for_adaptive_controllers(runs, tmp_path, monkeypatch):
    figs = []
    real = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, path: (figs.append(len(fig.axes)), real(fig, path))[1])
    plots.plot_tracking(runs["pd_gravity"], tmp_path / "pd.png")
    plots.plot_tracking(runs["dsc"], tmp_path / "dsc.png")
    assert figs == [3, 4]  # PD + gravity has no theta-hat: no empty fourth panel
