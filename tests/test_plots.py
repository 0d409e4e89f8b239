"""Figures: every PNG is written, whole, with no temporary file left behind."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen.motion import CsvMotion, SineMotion
from isp_codegen.results import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXPECTED = ["base_motion.png", "tracking_error.png", "torques.png", "mae_bars.png",
            "chattering_zoom.png"]


def _fake_result(motion, scale: float, rng: np.random.Generator, duration: float = 3.0):
    """A Result-like run: the fields the figures read, logged at 1 kHz."""
    t = np.arange(int(duration * 1000) + 1) * 1e-3
    w, dw = motion.rates(t)
    e = scale * np.sin(2 * np.pi * np.outer(t, [0.2, 0.15, 0.1]))
    tau = 0.01 * np.sin(2 * np.pi * np.outer(t, [1.0, 2.0, 3.0])) \
        + scale * rng.standard_normal((t.size, 3))
    return SimpleNamespace(t=t, e=e, tau=tau, q=e, q_ref=np.zeros_like(e), w=w, dw=dw)


@pytest.fixture
def results(rng):
    motion = SineMotion()
    return motion, {name: _fake_result(motion, scale, rng)
                    for name, scale in (("afsmc", 1e-4), ("pid", 1e-3), ("smc", 3e-4))}


def test_write_plots_writes_every_figure(tmp_path, results):
    motion, runs = results
    paths = plots.write_plots(runs, motion, tmp_path / "figures")
    assert [p.name for p in paths] == EXPECTED
    for path in paths:
        assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 10_000
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(EXPECTED)


def test_a_rates_only_log_plots_its_rates(tmp_path, results):
    _, runs = results
    log = tmp_path / "imu.csv"
    t = np.arange(0.0, 4.0, 0.01)
    log.write_text("t,p,q,r\n" + "\n".join(f"{x:.6f},{np.sin(x):.6f},0,0" for x in t) + "\n")
    motion = CsvMotion(log)
    assert motion.attitude(t) is None
    path = plots.plot_base_motion(runs, motion, tmp_path / "base.png")
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_zoom_window_finds_the_switching():
    t = np.arange(5001) * 1e-3
    tau = np.zeros((t.size, 3))
    burst = (t > 3.0) & (t < 3.1)
    tau[burst, 1] = np.where(np.arange(burst.sum()) % 2, 1.0, -1.0)
    start, end = plots.zoom_window(t, tau, window=0.2)
    assert start <= 3.0 + 1e-9 and end >= 3.1 - 1e-9
    assert end - start == pytest.approx(0.2, abs=2e-3)


def test_failed_save_leaves_no_file(tmp_path, results, monkeypatch):
    motion, runs = results

    def broken(self, *args, **kwargs):
        raise RuntimeError("disk full")

    import matplotlib.figure
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken)
    with pytest.raises(RuntimeError):
        plots.write_plots(runs, motion, tmp_path)
    assert list(tmp_path.iterdir()) == []


# --- readable figures: start-up, envelopes, window, record --------------------------------

def test_the_scale_leaves_the_start_up_out_and_says_so():
    plt = plots._pyplot()
    fig, ax = plt.subplots()
    t = np.arange(3001) * 1e-3
    y = 0.01 * np.sin(2 * np.pi * t)
    y[:50] = 1.0                               # a start-up kick a hundred times larger
    ax.plot(t, y)
    plots.scale_after_startup(ax, t, y, y, 0.5)
    low, high = ax.get_ylim()
    after = y[t >= 0.5]
    span = after.max() - after.min()
    assert low == pytest.approx(after.min() - plots.SCALE_MARGIN * span)
    assert high == pytest.approx(after.max() + plots.SCALE_MARGIN * span)
    notes = [text.get_text() for text in ax.texts]
    assert notes == ["start-up off scale (to 0.5 s): peak 1"]
    plt.close(fig)


def test_envelope_is_the_min_and_max_of_each_column(rng):
    t = np.arange(100_000) * 1e-3
    y = rng.standard_normal(t.size)
    te, lo, hi, mid = plots.envelope(t, y, y, y, columns=100)
    assert te.size == 100
    for k in (0, 37, 99):                     # each bin holds 1000 samples
        chunk = y[1000 * k:1000 * (k + 1)]
        assert lo[k] == chunk.min() and hi[k] == chunk.max()
        assert mid[k] == pytest.approx(chunk.mean())
    short = plots.envelope(t[:150], y[:150], y[:150], y[:150], columns=100)
    assert short[0] is not None and short[0].size == 150   # short series are drawn as they are


def test_a_long_run_is_drawn_as_envelopes_and_a_window_as_asked(tmp_path, rng):
    motion = SineMotion()
    long_runs = {"pid": _fake_result(motion, 1e-3, rng, duration=60.0)}   # 60001 samples
    options = plots.FigureOptions(window=(10.0, 20.0))
    fig = plots.figure_tracking_error(long_runs, options)
    line = fig.axes[0].lines[0]
    x = line.get_xdata()
    assert x.min() >= 10.0 and x.max() <= 20.0
    assert len(x) == plots.ENVELOPE_COLUMNS      # 10001 points in the window, binned
    plots._pyplot().close(fig)


def test_a_figure_carries_its_record_and_footer(tmp_path, results):
    from PIL import Image

    _, runs = results
    record = {"command": "compare", "n": 1}
    options = plots.FigureOptions(footer="made by a test", record=record)
    path = plots.plot_mae_bars(runs, "sine", tmp_path / "mae.png", options)
    with Image.open(path) as image:
        assert json.loads(image.text["isp-record"]) == record
        assert image.text["Software"].startswith("isp_codegen")
    fig = plots.figure_mae_bars(runs, "sine", options)
    plots.png(fig, options)
    assert "made by a test" in [text.get_text() for text in fig.texts]


def test_zoom_window_passes_over_the_start_up_of_a_run_over_twice_its_length():
    """A 2.5 s run (over twice ZOOM_AVOID_START = 1 s, under three times) whose torque
    steps by 1 N m at 0.5 s (the start-up) and by 0.1 N m at 1.8 s: the start-up is
    passed over, and the first 0.2 s window holding the later step, samples 1600 to 1800
    at 1 kHz, is the one shown. Catches the run length from which the start-up is
    passed over raised (the window would show the step at 0.5 s)."""
    assert plots.ZOOM_AVOID_START == 1.0
    t = np.arange(2501) * 1e-3
    tau = np.zeros((t.size, 3))
    tau[500:, 0] += 1.0
    tau[1800:, 2] += 0.1
    assert plots.zoom_window(t, tau, window=0.2) == (t[1600], t[1800])


#: The band's half-width comes back from sqrt(mean square - mean^2): rounding on
#: torques of 1e-2 N m leaves ~1e-17 N m, far below this.
BAND_ATOL = 1e-12   # [N m]


def test_the_torque_band_drawn_is_the_mean_plus_and_minus_its_spread():
    """figure_torques shades, for each joint, the band from mean - std to mean + std of
    the torque inside each log interval: read back from the drawn polygon, at every
    logged time its lowest and highest points are those two, computed here from the
    per-step statistics the simulator logs. Catches either edge computed otherwise."""
    t = np.arange(301) * 1e-3          # under 2 x ENVELOPE_COLUMNS: drawn point by point
    phase = 2 * np.pi * np.outer(t, [1.0, 2.0, 3.0])
    mean = 0.01 * np.sin(phase)
    spread = 0.002 + 0.001 * np.cos(phase)
    run = SimpleNamespace(t=t, tau=mean, e=np.zeros_like(mean),
                          extras={"tau_step_mean": mean, "tau_step_ms": mean ** 2 + spread ** 2})
    fig = plots.figure_torques({"pid": run}, plots.FigureOptions())
    for k, ax in enumerate(fig.axes[:3]):
        (band,) = ax.collections
        x, y = np.concatenate([path.vertices for path in band.get_paths()]).T
        sample = np.searchsorted(t, x)
        assert np.all(t[sample] == x)      # every vertex at a logged time
        low, high = np.full(t.size, np.inf), np.full(t.size, -np.inf)
        np.minimum.at(low, sample, y)
        np.maximum.at(high, sample, y)
        np.testing.assert_allclose(low, mean[:, k] - spread[:, k], rtol=0, atol=BAND_ATOL)
        np.testing.assert_allclose(high, mean[:, k] + spread[:, k], rtol=0, atol=BAND_ATOL)
    plots._pyplot().close(fig)
