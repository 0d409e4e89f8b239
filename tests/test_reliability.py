"""Faults a user meets, each class as named cases or a property (hypothesis, seeded):
bounded readers, the catch-all's names, the one atomic writer, divergence advice,
plausible bodies, the IMU log reader, sweep folders.

Every case asserts what the README's "Bad input and faults" table promises: a
``UserError`` (exit 2, one ``isp: error:`` line) naming the file or the key, nothing
left behind, or a value computed independently of the code under test.
"""
from __future__ import annotations

import json
import os
import signal
import stat
import zipfile
from types import SimpleNamespace

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from isp_codegen import cli, files, reading  # noqa: E402
from isp_codegen.config import HealthSettings, config_from_dict, load_config  # noqa: E402
from isp_codegen.errors import UserError, handled, handling  # noqa: E402
from isp_codegen.gimbal.gimbal_file import PRESET_DIR, c_comment_safe, parse_gimbal, read_gimbal_file  # noqa: E402
from isp_codegen.plausibility import MAX_COM_DISTANCE, MAX_MOMENT, MIN_MOMENT  # noqa: E402
from isp_codegen.results import record as records  # noqa: E402

PROPERTY_SETTINGS = settings(max_examples=60, derandomize=True, deadline=None,
                             suppress_health_check=[HealthCheck.function_scoped_fixture])
PAN_TILT = (PRESET_DIR / "pan-tilt.toml").read_text()


def _one_line(exc: BaseException) -> str:
    message = str(exc)
    assert message and "\n" not in message
    return message


# --- bounded readers -------------------------------------------------------------------

@given(depth=st.integers(reading.MAX_DEPTH + 1, 20_000))
@PROPERTY_SETTINGS
def test_any_deep_toml_is_refused_as_too_deep_never_a_recursion_error(depth):
    text = 'name = "x"\na = ' + "[" * depth + "]" * depth + "\n"
    with pytest.raises(UserError, match="nested deeper than 64"):
        reading.parse_toml(text, "deep.toml")


@given(depth=st.integers(reading.MAX_DEPTH + 1, 200_000), kind=st.sampled_from("[{"))
@PROPERTY_SETTINGS
def test_any_deep_json_is_refused_as_too_deep_never_a_recursion_error(depth, kind):
    close = "]" if kind == "[" else "}"
    body = "[" * depth + "]" * depth if kind == "[" else '{"a":' * depth + "1" + close * depth
    with pytest.raises(UserError, match="nested deeper"):
        reading.parse_json(body, "deep.json")


@given(document=st.recursive(st.integers() | st.text(max_size=5),
                             lambda inner: st.lists(inner, max_size=3)
                             | st.dictionaries(st.text(max_size=3), inner, max_size=3),
                             max_leaves=30))
@PROPERTY_SETTINGS
def test_a_shallow_json_reads_back_as_written(document):
    assert reading.parse_json(json.dumps(document), "x.json") == document


@pytest.mark.parametrize("reader", ["gimbal", "config", "sweep", "record"])
def test_every_reader_refuses_deep_nesting_naming_the_file(reader, tmp_path):
    path = tmp_path / ("deep.json" if reader == "record" else "deep.toml")
    path.write_text("[" * 3000 + "]" * 3000 if reader == "record"
                    else "a = " + "[" * 3000 + "]" * 3000 + "\n")
    read = {"gimbal": read_gimbal_file, "config": load_config,
            "sweep": lambda p: __import__("isp_codegen.studies.sweep",
                                          fromlist=["load_sweep"]).load_sweep(p),
            "record": records.read}[reader]
    with pytest.raises(UserError) as caught:
        read(path)
    assert _one_line(caught.value).startswith(f"{path}: nested deeper")


def test_a_device_is_not_read_as_a_gimbal_file():
    with pytest.raises(UserError, match="/dev/zero: not a regular file"):
        read_gimbal_file("/dev/zero")


def test_a_file_beyond_the_limit_is_refused_before_it_is_read_whole(tmp_path):
    path = tmp_path / "big.toml"
    path.write_bytes(b"# " + b"x" * 5000 + b"\n")
    with pytest.raises(UserError, match="larger than"):
        reading.read_bytes(path, "configuration file", limit=4096)
    assert reading.read_bytes(path, "configuration file", limit=6000) == path.read_bytes()


def test_a_byte_order_mark_is_skipped_and_other_bytes_are_named(tmp_path):
    path = tmp_path / "g.toml"
    path.write_bytes(b"\xef\xbb\xbf" + PAN_TILT.encode())
    assert read_gimbal_file(path).name == "pan-tilt"
    path.write_bytes(PAN_TILT.encode()[:40] + b"\xff" + PAN_TILT.encode()[40:])
    with pytest.raises(UserError, match=r"not UTF-8 text \(byte 40\)"):
        read_gimbal_file(path)


def test_an_integer_beyond_a_double_names_its_key():
    text = PAN_TILT.replace("mass = 0.3", "mass = " + "9" * 400, 1)
    with pytest.raises(UserError, match=r"joint\[0\] \(pan\)\.mass: an integer beyond"):
        parse_gimbal(text.encode(), "g.toml")


@pytest.fixture(scope="module")
def sidecar(tmp_path_factory) -> dict:
    """A real run's .csv.json sidecar (a 0.05 s PID run)."""
    folder = tmp_path_factory.mktemp("record")
    assert cli.main(["simulate", "--controller", "pid", "--motion", "sine", "--duration",
                     "0.05", "--out", str(folder / "run.csv")]) == 0
    return json.loads((folder / "run.csv.json").read_text())


@pytest.mark.parametrize("part, value, problem", [
    ("record_version", "1", "record_version must be an integer, got a string"),
    ("config_toml", 5, "config_toml must be a string, got an integer"),
    ("motion", "boat", "motion must be an object or null, got a string"),
    ("arguments", ["duration"], "arguments must be an object, got a list"),
    ("command", None, "command must be a string, got null"),
])
def test_a_record_part_of_the_wrong_type_is_named(part, value, problem, sidecar, tmp_path):
    damaged = json.loads(json.dumps(sidecar))
    damaged["metadata"]["record"][part] = value
    path = tmp_path / "run.csv.json"
    path.write_text(json.dumps(damaged))
    with pytest.raises(UserError) as caught:
        records.read(path)
    assert _one_line(caught.value) == f"{path}: the record's {problem}"


@pytest.mark.parametrize("argument, value", [("duration", "1"), ("log_every", 2.5),
                                              ("require", "mae_roll=1"), ("window", [1]),
                                              ("motion", 3)])
def test_a_recorded_argument_of_the_wrong_type_is_named(argument, value, sidecar, tmp_path):
    damaged = json.loads(json.dumps(sidecar))
    damaged["metadata"]["record"]["arguments"][argument] = value
    path = tmp_path / "run.csv.json"
    path.write_text(json.dumps(damaged))
    with pytest.raises(UserError, match=rf"the record's arguments\.{argument} must be"):
        records.read(path)


def test_metadata_that_is_not_an_object_is_named(sidecar, tmp_path):
    path = tmp_path / "run.csv.json"
    path.write_text(json.dumps({**sidecar, "metadata": "x"}))
    with pytest.raises(UserError, match="metadata must be a JSON object, got a string"):
        records.read(path)


@pytest.mark.parametrize("damage", ["empty", "half", "no_metadata"])
def test_a_damaged_npz_is_named(damage, tmp_path):
    whole = tmp_path / "whole.npz"
    np.savez(whole, metadata=np.array(json.dumps({"record": {}})), t=np.arange(1000.0))
    path = tmp_path / "run.npz"
    data = whole.read_bytes()
    if damage == "no_metadata":
        np.savez(path, t=np.arange(3.0))
    else:
        path.write_bytes(b"" if damage == "empty" else data[:len(data) // 2])
    with pytest.raises(UserError) as caught:
        records.read(path)
    assert _one_line(caught.value).startswith(f"{path}: ")
    assert zipfile.is_zipfile(whole)  # the undamaged one is a zip: the damage is the cause


# --- the catch-all names what it handled ---------------------------------------------

def test_the_innermost_handling_names_an_error_that_names_nothing():
    with pytest.raises(OSError) as caught:
        with handling("outer.csv"):
            with handling("inner.csv"):
                raise OSError(28, "No space left on device")
    assert handled(caught.value) == "inner.csv"
    assert cli._describe(caught.value) == "inner.csv: No space left on device"


def test_a_user_error_is_left_as_it_is():
    with pytest.raises(UserError) as caught:
        with handling("x.csv"):
            raise UserError("y.toml: bad")
    assert handled(caught.value) is None


@pytest.mark.parametrize("exc, words", [
    (RecursionError(), "nested too deeply"), (ZeroDivisionError("float division by zero"),
                                              "a number out of range"),
    (OverflowError("x"), "a number out of range")])
def test_the_catch_all_words_each_kind(exc, words):
    assert words in cli._describe(exc)


def _run_main_with(monkeypatch, run) -> int:
    """cli.main on a command whose run is ``run`` (the parser is left out)."""
    parser = SimpleNamespace(parse_args=lambda argv: SimpleNamespace(run=run))
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    return cli.main([])


@pytest.mark.parametrize("signum, status, line", [(signal.SIGTERM, 143, "isp: terminated"),
                                                  (signal.SIGHUP, 129, "isp: hung up")])
def test_sighup_ends_a_run_as_sigterm_does_removing_the_temporary(signum, status, line,
                                                                  monkeypatch, tmp_path,
                                                                  capsys):
    target = tmp_path / "rep.html"

    def run(args):
        def write(tmp):
            tmp.write_text("half")
            os.kill(os.getpid(), signum)
        files.atomic_write(target, write)
        return 0

    assert _run_main_with(monkeypatch, run) == status
    assert capsys.readouterr().err.strip() == line
    assert list(tmp_path.iterdir()) == []  # neither the target nor a temporary
    assert signal.getsignal(signum) is not cli._raise_terminated  # the handler restored


# --- the one atomic writer -------------------------------------------------------------

@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_every_output_gets_the_mode_the_umask_gives(mask, tmp_path):
    old = os.umask(mask)
    try:
        path = files.write_text_atomic(tmp_path / "out.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_isp_embed_writes_with_the_umask_and_names_the_target(tmp_path):
    from isp_codegen.board.embedded import copy_sources

    old = os.umask(0o022)
    try:
        written = copy_sources("pid", tmp_path / "out")
    finally:
        os.umask(old)
    assert {stat.S_IMODE(p.stat().st_mode) for p in written} == {0o644}
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "isp_pid.h").mkdir()  # a folder in a file's place: refused by its name
    with pytest.raises(UserError, match=f"{locked / 'isp_pid.h'}: is a directory"):
        copy_sources("pid", locked)


def test_a_fifo_is_refused_and_left_a_fifo(tmp_path):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(UserError, match="not a regular file"):
        files.write_text_atomic(fifo, "{}")
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_a_write_past_the_file_size_limit_names_the_target_and_leaves_nothing(tmp_path):
    """RLIMIT_FSIZE (ulimit -f): Python ignores SIGXFSZ, so the write fails with EFBIG."""
    import subprocess
    import sys

    script = (
        "import resource, sys\n"
        "from pathlib import Path\n"
        "from isp_codegen import files\n"
        "from isp_codegen.errors import UserError\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
        "try:\n"
        f"    files.write_text_atomic(Path({str(tmp_path / 'run.csv')!r}), 'x' * 100000)\n"
        "except UserError as exc:\n"
        "    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == f"{tmp_path / 'run.csv'}: cannot write: File too large"
    assert list(tmp_path.iterdir()) == []


@given(text=st.text(max_size=40))
@PROPERTY_SETTINGS
def test_a_text_made_safe_for_a_c_comment_cannot_end_or_open_one(text):
    safe = c_comment_safe(text)
    assert "*/" not in safe and "/*" not in safe and "??" not in safe
    assert safe.isprintable()
    assert c_comment_safe(safe) == safe


def test_a_gimbal_named_to_break_c_comments_gives_c_that_compiles(tmp_path):
    """Each hostile name made safe, in a comment gcc reads strictly."""
    import shutil
    import subprocess

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no C compiler")
    names = ["cam */ oops /* x", "a*/b", "/*/", "x ??/\nint y;", "*/ int z; /*", "a\x00b"]
    source = "".join(f"/* gimbal {c_comment_safe(n)!s} */\n" for n in names) + "int ok;\n"
    path = tmp_path / "names.c"
    path.write_text(source)
    proc = subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                           "-c", str(path), "-o", str(tmp_path / "names.o")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    # Unmade, the first name ends its comment early: the same check fails.
    path.write_text(f"/* gimbal {names[0]} */\nint ok;\n")
    assert subprocess.run([gcc, "-std=c99", "-Werror", "-c", str(path), "-o",
                           str(tmp_path / "bad.o")], capture_output=True).returncode != 0


# --- plausible bodies --------------------------------------------------------------------

@pytest.mark.parametrize("old, new, key", [
    ("com = [0.0, 0.0, -0.015]", "com = [1e6, 0.0, 0.0]", r"joint\[0\] \(pan\)\.com"),
    ("com = [0.0, 0.0, -0.015]", f"com = [0.0, {MAX_COM_DISTANCE * 1.01}, 0.0]",
     r"joint\[0\] \(pan\)\.com"),
    ("inertia = [6e-4, 4e-4, 5e-4", "inertia = [6e-300, 4e-300, 5e-300",
     r"joint\[0\] \(pan\)\.inertia: principal moment 4e-300 kg m\^2 is below"),
    ("inertia = [6e-4, 4e-4, 5e-4", "inertia = [6e300, 4e300, 5e300",
     r"joint\[0\] \(pan\)\.inertia: principal moment 6e\+300 kg m\^2 is above"),
    ("gravity = 9.81", "gravity = 1e300", "gravity: 1e\\+300 m/s\\^2 is above"),
    ("mass = 0.3", "mass = 1e9", r"joint\[0\] \(pan\)\.mass"),
])
def test_bodies_beyond_any_real_gimbals_are_refused_by_key(old, new, key):
    assert old in PAN_TILT
    with pytest.raises(UserError, match=key):
        parse_gimbal(PAN_TILT.replace(old, new, 1).encode(), "g.toml")


@given(scale=st.floats(1e-3, 1e3))
@PROPERTY_SETTINGS
def test_bodies_within_the_bounds_are_read(scale):
    """The preset's tensor scaled within the bounds stays a gimbal (positive definite,
    the triangle inequality, moments inside MIN_MOMENT..MAX_MOMENT)."""
    scaled = PAN_TILT.replace("inertia = [6e-4, 4e-4, 5e-4",
                              f"inertia = [{6e-4 * scale!r}, {4e-4 * scale!r}, "
                              f"{5e-4 * scale!r}", 1)
    gimbal = parse_gimbal(scaled.encode(), "g.toml")
    assert MIN_MOMENT <= min(gimbal.joints[0].inertia[:3]) <= MAX_MOMENT


def test_the_configs_gimbal_inertia_has_the_same_bound():
    inertia = [4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 1e-300, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]
    with pytest.raises(UserError, match="I_Py: principal moment 1e-300 kg m\\^2 is below"):
        config_from_dict({"gimbal": {"inertia": inertia}}, source="c.toml")


@pytest.mark.parametrize("section, key, value", [
    ("simulation", "controller_rate", 1e-320), ("motion.boat", "hs", 1e-320),
    ("simulation", "step", 5e-324)])
def test_a_subnormal_setting_is_refused_by_key(section, key, value):
    table: dict = {}
    node = table
    for part in section.split("."):
        node = node.setdefault(part, {})
    node[key] = value
    with pytest.raises(UserError, match=rf"c\.toml: {section}\.{key} is a number below"):
        config_from_dict(table, source="c.toml")


def test_a_tiny_significant_wave_height_gives_a_tiny_sea():
    """Hs = 1e-200 m: for small waves the sea's rates scale as Hs (the hull's response
    is linear, the kinematics' products of angles vanish), so they are 1e-194 of the
    Hs = 1e-6 m sea's, not a division by zero."""
    from isp_codegen.motion import motion_from_spec

    t = np.linspace(0.0, 5.0, 11)
    rates = [motion_from_spec("boat", config_from_dict({"motion": {"boat": {"hs": hs}}}))
             .rates(t)[0] for hs in (1e-6, 1e-200)]
    assert np.max(np.abs(rates[0])) > 0
    # Second-order terms of angles of some 1e-7 rad: a relative 1e-6 covers them.
    np.testing.assert_allclose(rates[1], 1e-194 * rates[0], rtol=1e-6, atol=0)


# --- divergence advice ---------------------------------------------------------------------

def _divergence(capsys, argv) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error: the simulation diverged")
    return err[0]


def _h_lambda(message: str) -> float:
    import re

    return float(re.search(r"h \|lambda\| = ([0-9.e+-]+)", message).group(1))


def test_a_fast_sea_is_not_blamed_on_a_step_inside_rk4s_range(capsys, tmp_path):
    """afsmc on a 300 Hz sine: h |lambda| = 1.5 is inside RK4's range, so the advice
    must not call the step too large, and names the motion's time scale instead."""
    config = tmp_path / "c.toml"
    config.write_text("[motion.sine]\nfrequency = [300.0, 300.0, 300.0]\n")
    message = _divergence(capsys, ["simulate", "--controller", "afsmc", "--motion", "sine",
                                   "--duration", "0.2", "--config", str(config)])
    assert _h_lambda(message) < 2.785
    assert "too large" not in message and "inside RK4's stable range" in message
    assert "the motion changes within" in message


def test_a_step_beyond_rk4s_range_is_blamed_with_a_figure_beyond_it(capsys):
    message = _divergence(capsys, ["simulate", "--controller", "pid", "--motion", "sine",
                                   "--duration", "0.5", "--step", "0.02"])
    assert "is too large for this closed loop" in message
    assert _h_lambda(message) >= 2.785


# --- limit cycles: the at-limit share decides -------------------------------------------

def _switching_run(at_limit_share: float):
    """Torque on roll switching 400 times a second between +-0.5 N m (the limit) for
    ``at_limit_share`` of the run and +-0.2 N m (inside it) for the rest."""
    t = np.arange(20001) * 1e-4
    square = np.where(np.floor(t * 400.0) % 2 == 0, 1.0, -1.0)
    amplitude = np.where(t < at_limit_share * t[-1], 0.5, 0.2)
    tau = np.column_stack([amplitude * square, 0 * t, 0 * t])
    return SimpleNamespace(t=t, tau=tau, e=np.zeros_like(tau), q=np.zeros_like(tau),
                           q_ref=np.zeros_like(tau), w=np.zeros_like(tau),
                           dw=np.zeros_like(tau), states={}, extras={},
                           metadata={"controller": "test"})


@pytest.mark.parametrize("share, threshold, kind", [
    (0.2, 0.01, "limit_cycle"),    # between the default at-limit (1 %) and HF (50 %) shares
    (0.2, 0.3, "chattering"),      # below the configured at-limit share
    (0.005, 0.01, "chattering")])
def test_a_limit_cycle_is_judged_by_the_share_at_the_limit(share, threshold, kind):
    from isp_codegen.results.health import assess

    run = _switching_run(share)
    health = assess(run, HealthSettings(at_limit_share=threshold, startup=0.0),
                    torque_limit=[0.5, np.inf, np.inf])
    roll = health["joints"]["roll"]
    assert roll["at_limit_share"] == pytest.approx(share, abs=2e-3)
    assert roll["oscillation"] == kind


# --- compare keeps --log-rate ----------------------------------------------------------

@pytest.mark.parametrize("rate", [100.0, 250.0])
def test_compare_logs_at_the_rate_it_is_given(rate, capsys):
    duration, step = 0.2, 1e-4
    assert cli.main(["compare", "--motion", "sine", "--duration", str(duration),
                     "--controllers", "pid", "--log-rate", str(rate), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["controllers"]["pid"]["samples"] == round(duration * rate) + 1
    assert payload["settings"]["log_every"] == round(1 / (rate * step))
