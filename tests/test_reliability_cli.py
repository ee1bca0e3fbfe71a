"""Issue 10, points 2-5 and 8 at the command line: signals, closed and full streams, write failures, bounds,
misuse, warnings. Signals and streams are sent to real processes (started together, to save time, and
always reaped); full disks are tiny tmpfs mounts (root only; skipped otherwise) and /dev/full."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from snake_mj import native, rrd
from snake_mj import run as cli
from snake_mj.run import main

ROOT = Path(__file__).resolve().parent.parent
needs_library = pytest.mark.skipif(not native.available(), reason="native library unavailable")


def _env(**extra):
    return dict(os.environ, PYTHONPATH=str(ROOT), **extra)


def _start(args, cwd, ignore_hup=False, close=(), env=None, **kwargs):
    """The CLI as a terminal or a scheduler starts it: SIGINT at its default disposition (a shell without
    job control starts background jobs with SIGINT ignored), SIGHUP too unless ``ignore_hup`` (nohup);
    the file descriptors ``close`` closed (``>&-``)."""
    def preexec():
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_IGN if ignore_hup else signal.SIG_DFL)
        for fd in close:
            os.close(fd)

    kwargs.setdefault("stdout", subprocess.PIPE)
    kwargs.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen([sys.executable, "-m", "snake_mj.run", *args], cwd=cwd, env=env or _env(), text=True,
                            preexec_fn=preexec, **kwargs)


@contextlib.contextmanager
def _reaped(procs):
    """Kill and reap whatever is still running when the test ends, however it ends."""
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            with contextlib.suppress(Exception):
                p.communicate(timeout=30)


def _wait_for_data(path: Path, size: int, proc, timeout: float = 60.0) -> None:
    """Until the run's recording holds more than ``size`` bytes: the file itself, or the partial file a
    run writes beside it until it ends (``<stem>.partial-<pid>.rrd``, see docs/recording.md)."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        for f in [path, *path.parent.glob(f"{path.stem}.partial-*{path.suffix}")]:
            if f.exists() and f.stat().st_size > size:
                return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not grow past {size} bytes (exit {proc.poll()})")


# -- point 2: signals --------------------------------------------------------------------------------
SIGNAL_CASES = [
    ("SIGTERM", ["--friction", "stage"]),                        # the Python friction, inside mj_step
    ("SIGHUP", ["--heading-law", "paper", "--regularize"]),      # a Python part called back from C
]
MORE_SIGNAL_CASES = [
    ("SIGINT", ["--friction", "native"]),                        # and tests/test_cli.py: Ctrl-C
    ("SIGTERM", ["--controller-backend", "python"]),
    ("SIGINT", ["--friction", "stage", "--controller-backend", "python"]),
    ("SIGHUP", ["--friction", "native"]),
]


@needs_library
@pytest.mark.parametrize("cases", [SIGNAL_CASES, pytest.param(MORE_SIGNAL_CASES, marks=pytest.mark.slow)])
def test_signals_finish_the_recording_and_the_summary(tmp_path, cases):
    """Each signal stops its run cleanly: exit 128 + the signal's number, a verifiable recording and a
    summary that agree on the last instant; with SIGHUP ignored when started (nohup), the run goes on.
    (Before the stop was kept from a function's first instruction, a SIGTERM during the stage friction
    was lost in 4 runs out of 6 and the run went on.)"""
    signal_cases = cases
    procs, cases = [], []
    for i, (name, extra) in enumerate(signal_cases):
        out, summary = tmp_path / f"r{i}.rrd", tmp_path / f"s{i}.json"
        cases.append((name, out, summary))
        procs.append(_start(["--duration", "500", "--record-rate", "1000", "--save", str(out), "--summary-json",
                             str(summary), "--quiet", *extra], tmp_path))
    nohup_out = tmp_path / "nohup.rrd"
    procs.append(_start(["--duration", "60", "--record-rate", "1000", "--save", str(nohup_out), "--quiet"],
                        tmp_path, ignore_hup=True))
    with _reaped(procs):
        for p, (name, out, _) in zip(procs, cases):
            _wait_for_data(out, 250_000, p)        # a block of samples is in the file
            p.send_signal(getattr(signal, name))
        _wait_for_data(nohup_out, 250_000, procs[-1])
        procs[-1].send_signal(signal.SIGHUP)
        for p, (name, out, summary) in zip(procs, cases):
            _, err = p.communicate(timeout=120)
            sig = getattr(signal, name)
            assert p.returncode == 128 + sig, (name, err)
            assert "Traceback" not in err and f"interrupted by {name}" in err
            assert rrd.verify(out)
            s = json.loads(summary.read_text())
            assert s["status"] == "interrupted" and s["signal"] == name and s["exit_status"] == 128 + sig
            t, cm = rrd.read_series(out, "signals/cm")
            assert 0 < s["simulated_time"] < 500 and t[-1] == pytest.approx(s["simulated_time"])
            assert np.isfinite(cm).all()
        _, err = procs[-1].communicate(timeout=120)
        assert procs[-1].returncode == 0, err                   # SIGHUP stayed ignored
        assert rrd.read_series(nohup_out, "signals/cm")[0][-1] == pytest.approx(60.0)


def test_a_signal_while_setting_up_skips_the_run(tmp_path, monkeypatch, capsys):
    """Before the loop a signal is remembered, not raised: the run does not start, the recording is
    finished (it verifies, with no samples), the summary says so."""
    real = cli._preflight

    def preflight(*args):
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*args)

    monkeypatch.setattr(cli, "_preflight", preflight)
    out, summary = tmp_path / "r.rrd", tmp_path / "s.json"
    assert main(["--duration", "2", "--save", str(out), "--summary-json", str(summary), "--quiet"]) == 143
    assert "before the run started" in capsys.readouterr().err
    s = json.loads(summary.read_text())
    assert s["status"] == "interrupted" and s["simulated_time"] == 0.0 and s["signal"] == "SIGTERM"
    assert rrd.verify(out)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL        # restored


def test_a_signal_while_finishing_lets_it_finish(tmp_path, monkeypatch, capsys):
    from snake_mj.recording import Recorder

    real = Recorder.close

    def close(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        real(self)

    monkeypatch.setattr(Recorder, "close", close)
    out, summary = tmp_path / "r.rrd", tmp_path / "s.json"
    assert main(["--duration", "1", "--save", str(out), "--summary-json", str(summary), "--quiet"]) == 130
    s = json.loads(summary.read_text())
    assert s["status"] == "completed" and s["signal"] == "SIGINT" and s["exit_status"] == 130
    assert rrd.verify(out) and rrd.read_series(out, "signals/cm")[0][-1] == pytest.approx(1.0)
    assert "both were finished" in capsys.readouterr().err


def test_a_third_signal_gives_up(monkeypatch):
    exits = []
    monkeypatch.setattr(os, "_exit", exits.append)
    sig = cli._Signals()
    for _ in range(3):
        sig._handle(signal.SIGTERM, None)      # not raising: outside the run
    assert exits == [143] and sig.name == "SIGTERM"


# -- streams ----------------------------------------------------------------------------------------------
def test_a_closed_pipe_and_a_full_stdout(tmp_path):
    """``python -m snake_mj.run | head -1`` exits 0 with nothing on stderr; ``> /dev/full`` exits 1 with
    one line saying so."""
    with open("/dev/full", "w") as full:
        procs = [_start(["--duration", "1", "--no-save"], tmp_path),
                 _start(["--duration", "1", "--no-save"], tmp_path, stdout=full)]
        with _reaped(procs):
            head = procs[0].stdout.readline()
            procs[0].stdout.close()                       # the reader goes away after one line
            assert head.startswith("status: completed")
            err = procs[0].stderr.read()
            assert procs[0].wait(timeout=60) == 0, err
            assert err == ""
            _, err = procs[1].communicate(timeout=60)
    assert procs[1].returncode == 1
    assert err.strip().splitlines() == ["python -m snake_mj.run: error: writing the summary to stdout: No space "
                                        "left on device"]


@pytest.mark.slow
def test_closed_stdout_and_stderr(tmp_path):
    """``>&-`` and ``2>&-``: Python then has no sys.stdout (sys.stderr); the run still completes."""
    procs = [_start(["--duration", "1", "--no-save"], tmp_path, stdout=subprocess.DEVNULL, close=(1,)),
             _start(["--duration", "1", "--no-save", "--c-t", "30"], tmp_path, stderr=subprocess.DEVNULL,
                    close=(2,))]
    with _reaped(procs):
        for p in procs:
            p.communicate(timeout=60)
            assert p.returncode == 0


# -- point 4: write failures ------------------------------------------------------------------------------
def _one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("python -m snake_mj.run: error: ")
    return lines[0]


def test_summary_to_dev_full_and_dev_stdout(tmp_path, capfd):
    assert main(["--duration", "0.5", "--no-save", "--quiet", "--summary-json", "/dev/full"]) == 1
    assert "/dev/full: No space left on device" in _one_error_line(capfd.readouterr().err)
    assert main(["--duration", "0.5", "--no-save", "--quiet", "--summary-json", "/dev/stdout"]) == 0
    assert json.loads(capfd.readouterr().out)["status"] == "completed"


@pytest.mark.parametrize("save,summary,why", [
    (None, "/proc/snake_mj.json", "--summary-json"),                       # cannot be created, even as root
    (None, "{file}/sub/s.json", "--summary-json"),                          # under a regular file
    (None, "a" * 300 + ".json", "more than the"),                           # name too long
    ("a" * 300 + ".rrd", None, "more than the"),
    ("/dev/full", None, "not a regular file"),
    ("{tmp}", None, "directory"),
    ("x.rrd", "x.rrd", "both would be written to one file"),
    ("c.toml", None, "--config file"), (None, "c.toml", "--config file"),
])
def test_outputs_are_checked_before_the_run(tmp_path, monkeypatch, capsys, save, summary, why):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    (tmp_path / "c.toml").write_text("duration = 0.5\n")
    fill = {"file": tmp_path / "file", "tmp": tmp_path}
    args = ["--config", "c.toml", "--quiet"]
    args += ["--save", save.format(**fill)] if save else ["--no-save"]
    args += ["--summary-json", summary.format(**fill)] if summary else []
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert why in _one_error_line(capsys.readouterr().err)
    assert (tmp_path / "c.toml").read_text() == "duration = 0.5\n"
    assert not (tmp_path / "x.rrd").exists()


def test_summary_json_is_replaced_whole(tmp_path):
    """Written to a sibling and renamed: an old summary survives a run whose summary cannot be written,
    and no temporary file is left; the JSON holds no NaN (null instead)."""
    summary = tmp_path / "s.json"
    assert main(["--duration", "0.2", "--no-save", "--quiet", "--summary-json", str(summary)]) == 0
    text = summary.read_text()
    assert "NaN" not in text and "Infinity" not in text
    s = json.loads(text)
    assert s["last_quarter_max_abs_cross_track"] is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


@pytest.mark.parametrize("content,word", [(b"duration = \xff\xfe\n", "UTF-8"), (None, "directory"),
                                          (b"duration = = 1\n", "TOML")])
def test_unreadable_configs(tmp_path, capsys, content, word):
    cfg = tmp_path / "c.toml"
    if content is None:
        cfg.mkdir()
    else:
        cfg.write_bytes(content)
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(cfg), "--no-save", "--quiet"])
    assert exc.value.code == 2
    line = _one_error_line(capsys.readouterr().err)
    assert word.lower() in line.lower() and str(cfg) in line


# -- full disks: tiny tmpfs mounts ----------------------------------------------------------------------
@pytest.fixture
def tiny_disk(tmp_path):
    """A 16 MiB tmpfs (unmounted afterwards), or skip: mounting needs root."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("mounting a tmpfs needs root")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def _fill(disk: Path, leave_bytes: int) -> None:
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    with open(disk / "filler", "wb") as fh:
        with contextlib.suppress(OSError):
            fh.write(b"\0" * max(free - leave_bytes, 0))


def test_a_recording_that_would_not_fit_is_refused(tiny_disk, capsys):
    with pytest.raises(SystemExit) as exc:     # 200 s at 1 kHz: ~75 MiB
        main(["--save", str(tiny_disk / "r.rrd"), "--record-rate", "1000", "--quiet"])
    assert exc.value.code == 2
    assert "room for the recording" in _one_error_line(capsys.readouterr().err)
    assert not (tiny_disk / "r.rrd").exists()


@needs_library
@pytest.mark.parametrize("leave", [2**20, pytest.param(0, marks=pytest.mark.slow)])
def test_a_disk_filling_up_mid_run(tiny_disk, tmp_path, leave):
    """Another process fills the disk while the run goes: the run stops with exit 1 and a one-line cause.
    With 1 MiB left, the recording is finished and verifies up to the stop; with nothing left, Rerun's
    file sink fails, and then either reports it when closed or never answers again (given up after
    SNAKE_MJ_CLOSE_TIMEOUT_S; both seen), and ``snake_mj.rrd.repair`` recovers what reached the file."""
    out, summary = tiny_disk / "r.rrd", tmp_path / "s.json"
    # 1000 s: a run whose recording is estimated to fit the 16 MiB disk at the start (the rows of 63
    # numbers at N = 4 since the contact signals: 2000 s no longer passes the start's check)
    p = _start(["--duration", "1000", "--record-rate", "10", "--save", str(out), "--summary-json", str(summary),
                "--quiet"], tmp_path, env=_env(SNAKE_MJ_CLOSE_TIMEOUT_S="3"))
    with _reaped([p]):
        _wait_for_data(out, 300_000, p)
        _fill(tiny_disk, leave)
        _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    assert "Traceback" not in err
    ours = [line for line in err.splitlines() if line.startswith("python -m snake_mj.run")]
    assert ours and all(": error: " in line for line in ours)
    assert "its disk has" in ours[0]
    s = json.loads(summary.read_text())
    assert s["status"] == "write_failed" and s["exit_status"] == 1 and 0 < s["simulated_time"] < 1000
    (tiny_disk / "filler").unlink()
    if leave:
        assert rrd.verify(out)
        assert rrd.read_series(out, "signals/cm")[0][-1] == pytest.approx(s["simulated_time"])
    else:
        assert "could not be finished" in err      # within 3 s, or Rerun's writer thread gave up first
        assert rrd.repair(out) and rrd.read_series(out, "signals/cm")[0][-1] > 0


def test_a_recorder_that_fails_mid_run_stops_it_as_a_write_failure(tmp_path, monkeypatch, capsys):
    """When Rerun's file sink dies between two free-space checks (seen once in CI with the disk filled to
    0 bytes: "File-writer thread shut down prematurely" from append_rows), the run stops there as a
    write failure of the recording: exit 1, one line naming the file and the cause, the summary says
    write_failed with what was simulated, no traceback."""
    from snake_mj.recording import Recorder

    calls = []
    original = Recorder.append_rows

    def failing(self, rows):
        calls.append(len(rows))
        if len(calls) > 2:
            raise RuntimeError("File-writer thread shut down prematurely")
        original(self, rows)

    monkeypatch.setattr(Recorder, "append_rows", failing)
    out, summary = tmp_path / "r.rrd", tmp_path / "s.json"
    code = main(["--duration", "20", "--save", str(out), "--summary-json", str(summary), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    line = _one_error_line(err)
    assert f"--save {out}: writing it failed (File-writer thread shut down prematurely); its disk has" in line
    s = json.loads(summary.read_text())
    assert s["status"] == "write_failed" and s["exit_status"] == 1
    assert 0 < s["simulated_time"] < 20 and len(calls) == 3     # stopped at the failing block


# -- point 3: bounded before it starts -------------------------------------------------------------------
@pytest.mark.parametrize("args,name", [
    (["--n-links", "10000"], "n_links"), (["--timestep", "1e-300"], "timestep"),
    (["--duration=1e308"], "duration"), (["--duration", "1e6"], "fit in memory"),
    (["--duration", "1e5", "--record-rate", "1000"], "--record-rate"), (["--control-period", "20"], "control_period"),
    (["--path", "sine", "--path.amplitude", "1e300"], "OverflowError"),
    (["--path", "slope", "--path.kappa_1", "5e-324"], "can be evaluated at the start"),
    (["--heading-law", "paper", "--regularize", "--heading.omega_n", "1e300"], "OverflowError"),
])
def test_out_of_bounds_is_refused_before_anything_runs(tmp_path, capsys, args, name):
    with pytest.raises(SystemExit) as exc:
        main(args + ["--save", str(tmp_path / "r.rrd"), "--quiet"])
    assert exc.value.code == 2
    assert name in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "r.rrd").exists()


def test_a_sample_rate_below_one_per_run_keeps_the_ends(tmp_path):
    s = tmp_path / "s.json"
    assert main(["--duration", "1", "--record-rate", "5e-324", "--no-save", "--quiet", "--summary-json", str(s)]) == 0
    assert json.loads(s.read_text())["simulated_time"] == pytest.approx(1.0)


NUMERIC_FLAGS = ["--duration", "--n-links", "--timestep", "--control-period", "--c-t", "--c-n", "--mu-t", "--mu-n",
                 "--lookahead", "--record-rate", "--path.kappa_1", "--path.kappa_2", "--heading.k_p", "--heading.k_d",
                 "--heading.phi0_max", "--gait.alpha", "--gait.omega", "--gait.delta"]
NASTY = ["0", "-1", "1e-300", "5e-324", "1e300", "1e308", "nan", "inf", "-inf", "1e309", "[1,2]", "true", "x"]


@pytest.mark.parametrize("flag", NUMERIC_FLAGS)
def test_every_value_of_a_numeric_flag_runs_or_is_refused(flag, tmp_path, capsys):
    """A seeded sample of nasty values per flag (all of them in the slow variant below): exit 0, 2 or 3,
    never a traceback."""
    values = np.random.default_rng(abs(hash(flag)) % 2**32).choice(NASTY, size=4, replace=False)
    _nasty(flag, values, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("flag", NUMERIC_FLAGS)
def test_every_value_of_a_numeric_flag_runs_or_is_refused_all(flag, capsys):
    _nasty(flag, NASTY, capsys)


def _nasty(flag, values, capsys):
    for value in values:
        args = [f"{flag}={value}", "--no-save", "--quiet"] + ([] if flag == "--duration" else ["--duration", "0.01"])
        try:
            code = main(args)
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code in (0, 2, 3), (flag, value, code, err)
        assert "Traceback" not in err, (flag, value, err)


# -- point 8: warnings --------------------------------------------------------------------------------------
@pytest.mark.parametrize("args,words", [
    (["--gamma-rate", "0.5"], "guidance 'rate'"), (["--regularize"], "heading 'paper'"),
    (["--c-t", "30"], "cannot propel itself"),
])
def test_ignored_flags_and_useless_friction_warn_in_one_line(args, words, capsys):
    assert main(args + ["--duration", "0.05", "--no-save", "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("python -m snake_mj.run: warning: ") and words in err[0]


def test_mujoco_warnings_leave_no_log_file(tmp_path, monkeypatch, capsys):
    """A diverging run makes MuJoCo warn: one line each on stderr, no MUJOCO_LOG.TXT in the directory."""
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "div.toml"
    cfg.write_text("k_p = 1e7\nk_d = 1e4\nduration = 2.0\n")
    assert main(["--config", str(cfg), "--no-save", "--quiet", "--controller-backend", "python"]) == 3
    err = capsys.readouterr().err
    assert "python -m snake_mj.run: MuJoCo warning: Nan, Inf or huge value" in err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_default_never_fails_for_a_flag_the_user_gave(tmp_path):
    """--control-period 0.5 used to fail with an error about --record-rate (never given): its default
    of 100 Hz is now at most the control rate."""
    s = tmp_path / "s.json"
    assert main(["--control-period", "0.5", "--duration", "2", "--no-save", "--quiet", "--summary-json", str(s)]) \
        in (0, 3)
    assert json.loads(s.read_text())["simulated_time"] > 0


@pytest.mark.parametrize("line", ["link_mass = 1e-300", "link_inertia = 1e-300", "link_half_length = 1e-300"])
def test_values_whose_model_does_not_compile_are_refused(line, tmp_path, capsys):
    """MuJoCo refuses these models ("mass and inertia of moving bodies must be larger than mjMINVAL",
    "fromto points too close"): exit 2 before anything runs, one line (MuJoCo's message has two)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(line + "\n")
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(cfg), "--save", str(tmp_path / "r.rrd"), "--quiet"])
    assert exc.value.code == 2
    assert "model compiles" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "r.rrd").exists()
