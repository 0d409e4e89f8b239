"""Output files: whole or not at all, the umask respected, interruptions leave nothing."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from isp_codegen.errors import UserError
from isp_codegen.files import atomic_write, ensure_folder, json_safe, write_text_atomic


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("previous")

    def fail(tmp: Path) -> None:
        tmp.write_text("half")
        raise RuntimeError("disk pulled out")
    with pytest.raises(RuntimeError):
        atomic_write(path, fail)
    assert path.read_text() == "previous" and _hidden(tmp_path) == []


def test_an_os_error_while_writing_is_one_line_naming_the_file(tmp_path):
    def full(tmp: Path) -> None:
        raise OSError(28, "No space left on device")
    with pytest.raises(UserError, match=r"out\.txt: cannot write: No space left on device"):
        atomic_write(tmp_path / "out.txt", full)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_the_mode_follows_the_umask(umask, tmp_path):
    old = os.umask(umask)
    try:
        path = write_text_atomic(tmp_path / "out.txt", "x")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_targets_that_cannot_be_written(tmp_path):
    with pytest.raises(UserError, match="is a directory"):
        write_text_atomic(tmp_path, "x")
    with pytest.raises(UserError, match="does not exist"):
        write_text_atomic(tmp_path / "missing" / "out.txt", "x")
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match="is a file"):
        ensure_folder(tmp_path / "file")


def test_json_safe_says_what_json_cannot():
    import numpy as np
    assert json_safe({"limit": np.array([1.0, np.inf, -np.inf]), "mae": np.nan,
                      "n": np.int64(3), "ok": np.bool_(True)}) == \
        {"limit": [1.0, "inf", "-inf"], "mae": None, "n": 3, "ok": True}


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_a_long_write_leaves_nothing(signum, tmp_path):
    """A CSV of a quarter of a million rows takes a while to write: interrupt it there.

    The run is stopped (SIGSTOP) as soon as its hidden temporary appears, so that the
    signal lands while the write is surely unfinished, however loaded the machine: a
    run that finished in the meantime is tried again, not taken for an interrupted one.
    """
    out = tmp_path / "run.csv"
    for _attempt in range(3):
        proc = subprocess.Popen(
            [sys.executable, "-m", "isp_codegen.cli", "simulate", "--controller", "pid",
             "--motion", "sine", "--duration", "25", "--log-every", "1", "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path,
            # A background job inherits SIGINT ignored, and Python then keeps it ignored.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        deadline = time.monotonic() + 300
        while not _hidden(tmp_path) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        proc.send_signal(signal.SIGSTOP)
        if proc.poll() is None and _hidden(tmp_path):
            break   # stopped in the middle of the write
        proc.send_signal(signal.SIGCONT)
        proc.communicate(timeout=120)
        out.unlink(missing_ok=True)
    else:
        pytest.skip("every run finished writing before it could be stopped")
    proc.send_signal(signum)
    proc.send_signal(signal.SIGCONT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == (143 if signum == signal.SIGTERM else 130), err
    assert not out.exists() and _hidden(tmp_path) == [], _hidden(tmp_path)
    assert b"Traceback" not in err
