"""The command line, end to end: scenario, recording contract, bad input, faults, interruption."""

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snake_mj import native, rrd
from snake_mj.run import main
from snake_mj.scenario import Scenario

from tests.waiting import WAIT_S, wait_until

ROOT = Path(__file__).resolve().parent.parent
CONTRACT = ["signals/cm", "signals/heading", "signals/heading_error", "signals/cross_track",
            "signals/joints/q", "signals/joints/q_ref", "signals/phi0", "signals/torque",
            "world/snake", "world/path", "world/cm"]


def _cli(*args, cwd, timeout=300, **kwargs):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "snake_mj.run", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def test_short_slope_run_writes_the_contract(tmp_path):
    out = tmp_path / "run.rrd"
    summary = tmp_path / "summary.json"
    code = main(["--path", "slope", "--duration", "3", "--save", str(out), "--summary-json",
                 str(summary), "--quiet", "--record-rate", "1000"])
    assert code == 0
    assert rrd.verify(out)
    assert set(CONTRACT) <= rrd.entities(out)
    assert rrd.has_blueprint(out)
    t, cm = rrd.read_series(out, "signals/cm")
    assert t[0] == 0.0 and t[-1] == pytest.approx(3.0) and cm.shape == (3001, 2)
    assert np.allclose(cm[0], [-3.0, -2.0])           # p(0) = p_d(0) - (3, 2)
    _, q = rrd.read_series(out, "signals/joints/q")
    _, q_ref = rrd.read_series(out, "signals/joints/q_ref")
    _, phi0 = rrd.read_series(out, "signals/phi0")
    _, tau = rrd.read_series(out, "signals/torque")
    # the recorded signals are the simulated ones (measured: bit for bit) ...
    traj = Scenario(duration=3.0).simulate()
    for recorded, simulated in ((cm, traj.cm), (q, traj.joint_angles), (q_ref, traj.q_ref),
                                (phi0[:, 0], traj.phi0), (tau, traj.torques)):
        np.testing.assert_array_equal(recorded, simulated)
    # ... and q_ref is eq. (28), column i = joint i (measured 5.6e-16 rad)
    sc = Scenario()
    serpenoid = sc.alpha * np.sin(sc.omega * t[:, None] + np.arange(3) * sc.delta)
    assert np.abs(q_ref - serpenoid - phi0).max() < 1e-14
    s = json.loads(summary.read_text())
    assert s["status"] == "completed" and s["simulated_time"] == pytest.approx(3.0)
    assert s["final_cm"] == pytest.approx(cm[-1].tolist())


NEEDS_C = "needs the native library (snake_mj/_csnake, the C controller)"


@pytest.mark.skipif(not native.available(), reason=NEEDS_C)
def test_controller_backends_give_the_same_run(tmp_path):
    runs = {}
    for backend in ("native", "python"):
        out, summary = tmp_path / f"{backend}.rrd", tmp_path / f"{backend}.json"
        assert main(["--duration", "1", "--save", str(out), "--summary-json", str(summary), "--quiet",
                     "--controller-backend", backend]) == 0
        s = json.loads(summary.read_text())
        assert s["controller_backend"] == backend
        runs[backend] = rrd.read_series(out, "signals/cm")[1]
    assert np.abs(runs["native"] - runs["python"]).max() < 1e-9


@pytest.mark.parametrize("args,why", [(["--heading-law", "paper"], "(PaperHeadingLaw) has no C kernel"),
                                      (["--friction", "actuators"], "no native friction")])
def test_native_backend_without_a_c_form_exits_2_before_writing(tmp_path, capsys, args, why):
    if not native.available():  # without it, every native request is refused for that reason first
        pytest.skip(NEEDS_C + " to refuse a controller for a reason of its own")
    out = tmp_path / "never.rrd"
    with pytest.raises(SystemExit) as exc:
        main(args + ["--controller-backend", "native", "--save", str(out), "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "controller-backend" in err and why in err and not out.exists()


def test_native_backend_without_the_library_exits_2_with_the_reason(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(native.ENVIRONMENT_SWITCH, "0")
    native._load.cache_clear()
    out = tmp_path / "never.rrd"
    try:
        with pytest.raises(SystemExit) as exc:
            main(["--controller-backend", "native", "--save", str(out), "--quiet"])
    finally:
        monkeypatch.undo()
        native._load.cache_clear()
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "controller-backend" in err and "SNAKE_MJ_NATIVE=0" in err and not out.exists()


def test_record_rate_decimates_the_recording_not_the_run(tmp_path):
    out = tmp_path / "r.rrd"
    assert main(["--duration", "1", "--save", str(out), "--quiet", "--record-rate", "50"]) == 0
    t, _ = rrd.read_series(out, "signals/heading")
    assert np.allclose(np.diff(t), 0.02)


def test_paper_law_stops_cleanly_with_a_diagnostic(tmp_path):
    out = tmp_path / "paper.rrd"
    r = _cli("--heading-law", "paper", "--duration", "5", "--save", str(out), cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    assert "sum(beta)" in r.stderr and "t = 0.0000 s" in r.stderr
    # the README: it stops at t = 0 with |sum beta| < 1e-15 (measured 6.7e-16)
    assert float(re.search(r"\|sum\(beta\)\| = ([0-9.e+-]+)", r.stderr).group(1)) < 1e-15
    assert rrd.verify(out)
    t, cm = rrd.read_series(out, "signals/cm")
    assert t.tolist() == [0.0] and cm.tolist() == [[-3.0, -2.0]]      # the one instant, at the start
    _, q = rrd.read_series(out, "signals/joints/q")
    _, tau = rrd.read_series(out, "signals/torque")
    assert q.tolist() == [[0.0, 0.0, 0.0]] and np.isnan(tau).all()   # straight; no torque computed
    # the recording says why it stopped, with the numbers (the terminal is not the only place)
    status = _text(out, "run/status")
    assert status.startswith("### Status: stopped (controller_fault)") and "t = 0.0000 s" in status
    sum_beta = float(re.search(r"\| `sum_beta` \| (\S+) \|", status).group(1))
    assert abs(sum_beta) < 1e-15 and "divides by k_p*sum(beta)" in status
    lt, texts, levels = _log(out)
    assert levels[-1] == "ERROR" and lt[-1] == 0.0 and "sum_beta" in texts[-1]
    params = _text(out, "run/parameters")
    assert "| `heading` | paper |" in params


def _text(path, entity):
    value = rrd.read_static(path, entity, "TextDocument:text")
    return value[0] if isinstance(value, list) else value


def _log(path):
    import rerun as rr

    t, _ = rrd.read_component(path, "run/log", "TextLog:text")
    texts, levels = [], []
    for c in rr.chunk.RrdReader(path).stream().filter(content="/run/log", is_static=False).to_chunks():
        b = c.to_record_batch()
        texts += [x[0] for x in b.column("TextLog:text").to_pylist()]
        levels += [x[0] for x in b.column("TextLog:level").to_pylist()]
    return t, texts, levels


def test_paper_law_regularized_runs_and_says_so(tmp_path):
    code = main(["--heading-law", "paper", "--regularize", "--duration", "1", "--no-save", "--quiet"])
    assert code == 0


@pytest.mark.parametrize("args,name", [
    (["--n-links", "1"], "n_links"), (["--duration", "0"], "duration"),
    (["--duration", "nan"], "duration"), (["--duration", "inf"], "duration"),
    (["--timestep", "-1e-3"], "timestep"), (["--c-t", "-1"], "c_t"), (["--c-n", "nan"], "c_n"),
    (["--lookahead", "0"], "lookahead"), (["--path", "spiral"], "path"),
    (["--heading-law", "magic"], "heading-law"), (["--mu-n", "-0.5"], "mu_n"),
    (["--duration", "0.0015"], "duration"), (["--record-rate", "5000"], "record-rate"),
    (["--controller-backend", "gpu"], "controller-backend"),
])
def test_bad_input_exits_2_with_a_message(args, name, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args + ["--no-save", "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert name in err and "Traceback" not in err


def test_bad_config_files(tmp_path, capsys):
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("duration = 1.0\nwarp_factor = 9\n")
    broken = tmp_path / "broken.toml"
    broken.write_text("duration = = 1\n")
    wrong_type = tmp_path / "type.toml"
    wrong_type.write_text('duration = "long"\n')
    for path, word in ((unknown, "warp_factor"), (broken, "TOML"), (tmp_path / "missing.toml", "config"),
                       (wrong_type, "duration")):
        with pytest.raises(SystemExit) as exc:
            main(["--config", str(path), "--no-save", "--quiet"])
        assert exc.value.code == 2
        assert word in capsys.readouterr().err


def test_config_file_and_flag_override(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text('path = "circle"\nduration = 0.5\nn_links = 5\nc_n = 10.0\n')
    summary = tmp_path / "s.json"
    assert main(["--config", str(cfg), "--duration", "0.2", "--no-save", "--quiet",
                 "--summary-json", str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["scenario"]["path"]["name"] == "circle" and s["scenario"]["n_links"] == 5
    assert s["scenario"]["c_n"] == 10.0 and s["simulated_time"] == pytest.approx(0.2)


def test_unwritable_save_path(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for target in (blocker / "sub" / "run.rrd", tmp_path):
        with pytest.raises(SystemExit) as exc:
            main(["--save", str(target), "--duration", "0.1", "--quiet"])
        assert exc.value.code == 2
        assert "--save" in capsys.readouterr().err


def _simulated_so_far(partials) -> float:
    """The last sample time in a partial file being written (0 before there is one)."""
    for p in partials:
        try:
            return float(rrd.read_series(p, "signals/cm")[0][-1])
        except (KeyError, OSError, ValueError, RuntimeError):   # a frame half written
            pass
    return 0.0


@pytest.mark.processes
def test_ctrl_c_keeps_the_recording(tmp_path):
    out = tmp_path / "int.rrd"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # as from a terminal: SIGINT at its default disposition (a shell without job control starts
    # background jobs with SIGINT ignored, and Python then installs no KeyboardInterrupt handler)
    proc = subprocess.Popen([sys.executable, "-m", "snake_mj.run", "--duration", "500", "--save",
                             str(out), "--quiet"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # the run writes a partial file beside --save and renames it when it ends
    _wait_for_samples(lambda: tmp_path.glob("int.partial-*.rrd"), 5.0, proc)
    assert not out.exists()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert rrd.verify(out)
    t, _ = rrd.read_series(out, "signals/cm")
    assert 0 < t[-1] < 500


@pytest.mark.slow
def test_default_slope_run_converges(tmp_path):
    """The README: over the last quarter of the 200 s default run the CM stays within 5 mm of the path
    and the mean |theta~| is 0.014 rad, as read from the recording (measured 4.89 mm and 0.01392 rad)."""
    out = tmp_path / "slope.rrd"
    assert main(["--path", "slope", "--save", str(out), "--quiet"]) == 0
    t, e = rrd.read_series(out, "signals/cross_track")
    _, he = rrd.read_series(out, "signals/heading_error")
    assert t[-1] == pytest.approx(200.0)
    last = t >= 0.75 * t[-1]
    assert np.abs(e[last]).max() < 5e-3
    assert round(float(np.abs(he[last]).mean()), 3) == 0.014
    # and the cross-track error is the signed distance of the recorded CM from the path itself
    _, cm = rrd.read_series(out, "signals/cm")
    from snake_mj.paths import Slope

    path = Slope()
    dist = np.array([path.cross_track(p)[1] for p in cm[last][::50]])
    assert np.abs(dist - e[last][::50, 0]).max() < 1e-12          # measured: 0


def test_diverging_run_stops_with_a_message_and_keeps_the_recording(tmp_path):
    cfg = tmp_path / "div.toml"
    cfg.write_text("k_p = 1e7\nk_d = 1e4\nduration = 5.0\n")   # far too stiff for a 1 ms period
    out = tmp_path / "div.rrd"
    r = _cli("--config", str(cfg), "--save", str(out), "--summary-json", str(tmp_path / "s.json"),
             cwd=tmp_path)
    assert r.returncode == 3
    assert "diverged" in r.stderr and "Traceback" not in r.stderr
    assert rrd.verify(out)
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["status"] == "diverged" and 0 < s["simulated_time"] < 5.0


# --- recordings are never lost ----------------------------------------------------------------------

@pytest.mark.parametrize("how", ["same", "relative", "symlink", "config"])
def test_output_paths_that_collide_are_refused_before_anything_runs(tmp_path, capsys, monkeypatch, how):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "run.toml"
    cfg.write_text("duration = 0.5\n")
    save = tmp_path / "run.rrd"
    if how == "same":
        args = ["--save", str(save), "--summary-json", str(save)]
    elif how == "relative":
        args = ["--save", "run.rrd", "--summary-json", str(save)]
    elif how == "symlink":
        (tmp_path / "link.json").symlink_to(save)
        args = ["--save", str(save), "--summary-json", str(tmp_path / "link.json")]
    else:
        args = ["--save", str(cfg), "--config", str(cfg)]
    with pytest.raises(SystemExit) as exc:
        main(args + ["--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert ("--summary-json" in err and "--save" in err) or ("--save" in err and "--config" in err), err
    assert not save.exists() and not list(tmp_path.glob("*.partial-*"))
    assert cfg.read_text() == "duration = 0.5\n"


def _wait_for_samples(glob, seconds: float, proc):
    """Until the partial recording holds ``seconds`` of simulated time, while ``proc`` runs (an
    AssertionError otherwise; tests/waiting.py)."""
    wait_until(lambda: _simulated_so_far(glob()) >= seconds, f"{seconds} s simulated", proc=proc, poll_s=0.2)


@pytest.mark.processes
def test_a_second_run_on_the_same_recording_is_refused_and_the_first_keeps_it(tmp_path, capsys):
    out = tmp_path / "shared.rrd"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    first = subprocess.Popen([sys.executable, "-m", "snake_mj.run", "--duration", "500", "--save", str(out),
                              "--quiet"], cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        _wait_for_samples(lambda: tmp_path.glob("shared.partial-*.rrd"), 0.5, first)
        with pytest.raises(SystemExit) as exc:
            main(["--path", "circle", "--duration", "1", "--save", str(out), "--quiet"])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "another run" in err and f"pid {first.pid}" in err
    finally:
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=WAIT_S)
    assert first.returncode == 130, err
    assert rrd.verify(out)
    assert "| `path` | slope |" in _text(out, "run/parameters")        # the first run's, alone
    assert rrd.read_trajectory(out).status == "interrupted"


@pytest.mark.slow
@pytest.mark.processes
def test_a_killed_run_keeps_the_previous_recording_and_can_be_recovered(tmp_path):
    out = tmp_path / "run.rrd"
    assert main(["--duration", "1", "--save", str(out), "--quiet"]) == 0
    before = out.read_bytes()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "snake_mj.run", "--duration", "500", "--save", str(out),
                             "--quiet"], cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    _wait_for_samples(lambda: tmp_path.glob("run.partial-*.rrd"), 20.0, proc)
    proc.kill()
    proc.communicate(timeout=WAIT_S)
    assert out.read_bytes() == before and rrd.verify(out)               # the old recording is intact
    r = subprocess.run([sys.executable, "-m", "snake_mj.rrd", "recover", str(out)], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "recovered" in r.stdout, r.stderr
    assert rrd.verify(out)
    t, _ = rrd.read_series(out, "signals/cm")
    assert t[-1] >= 20.0
    # a new run to the same path warns about nothing: the partial file is gone
    assert not list(tmp_path.glob("run.partial-*"))


def test_warnings_a_user_is_shown_are_in_the_recording(tmp_path, capsys):
    cfg = tmp_path / "w.toml"
    cfg.write_text('heading_law = "zero"\npd_k_p = 0.8\nduration = 0.5\n')
    out = tmp_path / "w.rrd"
    assert main(["--config", str(cfg), "--save", str(out), "--quiet"]) == 0
    shown = [line for line in capsys.readouterr().err.splitlines() if "warning:" in line]
    assert len(shown) == 1 and "pd_k_p" in shown[0] and "ignored" in shown[0]   # one line on stderr
    t, texts, levels = _log(out)
    warned = [(tt, text) for tt, text, level in zip(t, texts, levels) if level == "WARN"]
    assert len(warned) == 1 and warned[0][0] == 0.0
    assert "pd_k_p" in warned[0][1] and "ignored" in warned[0][1]
