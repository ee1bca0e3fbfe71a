"""A researcher's working day on the command line (issue 20): nothing silently replaced, flags as one
types them, a headless machine told what to do, every recording explaining itself."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from snake_mj import rrd
from snake_mj.run import default_save_path, main
from snake_mj.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
SHORT = ["--duration", "0.2", "--quiet", "--record-rate", "100"]


def _cli(*args, cwd, env=None, timeout=300):
    """The command in a new process (for what must not stay in this one: a plugin's registered parts)."""
    env = dict(os.environ if env is None else env, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "snake_mj.run", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def run_in(monkeypatch, capsys):
    """``run_in(cwd, *args) -> (exit status, stderr)``: the command in this process, from ``cwd``."""
    def run(cwd, *args):
        monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code
        return code, capsys.readouterr().err
    return run


# -- the default --save names the scenario ---------------------------------------------------------------
def test_the_default_recording_name_names_the_scenario():
    assert default_save_path(Scenario()) == Path("runs/slope.rrd")            # the README's run
    assert default_save_path(Scenario(path="circle")) == Path("runs/circle.rrd")
    laws = default_save_path(Scenario(heading="cascaded", guidance="ilos"))
    assert laws == Path("runs/slope-ilos-cascaded.rrd")
    paper = default_save_path(Scenario(heading="paper"))
    assert paper == Path("runs/slope-paper.rrd")
    # any other value differs: a digest of the values, different for different values
    short, other = default_save_path(Scenario(duration=10.0)), default_save_path(Scenario(duration=20.0))
    assert short.name.startswith("slope-") and len(short.stem) == len("slope-") + 8
    assert short != other != Path("runs/slope.rrd")
    radius = default_save_path(Scenario(path="circle", **{"path.radius": 3.0}))
    assert radius.name.startswith("circle-") and radius != Path("runs/circle.rrd")
    # the same scenario, however written, has the same name
    assert default_save_path(Scenario(duration=10.0)) == default_save_path(Scenario().replace(duration=10.0))


def test_comparing_laws_never_replaces_another_laws_recording(tmp_path, run_in):
    # the default folder runs/ is relative to the working directory: tmp_path here
    assert run_in(tmp_path, "--path", "slope", *SHORT)[0] == 0
    assert run_in(tmp_path, "--path", "slope", "--heading-law", "cascaded", "--guidance", "ilos", *SHORT)[0] == 0
    assert run_in(tmp_path, "--path", "slope", "--heading-law", "paper", *SHORT)[0] == 3
    files = sorted((tmp_path / "runs").glob("*.rrd"))
    assert len(files) == 3, files
    for f in files:
        assert rrd.verify(f)
    # the same scenario again replaces its own recording, and says so
    code, err = run_in(tmp_path, "--path", "slope", *SHORT)
    assert code == 0 and "an earlier recording of the same scenario" in err
    assert len(list((tmp_path / "runs").glob("*.rrd"))) == 3


def test_a_file_of_another_scenario_at_the_default_name_is_kept(tmp_path, run_in):
    target = tmp_path / default_save_path(Scenario(duration=0.2))
    target.parent.mkdir()
    target.write_bytes(b"an older recording, written by something else")
    code, err = run_in(tmp_path, "--path", "slope", *SHORT)
    assert code == 0, err
    assert target.read_bytes() == b"an older recording, written by something else"
    moved = target.with_name(f"{target.stem}-2.rrd")
    assert rrd.verify(moved)
    assert f"{target.relative_to(tmp_path)} holds a recording of another scenario and is kept" in err
    assert str(moved.relative_to(tmp_path)) in err


def test_save_path_replaces_on_purpose_and_says_so(tmp_path, run_in):
    out = tmp_path / "mine.rrd"
    out.write_bytes(b"old")
    code, err = run_in(tmp_path, "--save", str(out), *SHORT)
    assert code == 0 and rrd.verify(out)
    assert f"--save {out}: replacing the existing file (as asked)" in err


# -- headless viewing -----------------------------------------------------------------------------------
def test_spawn_without_a_display_fails_at_once_with_the_web_viewer_hint(tmp_path, run_in, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, err = run_in(tmp_path, "--spawn", *SHORT)
    assert code == 2
    assert "no display" in err and "rerun --web-viewer runs/" in err
    assert not (tmp_path / "runs").exists()          # nothing was simulated, nothing written


# -- flags as one types them ----------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["1,2", "(1, 2)", "[1, 2]", " (1,2) "])
def test_a_point_flag_takes_the_usual_spellings(tmp_path, text):
    summary = tmp_path / "s.json"
    code = main(["--path", "circle", "--path.center", text, *SHORT, "--no-save", "--summary-json", str(summary)])
    assert code == 0
    assert json.loads(summary.read_text())["scenario"]["path"]["center"] == [1.0, 2.0]


def test_a_mistyped_flag_is_one_line_with_did_you_mean(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--duraton", "1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean --duration?" in err and "usage:" not in err
    with pytest.raises(SystemExit):
        main(["--heading.kp", "1", "--pathh", "circle"])
    err = capsys.readouterr().err
    assert "--heading.k_p (for --heading.kp)" in err and "--path (for --pathh)" in err


def test_a_plugin_is_a_file_path_from_any_directory(tmp_path):
    plugin = ROOT / "examples" / "plugin_heading.py"
    summary = tmp_path / "s.json"
    r = _cli("--plugin", os.path.relpath(plugin, tmp_path), "--heading-law", "proportional", "--heading.k", "0.8",
             *SHORT, "--no-save", "--summary-json", str(summary), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(summary.read_text())["scenario"]["heading"] == {"law": "proportional", "k": 0.8,
                                                                        "phi0_max": 0.7}
    missing = _cli("--plugin", "nowhere/plugin.py", *SHORT, cwd=tmp_path)
    assert missing.returncode == 2 and "plugin = 'nowhere/plugin.py'" in missing.stderr


# -- the example scenarios ----------------------------------------------------------------------------
SCENARIOS = sorted((ROOT / "examples" / "scenarios").glob("*.toml"))


def test_there_are_example_scenarios():
    assert len(SCENARIOS) >= 3


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_each_example_scenario_runs_from_another_directory(tmp_path, path, run_in):
    summary = tmp_path / "s.json"
    args = ("--config", str(path), "--duration", "0.3", "--no-save", "--quiet", "--summary-json", str(summary))
    written = Scenario.read_toml(path)
    if written.get("plugins"):                   # its parts are registered in a process of its own
        r = _cli(*args, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    else:
        code, err = run_in(tmp_path, *args)
        assert code == 0, err
    s = json.loads(summary.read_text())
    assert s["status"] == "completed"
    for kind in ("path", "guidance", "heading"):
        if kind in written:
            key = "name" if kind == "path" else "law"
            assert s["scenario"][kind][key] == written[kind].get("name", written[kind].get("law"))


# -- every recording explains itself ------------------------------------------------------------------
def test_a_benchmark_recording_explains_itself(tmp_path):
    from snake_mj.benchmark import runner

    scenario = Scenario(heading="cascaded", guidance="ilos", duration=0.3)
    task = runner.task("slope-cascaded-ilos-nominal", "cascaded+ilos", "slope", "nominal", scenario, tmp_path,
                       rrd=True)
    result = runner.run_one(task)
    path = tmp_path / result["record"]["recording"]
    assert rrd.verify(path)
    parameters = rrd.read_static(path, "run/parameters", "TextDocument:text")
    text = parameters[0] if isinstance(parameters, list) else parameters
    assert "cascaded" in text and "ilos" in text and "duration" in text
    status = rrd.read_static(path, "run/status", "TextDocument:text")
    status = status[0] if isinstance(status, list) else status
    assert "not reported" not in status and "completed" in status
    _, log = rrd.read_component(path, "run/log", "TextLog:text")
    lines = [str(x) for x in log]
    assert any("run started" in x for x in lines) and any("benchmark run slope-cascaded-ilos-nominal" in x
                                                          for x in lines)


def test_recover_removes_the_killed_runs_stale_lock(tmp_path):
    from snake_mj.recording.sinks import lock_path

    done = tmp_path / "done.rrd"
    assert main(["--duration", "0.2", "--save", str(done), "--quiet"]) == 0
    target = tmp_path / "run.rrd"
    partial = tmp_path / "run.partial-4242.rrd"       # what a killed run leaves: its partial file, its lock
    partial.write_bytes(done.read_bytes())
    lock_path(target).write_text("4242\n")
    assert rrd.recover(target) == target and rrd.verify(target)
    assert not lock_path(target).exists() and not partial.exists()


def test_recover_leaves_the_lock_a_live_run_holds(tmp_path):
    import fcntl

    from snake_mj.recording.sinks import lock_path

    done = tmp_path / "done.rrd"
    assert main(["--duration", "0.2", "--save", str(done), "--quiet"]) == 0
    target = tmp_path / "run.rrd"
    (tmp_path / "run.partial-4242.rrd").write_bytes(done.read_bytes())
    with open(lock_path(target), "w") as held:
        held.write("4242\n")
        held.flush()
        fcntl.flock(held, fcntl.LOCK_EX)          # this process plays the live run, pid 4242 its partial
        with pytest.raises(FileNotFoundError, match="still writing"):
            rrd.recover(target)
        assert lock_path(target).exists()


# -- the other commands' terminal output --------------------------------------------------------------
def test_the_quick_benchmark_says_why_a_target_is_not_evaluated(monkeypatch, tmp_path, capsys):
    from snake_mj.benchmark import __main__ as bench
    from snake_mj.benchmark.targets import evaluate_targets

    targets = evaluate_targets([], 10.0)
    monkeypatch.setattr(bench, "run_benchmark", lambda *a, **k: {"targets": targets, "runs": 0,
                                                                  "wall_time": 0.0, "workers": 1})
    assert bench.main(["--out", str(tmp_path), "--quick"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("target ")]
    assert len(lines) == len(targets) == 4
    for line in lines:
        assert "not run: not run" not in line
        assert line.endswith("not evaluated: its runs are not in this benchmark (--quick leaves them out)")


def test_the_quick_reproduction_puts_a_caveat_over_its_verdicts():
    from snake_mj.reproduce.cli import QUICK_CAVEAT, verdict_lines

    res = {"quick": True, "verdicts": {"objectives": "does not hold", "theorem_ii": "holds"}}
    lines = verdict_lines(res).splitlines()
    assert lines[0] == QUICK_CAVEAT and "short runs" in lines[0]
    assert lines[1].split() == ["objectives", "does", "not", "hold", "(quick)"]
    assert verdict_lines({"quick": False, "verdicts": {"objectives": "holds"}}).split() == ["objectives", "holds"]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_documented_headless_viewer_serves_a_recording(tmp_path):
    """`rerun --web-viewer FILE` (the hint --spawn gives without a display) serves the web viewer over
    HTTP, headless. That the viewer then draws the recording is tests/test_viewer.py's job."""
    import time
    import urllib.request

    from snake_mj.rrd import rerun_executable

    out = tmp_path / "run.rrd"
    assert main(["--duration", "0.5", "--save", str(out), "--quiet"]) == 0
    web, grpc = _free_port(), _free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen([rerun_executable(), "--web-viewer", str(out), "--web-viewer-port", str(web),
                             "--port", str(grpc), "--bind", "127.0.0.1"], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, page = time.monotonic() + 120.0, None
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=5) as r:
                    page = r.read().decode("utf-8", "replace")
                break
            except OSError:
                time.sleep(0.2)      # polling the port: the server's start has no event to wait on
        assert page is not None, f"no web viewer on port {web}: exit {proc.poll()}"
        assert "rerun" in page.lower()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)
