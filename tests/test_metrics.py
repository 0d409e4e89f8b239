"""Metrics on synthetic signals whose figures are known in closed form."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen.paper_values import REDUCTION_PERCENT_EXPERIMENT, REDUCTION_PERCENT_SIMULATION, TABLE1_MAE
from isp_codegen.results import metrics

#: Mean of |sin| by the rectangle rule at 1000 samples a period: error O(h^2) from the kinks.
SAMPLED_MEAN_RTOL = 1e-5
#: Exact in exact arithmetic (whole periods, samples on the peaks): rounding only.
EXACT_RTOL = 1e-10


def _result(t, e=None, tau=None, q=None, q_ref=None):
    n = t.size
    zeros = np.zeros((n, 3))
    q = zeros if q is None else q
    q_ref = zeros if q_ref is None else q_ref
    return SimpleNamespace(t=t, e=q - q_ref if e is None else e,
                           tau=zeros if tau is None else tau, q=q, q_ref=q_ref)


def test_error_figures_of_a_sinusoid():
    amplitude = np.array([1e-3, 2e-3, 5e-4])
    t = np.arange(10000) * 1e-3               # 10 s, 1000 samples per period of 1 Hz
    e = amplitude * np.sin(2 * np.pi * t)[:, None]
    m = metrics.compute_metrics(_result(t, e=e))
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        assert m["mae"][axis] == pytest.approx(2 * amplitude[k] / np.pi, rel=SAMPLED_MEAN_RTOL)
        assert m["rmse"][axis] == pytest.approx(amplitude[k] / np.sqrt(2), rel=EXACT_RTOL)
        assert m["max_abs"][axis] == pytest.approx(amplitude[k], rel=EXACT_RTOL)


def test_mae_is_eq43_on_a_few_numbers():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    e = np.array([[1.0, -2.0, 0.0], [-3.0, 2.0, 0.0], [0.0, 2.0, 0.0], [4.0, -2.0, 1.0]])
    m = metrics.compute_metrics(_result(t, e=e))
    assert m["mae"] == {"roll": 2.0, "pitch": 2.0, "yaw": 0.25}
    assert m["max_abs"] == {"roll": 4.0, "pitch": 2.0, "yaw": 1.0}


def test_torque_figures_and_total_variation_of_a_sinusoid():
    amplitude, freq = np.array([0.1, 0.2, 0.05]), 2.0
    t = np.linspace(0.0, 5.0, 20001)          # 10 whole periods, ends included, peaks sampled
    tau = amplitude * np.sin(2 * np.pi * freq * t)[:, None]
    m = metrics.compute_metrics(_result(t, tau=tau))
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        assert m["torque_peak"][axis] == pytest.approx(amplitude[k], rel=EXACT_RTOL)
        assert m["torque_rms"][axis] == pytest.approx(amplitude[k] / np.sqrt(2), rel=1e-4)
        # Total variation per second of A sin(2 pi f t) is 4 A f.
        assert m["chattering"][axis] == pytest.approx(4 * amplitude[k] * freq, rel=EXACT_RTOL)


def test_switching_torque_has_a_large_total_variation():
    t = np.arange(1001) * 1e-3
    square = 0.1 * np.sign(np.sin(2 * np.pi * 100 * t + 0.1))   # +-0.1 N m at 100 Hz
    tau = np.column_stack([square, 0 * t, 0 * t])
    m = metrics.compute_metrics(_result(t, tau=tau))
    # 200 switches of 0.2 N m in one second.
    assert m["chattering"]["roll"] == pytest.approx(200 * 0.2, rel=1e-2)
    assert m["chattering"]["pitch"] == 0.0


def test_high_frequency_share_of_two_tones():
    t = np.arange(4000) * 1e-3                # 4 s: both tones on whole periods
    low, high = 0.1, 0.02
    tau = low * np.sin(2 * np.pi * 2.0 * t) + high * np.sin(2 * np.pi * 50.0 * t)
    m = metrics.compute_metrics(_result(t, tau=np.column_stack([tau, 0.1 * np.sin(2 * np.pi * t),
                                                                 0 * t])))
    assert m["torque_hf_share"]["roll"] == pytest.approx(high ** 2 / (low ** 2 + high ** 2),
                                                          rel=1e-9)
    assert m["torque_hf_share"]["pitch"] == pytest.approx(0.0, abs=1e-12)
    assert m["torque_hf_share"]["yaw"] is None            # constant torque: no power at all
    coarse = metrics.compute_metrics(_result(t[::40], tau=np.zeros((100, 3))), hf_cutoff=20.0)
    assert coarse["torque_hf_share"]["roll"] is None      # 25 Hz sampling: Nyquist 12.5 Hz


def test_pointing_error_closed_forms():
    a, b = 1e-3, 2e-3
    t = np.arange(4.0)
    q_ref = np.tile([0.3, -0.2, 0.4], (4, 1))
    offsets = np.array([[0.5, 0, 0],      # roll only: the line of sight does not move
                        [0, a, 0],        # pitch: angle a
                        [0, 0, b],        # yaw at pitch -0.2: cos(angle) = ... (below)
                        [0, 0, 0]])
    m = metrics.pointing_error(q_ref + offsets, q_ref)
    assert m[0] == pytest.approx(0.0, abs=1e-15)
    assert m[1] == pytest.approx(a, rel=1e-9)
    # A yaw step b at elevation theta moves the line of sight by 2 asin(cos(theta) sin(b/2)).
    assert m[2] == pytest.approx(2 * np.arcsin(np.cos(-0.2) * np.sin(b / 2)), rel=1e-9)
    assert m[3] == 0.0
    # Pitch and yaw from level: cos(angle) = cos(theta) cos(psi).
    both = metrics.pointing_error(np.array([[0.0, 0.3, 0.4]]), np.zeros((1, 3)))
    assert both[0] == pytest.approx(np.arccos(np.cos(0.3) * np.cos(0.4)), rel=1e-12)
    summary = metrics.compute_metrics(_result(t, q=q_ref + offsets, q_ref=q_ref))
    assert summary["pointing_error_max"] == pytest.approx(m.max())
    assert summary["pointing_error_mean"] == pytest.approx(m.mean())
    assert summary["pointing_error_rms"] == pytest.approx(np.sqrt(np.mean(m ** 2)))


#: A pitch offset a moves the line of sight by a; atan2(|a x b|, a . b) keeps it to a few
#: ulps of 1 in the cross product's components, ~1e-13 relative at a = 1e-3 rad.
POINTING_RTOL = 1e-10


def test_pointing_rms_of_a_constant_offset_is_its_mean_and_max():
    """A line of sight held a constant angle off: RMS = mean = max = that angle. Catches
    an RMS about the mean (0 here) and an RMS of the per-joint errors instead."""
    a = 1e-3
    t = np.arange(50) * 1e-3
    q_ref = np.column_stack([0.2 * np.sin(t), np.zeros_like(t), 0.3 * np.cos(t)])
    q = q_ref + [0.4, a, 0.0]           # roll does not move the line of sight; pitch does
    m = metrics.compute_metrics(_result(t, q=q, q_ref=q_ref))
    for key in ("pointing_error_rms", "pointing_error_mean", "pointing_error_max"):
        assert m[key] == pytest.approx(a, rel=POINTING_RTOL), key


def test_pointing_rms_by_hand():
    """Pitch offsets a, 3a, a, 3a at yaw 0: angles a, 3a; mean 2a, RMS sqrt(5) a, max 3a.
    Catches the RMS computed as the mean (2a) or as sqrt(mean) of the angles."""
    a = 2e-4
    t = np.arange(4.0)
    q_ref = np.tile([0.1, 0.25, 0.0], (4, 1))
    q = q_ref + np.array([[0, a, 0], [0, -3 * a, 0], [0, a, 0], [0, 3 * a, 0]])
    m = metrics.compute_metrics(_result(t, q=q, q_ref=q_ref))
    assert m["pointing_error_mean"] == pytest.approx(2 * a, rel=POINTING_RTOL)
    assert m["pointing_error_rms"] == pytest.approx(np.sqrt(5) * a, rel=POINTING_RTOL)
    assert m["pointing_error_max"] == pytest.approx(3 * a, rel=POINTING_RTOL)


def test_line_of_sight_is_x_of_the_roll_frame():
    q = np.array([[0.0, 0.0, 0.0], [0.7, 0.0, np.pi / 2], [0.0, np.pi / 2, 0.0]])
    np.testing.assert_allclose(metrics.line_of_sight(q), [[1, 0, 0], [0, 1, 0], [0, 0, -1]],
                               atol=1e-15)


def test_skip_leaves_out_the_transient():
    t = np.arange(2001) * 1e-3
    e = np.where(t[:, None] < 0.5, 1.0, 1e-3) * np.ones((1, 3))
    assert metrics.compute_metrics(_result(t, e=e))["max_abs"]["roll"] == 1.0
    skipped = metrics.compute_metrics(_result(t, e=e), skip=0.5)
    assert skipped["max_abs"]["roll"] == 1e-3 and skipped["mae"]["yaw"] == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="fewer than two samples"):
        metrics.compute_metrics(_result(t, e=e), skip=5.0)


def test_paper_reductions_follow_from_its_table():
    pid = TABLE1_MAE["PID"]
    simulation = metrics.reduction_percent(pid, TABLE1_MAE["Fuzzy-adaptive (simulation)"])
    experiment = metrics.reduction_percent(pid, TABLE1_MAE["Fuzzy-adaptive (experiments)"])
    for axis in ("roll", "pitch", "yaw"):
        assert round(simulation[axis]) == REDUCTION_PERCENT_SIMULATION[axis]
        assert round(experiment[axis]) == REDUCTION_PERCENT_EXPERIMENT[axis]


#: The high-frequency share of a torque switching every step, from 10-step interval
#: statistics against the windowed FFT of every step: the window weighs the intervals
#: unequally, which moves a share of 0.99999 by 1e-6 to 1.4e-5 (the larger with the plant
#: starting on the reference); leaving out the intervals' variance drops it to ~1e-8.
HF_SHARE_ATOL = 1e-4


def test_high_frequency_share_counts_the_variance_inside_the_intervals():
    """With per-interval statistics (``tau_step_*``), the power inside each log interval
    lies above the log rate, hence above the cutoff: share = (within + share_of_means *
    between) / (within + between), here with closed forms for every term."""
    t = np.arange(4000) * 1e-3                 # 4 s of 1 kHz rows, whole periods of 2 Hz
    slow = np.array([0.1, 0.04, 0.0])          # [N m] a 2 Hz tone in the interval means
    within = np.array([0.02, 0.05, 0.03])      # [N m] RMS of +-within inside each interval
    mean = slow * np.sin(2 * np.pi * 2.0 * t)[:, None]
    ms = mean ** 2 + within ** 2
    extras = {"tau_step_mean": mean, "tau_step_ms": ms,
              "tau_step_peak": np.abs(mean) + within, "tau_step_tv": np.zeros_like(mean)}
    result = _result(t, tau=mean)
    result.extras = extras
    m = metrics.compute_metrics(result)
    # The means' 2 Hz tone has no power above 20 Hz; their variance is slow^2 / 2.
    expected = within ** 2 / (within ** 2 + slow ** 2 / 2)
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        assert m["torque_hf_share"][axis] == pytest.approx(expected[k], rel=EXACT_RTOL)
    assert m["torque_hf_share"]["yaw"] == pytest.approx(1.0)   # variance only inside
    np.testing.assert_allclose([m["torque_rms"][a] for a in ("roll", "pitch", "yaw")],
                               np.sqrt(slow ** 2 / 2 + within ** 2), rtol=EXACT_RTOL)


def test_torque_figures_of_a_decimated_log_match_the_full_rate_torque():
    """The per-step statistics let a log of every 10th step measure a torque that
    switches every step (smc, held over each step)."""
    import dataclasses

    from isp_codegen.config import Config
    from isp_codegen.loop.simulate import simulate
    from isp_codegen.motion import motion_from_spec

    motion, duration = motion_from_spec("sine"), 0.2
    held = simulate("smc", motion, duration, Config(), log_every=1).tau[:-1]  # one per step
    expected = {"torque_rms": np.sqrt(np.mean(held ** 2, axis=0)),
                "torque_peak": np.max(np.abs(held), axis=0),
                "chattering": np.sum(np.abs(np.diff(held, axis=0)), axis=0) / duration}
    decimated = simulate("smc", motion, duration, Config(), log_every=10)
    figures = metrics.compute_metrics(decimated)
    for key, values in expected.items():
        for k, axis in enumerate(("roll", "pitch", "yaw")):
            assert figures[key][axis] == pytest.approx(values[k], rel=1e-9), (key, axis)
    # The share above 20 Hz, from the full-rate torque by the windowed FFT of the
    # definition: the intervals' own variance is all of it (a ~1e-8 share without it).
    full_rate = metrics.high_frequency_share(np.arange(held.shape[0]) * 1e-4, held, 20.0)
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        assert figures["torque_hf_share"][axis] == pytest.approx(full_rate[k], abs=HF_SHARE_ATOL)
    # The decimated log alone would alias the switching away:
    aliased = metrics.compute_metrics(dataclasses.replace(decimated, extras={}))
    assert aliased["chattering"]["roll"] < 0.5 * figures["chattering"]["roll"]


def test_reduction_percent_per_axis_and_none_on_a_still_axis():
    baseline = {"roll": 4.0, "pitch": 2.0, "yaw": 0.0}
    ours = {"roll": 1.0, "pitch": 3.0, "yaw": 0.0}
    assert metrics.reduction_percent(baseline, ours) == {"roll": 75.0, "pitch": -50.0,
                                                         "yaw": None}


def test_skip_keeps_the_sample_at_its_boundary_and_counts_samples():
    t = np.arange(11) * 0.1
    e = np.tile(np.arange(11.0)[:, None], (1, 3))
    m = metrics.compute_metrics(_result(t, e=e), skip=0.3)
    # t = 0.3 is kept although 0.3 is 0.30000000000000004 in binary: 8 samples, 3..10.
    assert m["samples"] == 8 and m["skip_s"] == 0.3
    assert m["mae"]["roll"] == pytest.approx(6.5, rel=EXACT_RTOL)
    assert m["hf_cutoff_hz"] == metrics.DEFAULT_HF_CUTOFF


def test_two_samples_are_enough_and_the_error_names_the_run():
    t = np.array([1.0, 2.0])
    m = metrics.compute_metrics(_result(t, e=np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]])))
    assert m["samples"] == 2 and m["mae"] == {"roll": 2.0, "pitch": 2.0, "yaw": 2.0}
    t = np.linspace(1.0, 3.0, 5)
    with pytest.raises(ValueError, match=r"skipping 2.5 s of a 2 s run"):
        metrics.compute_metrics(_result(t), skip=2.5)


def test_high_frequency_share_with_leakage_into_the_mean_bin():
    """A cosine on the record's first bin leaks into bin 0 through the Hann window; the
    share counts f > 0 only. Periodic Hann on whole periods, in closed form: a cosine of
    amplitude L leaves (1/16 + 1/64) L^2 N^2 in bins 1 and 2 (and 1/16 in bin 0), a sine
    of amplitude H at bin k >= 2 leaves (1/64 + 1/16 + 1/64) H^2 N^2."""
    t = np.arange(4000) * 1e-3                 # N = 4000 over 4 s: bin 1 is 0.25 Hz
    low, high = 0.1, 0.02
    tau = low * np.cos(2 * np.pi * 0.25 * t) + high * np.sin(2 * np.pi * 50.0 * t)
    m = metrics.compute_metrics(_result(t, tau=np.column_stack([tau, tau, tau])))
    assert m["torque_hf_share"]["roll"] == pytest.approx(
        6 * high ** 2 / (5 * low ** 2 + 6 * high ** 2), rel=EXACT_RTOL)


def test_a_log_below_the_cutoff_gives_no_share():
    """Nyquist at or below the cutoff: None even for a torque that moves."""
    # (41 Hz, 20.45 Hz): Nyquist 20.5 Hz, just above the cutoff.
    for rate, cutoff in ((25.0, 20.0), (40.0, 20.0), (41.0, 20.0), (41.0, 20.45)):
        t = np.arange(200) / rate
        tau = 0.1 * np.sin(2 * np.pi * 3.0 * t)[:, None] * np.ones(3)
        share = metrics.compute_metrics(_result(t, tau=tau), hf_cutoff=cutoff)["torque_hf_share"]
        if rate / 2 <= cutoff:
            assert share == {"roll": None, "pitch": None, "yaw": None}, rate
        else:
            assert share["roll"] == pytest.approx(0.0, abs=1e-12), rate


def test_per_step_figures_after_a_skip_span_the_kept_rows():
    """Total variation per second over the rows kept after the skip: the span is the
    kept rows' own, t_end - t_start (not from t = 0)."""
    t = np.arange(11) * 0.1 + 1.0              # a log that starts at t = 1 s
    mean = np.zeros((11, 3))
    tv = np.tile([[0.5, 1.0, 2.0]], (11, 1))   # [N m] variation inside each interval
    tv[-1] = np.nan                            # the last row has no interval after it
    extras = {"tau_step_mean": mean, "tau_step_ms": np.full((11, 3), 1e-4),
              "tau_step_peak": np.full((11, 3), 0.01), "tau_step_tv": tv}
    for array in extras.values():
        array[-1] = np.nan
    result = _result(t, tau=mean)
    result.extras = extras
    m = metrics.compute_metrics(result, skip=0.3)   # rows at 1.3 .. 2.0: 7 intervals, 0.7 s
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        assert m["chattering"][axis] == pytest.approx(7 * tv[0, k] / 0.7, rel=EXACT_RTOL)
    assert m["torque_rms"]["roll"] == pytest.approx(1e-2, rel=EXACT_RTOL)
    assert m["torque_peak"]["yaw"] == pytest.approx(1e-2, rel=EXACT_RTOL)


def test_a_tone_on_the_cutoff_counts_only_the_bin_above():
    """A 20 Hz tone on its bin (4 s at 1 kHz, bins of 0.25 Hz) with the cutoff at 20 Hz:
    of its three Hann bins (1/64, 1/4, 1/64 of its power, times 16/6) only the one at
    20.25 Hz lies above the cutoff (f > cutoff, not >=): a share of 1/6."""
    t = np.arange(4000) * 1e-3
    tau = 0.1 * np.sin(2 * np.pi * 20.0 * t)[:, None] * np.ones(3)
    share = metrics.compute_metrics(_result(t, tau=tau), hf_cutoff=20.0)["torque_hf_share"]
    assert share["roll"] == pytest.approx(1 / 6, rel=EXACT_RTOL)


def test_one_sample_after_the_skip_is_refused():
    t = np.arange(2001) * 1e-3
    with pytest.raises(ValueError, match="fewer than two samples"):
        metrics.compute_metrics(_result(t), skip=2.0)      # only t = 2 s is left
    assert metrics.compute_metrics(_result(t), skip=1.999)["samples"] == 2


def test_two_intervals_of_statistics_are_enough():
    """Three logged rows, the last without an interval: the two intervals' statistics
    are used (their peak, not the logged samples')."""
    t = np.array([0.0, 0.1, 0.2])
    nan = np.full(3, np.nan)
    extras = {"tau_step_mean": np.array([np.zeros(3), np.zeros(3), nan]),
              "tau_step_ms": np.array([np.full(3, 4.0), np.full(3, 4.0), nan]),
              "tau_step_peak": np.array([np.full(3, 2.0), np.full(3, 2.0), nan]),
              "tau_step_tv": np.array([np.full(3, 8.0), np.full(3, 8.0), nan])}
    result = _result(t, tau=np.zeros((3, 3)))
    result.extras = extras
    m = metrics.compute_metrics(result)
    assert m["torque_peak"] == {"roll": 2.0, "pitch": 2.0, "yaw": 2.0}
    assert m["torque_rms"]["roll"] == pytest.approx(2.0, rel=EXACT_RTOL)
    assert m["chattering"]["roll"] == pytest.approx(16.0 / 0.2, rel=EXACT_RTOL)


def test_a_constant_torque_has_no_share():
    """No variance at all, inside the intervals or between them (a torque held at its
    limit): the share is None, not a ratio of rounding errors."""
    t = np.arange(100) * 1e-3
    const = np.full((100, 3), 0.2)
    extras = {"tau_step_mean": const, "tau_step_ms": const ** 2, "tau_step_peak": const,
              "tau_step_tv": np.zeros((100, 3))}
    result = _result(t, tau=const)
    result.extras = extras
    m = metrics.compute_metrics(result)
    assert m["torque_hf_share"] == {"roll": None, "pitch": None, "yaw": None}
    assert m["torque_rms"]["pitch"] == pytest.approx(0.2, rel=EXACT_RTOL)
    # The same from the logged samples alone (0.2 has no exact binary mean).
    logged = metrics.compute_metrics(_result(t, tau=const))
    assert logged["torque_hf_share"] == {"roll": None, "pitch": None, "yaw": None}


def test_a_constant_negative_torque_has_no_share_either():
    """A torque held at its negative limit: the flatness test compares the variance with
    the mean square, which is positive whatever the sign (a mean of the values is not)."""
    t = np.arange(100) * 1e-3
    held = np.tile([-0.2, -0.35, -0.5], (100, 1))
    m = metrics.compute_metrics(_result(t, tau=held))
    assert m["torque_hf_share"] == {"roll": None, "pitch": None, "yaw": None}
    assert m["torque_rms"]["yaw"] == pytest.approx(0.5, rel=EXACT_RTOL)


def test_the_skip_boundary_tolerates_times_that_accumulated_rounding():
    """A log whose times were summed interval by interval carries rounding that grows with
    t (here 3e-11 s at 50 s, well within 1e-12 of the run's 100 s): the sample at the
    boundary is still kept, as it is for exact times."""
    t = np.arange(2001) * 0.05
    t[1000] = 50.0 - 3e-11
    e = np.tile(np.arange(2001.0)[:, None], (1, 3))
    m = metrics.compute_metrics(_result(t, e=e), skip=50.0)
    assert m["samples"] == 1001
    assert m["mae"]["roll"] == pytest.approx(1500.0, rel=EXACT_RTOL)
