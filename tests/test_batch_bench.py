"""`isp bench`'s batched figures: present and consistent (times are reported, never asserted)."""
from __future__ import annotations

import pytest

from isp_codegen.loop.batch import LANES
from isp_codegen.studies.bench import batch_figures


def test_the_batched_figures_are_the_ratio_of_the_measured_rates():
    figures = batch_figures(n_steps=500, repeats=1)
    assert figures["batch_lanes"] == LANES
    for key in ("batch_steps_per_s", "batch_single_steps_per_s", "batch_exact_steps_per_s"):
        assert figures[key] > 0.0
    # The ratios are the rates' own, both counting every run's steps.
    assert figures["batch_vs_single"] == pytest.approx(
        figures["batch_steps_per_s"] / figures["batch_single_steps_per_s"], rel=1e-12)
    assert figures["batch_exact_vs_single"] == pytest.approx(
        figures["batch_exact_steps_per_s"] / figures["batch_single_steps_per_s"], rel=1e-12)
