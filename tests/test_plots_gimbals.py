"""Figures of any gimbal: a row (or a bar) per joint, named by the gimbal, 2 or 3 joints.

The paper's Table 1 (keyed roll, pitch, yaw) is drawn beside ours on the paper's
chain only; a figure that fails to draw leaves the others drawn and says why.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen.motion import SineMotion
from isp_codegen.results import plots

#: Joint sets of the figures: the paper's, two joints in pan-tilt's state order, two of
#: a gimbal the suite does not otherwise know, three in another order and names.
JOINT_SETS = [("roll", "pitch", "yaw"), ("tilt", "pan"), ("swivel", "nod"),
              ("head", "fork", "ring")]


def _fake_result(joints, scale: float, rng: np.random.Generator, duration: float = 2.0):
    """A Result-like run of ``joints`` logged at 1 kHz: the fields the figures read."""
    motion = SineMotion()
    n = len(joints)
    t = np.arange(int(duration * 1000) + 1) * 1e-3
    w, dw = motion.rates(t)
    e = scale * np.sin(2 * np.pi * np.outer(t, 0.1 + 0.05 * np.arange(n)))
    tau = 0.01 * np.sin(2 * np.pi * np.outer(t, 1.0 + np.arange(n))) \
        + scale * rng.standard_normal((t.size, n))
    return SimpleNamespace(t=t, e=e, tau=tau, q=e, q_ref=np.zeros_like(e), w=w, dw=dw,
                           joints=tuple(joints))


def _results(joints, rng):
    return {name: _fake_result(joints, scale, rng)
            for name, scale in (("afsmc", 1e-4), ("pid", 1e-3), ("smc", 3e-4))}


def _close(fig):
    plots._pyplot().close(fig)


@pytest.mark.parametrize("joints", JOINT_SETS, ids="-".join)
def test_every_per_joint_figure_has_a_row_per_joint_by_name(joints, rng):
    """Tracking error, torques and the torque zoom: one row per joint in state order,
    its y label and every panel's title naming the joint of that row."""
    results = _results(joints, rng)
    options = plots.FigureOptions(paper_values=joints == JOINT_SETS[0])
    for draw in (plots.figure_tracking_error, plots.figure_torques,
                 plots.figure_chattering_zoom):
        fig = draw(results, options)
        grid = np.array(fig.axes).reshape(len(joints), len(results))
        for k, joint in enumerate(joints):
            assert grid[k, 0].get_ylabel().startswith(f"{joint} "), draw.__name__
            for j, name in enumerate(results):
                assert grid[k, j].get_title().startswith(f"{name}: {joint}, "), draw.__name__
        _close(fig)


@pytest.mark.parametrize("joints", JOINT_SETS, ids="-".join)
def test_the_mae_bars_are_the_joints_and_the_papers_only_on_its_joints(joints, rng):
    """A bar group per joint, labelled by its name (the paper's symbols beside them on its
    chain); our bars' heights are each run's MAE of that joint. The paper's hatched bars
    appear on roll, pitch, yaw only, even when asked for on other joints (the case that
    raised KeyError: 'tilt'). Catches bars keyed by the paper's axes."""
    results = _results(joints, rng)
    paper = joints == JOINT_SETS[0]
    fig = plots.figure_mae_bars(results, "boat", plots.FigureOptions(paper_values=True))
    ax = fig.axes[0]
    labels = [label.get_text() for label in ax.get_xticklabels()]
    assert labels == ([plots.AXIS_LABELS[j] for j in joints] if paper else list(joints))
    handles, names = ax.get_legend_handles_labels()
    assert any("paper" in name for name in names) is paper
    for handle, name in zip(handles, names):
        if name.endswith("(ours)"):
            mae = np.mean(np.abs(results[name.split()[0]].e), axis=0)
            np.testing.assert_allclose([bar.get_height() for bar in handle.patches], mae,
                                       rtol=1e-12)
    assert len(handles[0].patches) == len(joints)
    _close(fig)
    # Asked not to (the compare command on any other chain): no paper bars, plain names.
    fig = plots.figure_mae_bars(results, "boat", plots.FigureOptions(paper_values=False))
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == list(joints)
    assert not any("paper" in name for name in fig.axes[0].get_legend_handles_labels()[1])
    _close(fig)


def test_a_figure_that_fails_is_left_out_and_the_others_drawn(rng, monkeypatch):
    """With a ``failures`` dict, a figure that raises is named in it with its error and
    the four others come back whole; without one, the error propagates."""
    results = _results(("tilt", "pan"), rng)

    def broken(*args, **kwargs):
        raise KeyError("tilt")

    monkeypatch.setattr(plots, "figure_mae_bars", broken)
    failures: dict[str, str] = {}
    figures = plots.render_figures(results, SineMotion(), plots.FigureOptions(),
                                   failures=failures)
    assert failures == {"mae_bars.png": "KeyError: 'tilt'"}
    assert list(figures) == [f for f in plots.FIGURE_NAMES if f != "mae_bars.png"]
    assert all(data.startswith(b"\x89PNG\r\n\x1a\n") for data in figures.values())
    with pytest.raises(KeyError):
        plots.render_figures(results, SineMotion(), plots.FigureOptions())
