"""Figures: every PNG is written, whole, with no temporary file left behind."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen import plots
from isp_codegen.motion import CsvMotion, SineMotion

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
