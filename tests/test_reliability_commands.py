"""Issue 19: every command keeps the run's promises (``snake_mj.command``, docs/reliability.md).

Late faults of a part and values the C form cannot take (``run``); the shared contract's pieces
(children, outputs, corrupt files); the benchmark, the sweep, the reproduction and ``rrd`` under bad
input, signals and SIGKILL. Processes are waited on by their files and their exit, never by fixed sleeps,
and always reaped."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from snake_mj import command, native, rrd

ROOT = Path(__file__).resolve().parent.parent
needs_library = pytest.mark.skipif(not native.available(), reason="native library unavailable")

BAD_LAW = textwrap.dedent('''
    import os
    from dataclasses import dataclass
    from snake_mj.controllers.heading import SaturatedHeadingPD
    from snake_mj.controllers.parts import register

    @register
    @dataclass(frozen=True)
    class Bad(SaturatedHeadingPD):
        """Raises (BADLAW_MODE: exit, kbi, error) from t >= BADLAW_AT on."""
        name = "bad"
        c_kernel = None

        def __call__(self, ctx, mem=None):
            if ctx.t >= float(os.environ["BADLAW_AT"]):
                mode = os.environ["BADLAW_MODE"]
                if mode == "exit":
                    raise SystemExit(7)
                if mode == "kbi":
                    raise KeyboardInterrupt()
                raise RuntimeError("boom")
            return super().__call__(ctx, mem)
''')


def _env(tmp_path, **extra):
    return dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{tmp_path}", **extra)


def _cli(module, args, cwd, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env or _env(cwd), text=True,
                          capture_output=True, timeout=timeout)


def _one_line_error(err: str, prog: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith(f"{prog}: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# -- point 4: a part's SystemExit, KeyboardInterrupt or exception, at any time ----------------------------
LATE_FAULTS = [("exit", ["--friction", "stage"], 1), ("error", [], 1)]
MORE_LATE_FAULTS = [("exit", [], 1), ("exit", ["--controller-backend", "python"], 1),
                    ("error", ["--friction", "stage"], 1), ("kbi", [], 130)]


def _late_fault(tmp_path, mode, extra, code):
    (tmp_path / "badlaw.py").write_text(BAD_LAW)
    out, summary = tmp_path / "r.rrd", tmp_path / "s.json"
    p = _cli("snake_mj.run", ["--plugin", "badlaw", "--heading-law", "bad", "--duration", "2", "--save", str(out),
                              "--summary-json", str(summary), "--quiet", *extra], tmp_path,
             env=_env(tmp_path, BADLAW_MODE=mode, BADLAW_AT="1.2"))
    assert p.returncode == code, p.stderr
    assert "Traceback" not in p.stderr
    s = json.loads(summary.read_text())
    # a fault stops at the instant the loop reached; an interrupt (as for a signal) at the last sample kept
    stop = 1.19 if mode == "kbi" else 1.2
    assert s["simulated_time"] == pytest.approx(stop)              # where it stopped, not 0
    assert s["status"] == ("interrupted" if mode == "kbi" else "failed")
    assert rrd.verify(out)
    t = rrd.read_signals(out)["t"]
    assert 1.1 < t[-1] <= stop + 1e-9                              # the recording holds the run up to it
    status = rrd.read_static(out, "run/status", "TextDocument:text")[0]
    assert "not reported" not in status and ("failed" in status or "interrupted" in status)
    assert f"{stop:.4f}" in status
    assert not list(tmp_path.glob("r.partial-*")) and not (tmp_path / "r.rrd.lock").exists()


@pytest.mark.parametrize("mode,extra,code", LATE_FAULTS)
def test_a_part_that_raises_late_leaves_a_finished_recording_and_a_summary(tmp_path, mode, extra, code):
    _late_fault(tmp_path, mode, extra, code)


@pytest.mark.slow
@pytest.mark.parametrize("mode,extra,code", MORE_LATE_FAULTS)
def test_a_part_that_raises_late_more_cases(tmp_path, mode, extra, code):
    _late_fault(tmp_path, mode, extra, code)


def test_a_run_that_fails_before_its_first_sample_keeps_an_earlier_recording(tmp_path):
    (tmp_path / "badlaw.py").write_text(BAD_LAW)
    out = tmp_path / "r.rrd"
    out.write_bytes(b"an earlier recording")
    p = _cli("snake_mj.run", ["--plugin", "badlaw", "--heading-law", "bad", "--duration", "1", "--save", str(out),
                              "--quiet", "--controller-backend", "python"], tmp_path,
             env=_env(tmp_path, BADLAW_MODE="error", BADLAW_AT="0"))
    assert p.returncode == 1
    assert "left as it was" in _one_line_error(p.stderr, "python -m snake_mj.run")
    assert out.read_bytes() == b"an earlier recording"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["badlaw.py", "r.rrd"]


# -- point 3: values the C form cannot take, refused when the scenario is checked --------------------------
@pytest.mark.parametrize("args,key", [
    pytest.param(["--heading-law", "cascaded", "--heading.zeta_f", "1e308"], "heading.zeta_f",
                 marks=needs_library),
    (["--friction", "actuators", "--mu-n", "0.3"], "friction"),
])
def test_values_the_run_cannot_take_are_refused_before_the_outputs(tmp_path, capsys, args, key):
    from snake_mj.run import main

    out = tmp_path / "r.rrd"
    out.write_bytes(b"an earlier recording")
    with pytest.raises(SystemExit) as exc:
        main([*args, "--duration", "1", "--save", str(out), "--quiet"])
    assert exc.value.code == 2
    line = _one_line_error(capsys.readouterr().err, "python -m snake_mj.run")
    assert f"error: {key} = " in line
    assert out.read_bytes() == b"an earlier recording"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["r.rrd"]


def test_the_scenario_refuses_actuators_with_coulomb_friction():
    from snake_mj.params import ParameterError
    from snake_mj.scenario import Scenario

    with pytest.raises(ParameterError, match="friction = 'actuators'.*mu_n from key mu_n"):
        Scenario.from_dict({"friction": "actuators", "mu_n": 0.2})
    Scenario.from_dict({"friction": "actuators"})      # viscous only: accepted


# -- the shared pieces (snake_mj.command) --------------------------------------------------------------------
def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().decode("ascii", "replace").rsplit(")", 1)[1].split()[0] == "Z"
    except (FileNotFoundError, ProcessLookupError):
        return True


def _wait_gone(pids, timeout=60.0) -> list[int]:
    """The pids still alive after waiting (bounded) for all of them to end."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not all(_gone(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if not _gone(p)]


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_end_children_ends_what_the_command_started_and_only_that(tmp_path):
    before = command.children()
    keep = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        before_cmd = command.children()
        assert keep.pid in before_cmd
        polite = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
        stubborn = subprocess.Popen([sys.executable, "-c", "import signal, sys; signal.signal(signal.SIGTERM, "
                                     "signal.SIG_IGN); print(1, flush=True); sys.stdin.read()"],
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        assert stubborn.stdout.readline().strip() == b"1"     # its SIGTERM handler is in place
        ended = command.end_children(keep=before_cmd, grace=0.5)
        assert set(ended) == {polite.pid, stubborn.pid}
        assert _wait_gone([polite.pid, stubborn.pid], timeout=5) == []   # already ended (and reaped)
        polite.wait(timeout=30), stubborn.wait(timeout=30)
        assert keep.poll() is None                            # started before: not the command's
    finally:
        keep.kill()
        keep.wait(timeout=30)
    assert command.children() - before == set()


def test_check_distinct_refuses_an_output_on_another_or_on_an_input(tmp_path):
    from snake_mj.params import ParameterError

    (tmp_path / "spec.toml").write_text("")
    with pytest.raises(ParameterError, match="--doc .*the one of --save"):
        command.check_distinct({"--save": tmp_path / "a", "--doc": tmp_path / "a"})
    with pytest.raises(ParameterError, match="the SPEC file"):
        command.check_distinct({"--out": tmp_path / "spec.toml"}, {"SPEC": tmp_path / "spec.toml"})
    mine = lambda rel: rel.name == "benchmark.json"                     # noqa: E731
    with pytest.raises(ParameterError, match="--out .* holds its benchmark.json"):
        command.check_distinct({"--doc": tmp_path / "out" / "benchmark.json"}, within={"--out": (tmp_path / "out", mine)})
    command.check_distinct({"--doc": tmp_path / "out" / "report.md"}, within={"--out": (tmp_path / "out", mine)})


def test_set_aside_moves_the_file_and_names_it(tmp_path, capsys):
    bad = tmp_path / "part-1.parquet"
    bad.write_bytes(b"PAR1 truncated")
    moved = command.set_aside(bad, tmp_path / "corrupt", "truncated", prog="p")
    assert not bad.exists() and moved.read_bytes() == b"PAR1 truncated" and moved.parent == tmp_path / "corrupt"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err and str(moved) in err


def test_limits_of_plans_and_inputs():
    from snake_mj import limits
    from snake_mj.params import ParameterError
    from snake_mj.scenario import Scenario

    cores = os.cpu_count() or 1
    assert limits.check_workers(limits.WORKERS_PER_CORE_MAX * cores) == limits.WORKERS_PER_CORE_MAX * cores
    with pytest.raises(ParameterError, match="--workers = .* per core"):
        limits.check_workers(limits.WORKERS_PER_CORE_MAX * cores + 1)
    with pytest.raises(ParameterError, match="--workers"):
        limits.check_workers(0)
    assert limits.check_plan(limits.SWEEP_RUNS_MAX) == limits.SWEEP_RUNS_MAX
    with pytest.raises(ParameterError, match="SWEEP_RUNS_MAX"):
        limits.check_plan(limits.SWEEP_RUNS_MAX + 1)
    many = [[float(i), 0.0] for i in range(limits.WAYPOINTS_MAX + 1)]
    with pytest.raises(ParameterError, match=f"path.points .* at most {limits.WAYPOINTS_MAX} waypoints"):
        Scenario.from_dict({"path": {"name": "waypoints", "points": many}})
    assert limits.OBSTACLES_MAX >= 1


# -- the benchmark: bad input, before anything is written ---------------------------------------------------
@pytest.mark.parametrize("case,flag", [("out_file", "--out"), ("out_under_file", "--out"),
                                       ("doc_dir", "--doc"), ("doc_is_the_record", "--doc"),
                                       ("doc_under_file", "--doc"), ("workers", "--workers")])
def test_the_benchmark_refuses_bad_input_in_one_line(tmp_path, capsys, case, flag):
    pytest.importorskip("matplotlib")
    from snake_mj.benchmark.__main__ import main

    (tmp_path / "file").write_text("x")
    out = tmp_path / "out"
    args = {"out_file": ["--out", str(tmp_path / "file")],
            "out_under_file": ["--out", str(tmp_path / "file" / "out")],
            "doc_dir": ["--out", str(out), "--doc", str(tmp_path)],
            "doc_is_the_record": ["--out", str(out), "--doc", str(out / "benchmark.json")],
            "doc_under_file": ["--out", str(out), "--doc", str(tmp_path / "file" / "b.md")],
            "workers": ["--out", str(out), "--workers", "100000"]}[case]
    with pytest.raises(SystemExit) as exc:
        main([*args, "--quick", "--quiet"])
    assert exc.value.code == 2
    assert f"error: {flag} = " in _one_line_error(capsys.readouterr().err, "python -m snake_mj.benchmark")
    assert sorted(f.name for f in tmp_path.iterdir()) == ["file"] and (tmp_path / "file").read_text() == "x"


def test_the_reproduction_refuses_a_doc_that_is_its_own_output(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from snake_mj.reproduce.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path / "out"), "--doc", str(tmp_path / "out" / "results.json"), "--quick"])
    assert exc.value.code == 2
    assert "error: --doc = " in _one_line_error(capsys.readouterr().err, "python -m snake_mj.reproduce")
    assert not any(tmp_path.iterdir())


def test_rrd_refuses_missing_files_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        rrd.main(["verify", str(tmp_path / "none.rrd")])
    assert exc.value.code == 2
    assert "FILE = " in _one_line_error(capsys.readouterr().err, "python -m snake_mj.rrd")
    assert rrd.main(["recover", str(tmp_path / "none.rrd")]) == 1
    assert "no partial recording" in _one_line_error(capsys.readouterr().err, "python -m snake_mj.rrd")


# -- the sweep: bounded plans, schedulers, corrupt outputs --------------------------------------------------
@pytest.mark.parametrize("text,key", [
    ("[random]\nsamples = 1000000000\ndelta = { uniform = [0.2, 0.8] }\n", "random.samples"),
    ("[grid]\n" + "".join(f"'heading.k_p{i}' = [{', '.join(str(1.0 + j) for j in range(32))}]\n" for i in range(4)),
     "grid.heading.k_p0"),
])
def test_a_plan_beyond_the_limit_is_refused_before_it_is_built(tmp_path, capsys, text, key):
    from snake_mj.sweep.__main__ import main

    spec = tmp_path / "spec.toml"
    spec.write_text("[base]\nduration = 1.0\n" + text)
    started = time.monotonic()
    with pytest.raises(SystemExit) as exc:
        main([str(spec), "--out", str(tmp_path / "out"), "--dry-run"])
    assert exc.value.code == 2
    line = _one_line_error(capsys.readouterr().err, "python -m snake_mj.sweep")
    assert f"error: {key} = " in line and "SWEEP_RUNS_MAX" in line
    assert time.monotonic() - started < 60      # generous: counted, not built (a built 1e9 plan: 23 GiB)
    assert not (tmp_path / "out").exists()


def test_bad_workers_and_schedulers_are_refused_before_out_is_touched(tmp_path, capsys):
    pytest.importorskip("distributed")
    from snake_mj.sweep.__main__ import main

    spec = tmp_path / "spec.toml"
    spec.write_text("[base]\nduration = 0.5\n")
    out = tmp_path / "out"
    for args, flag in ((["--workers", "100000"], "--workers"), (["--scheduler", "notanaddress"], "--scheduler"),
                       (["--scheduler", "tcp://host-without-port"], "--scheduler")):
        with pytest.raises(SystemExit) as exc:
            main([str(spec), "--out", str(out), *args])
        assert exc.value.code == 2
        assert f"error: {flag} = " in _one_line_error(capsys.readouterr().err, "python -m snake_mj.sweep")
        assert not out.exists()


def test_a_scheduler_that_is_not_dask_is_refused_within_the_timeout():
    """An HTTP server at the address: it accepts the connection and never speaks Dask's protocol."""
    pytest.importorskip("distributed")
    import http.server
    import threading

    from snake_mj.params import ParameterError
    from snake_mj.sweep.engines import probe_scheduler

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        started = time.monotonic()
        with pytest.raises(ParameterError, match="--scheduler .*answers within 1 s"):
            probe_scheduler(f"tcp://127.0.0.1:{server.server_address[1]}", timeout=1.0)
        assert time.monotonic() - started < 30       # bounded by the timeout (generously, under load)
    finally:
        server.shutdown()
        server.server_close()


def test_a_corrupt_results_file_is_set_aside_and_its_runs_redone(tmp_path):
    from snake_mj.sweep import parse_spec
    from snake_mj.sweep.store import OutputDir

    spec = parse_spec("[base]\nduration = 0.5\n[grid]\nalpha = [0.3, 0.4]\n")
    rows = [{"run_index": r.index, "run_id": r.run_id, "alpha": r.values[0], "status": "completed"}
            for r in spec.runs]
    out = tmp_path / "out"
    with OutputDir(out, spec) as store:
        store.write("a", rows[:1], [])
        store.write("b", rows[1:], [])
    part = out / "runs" / "part-b.parquet"
    part.write_bytes(part.read_bytes()[:40])                 # truncated, as by a full disk
    told = []
    with OutputDir(out, spec, warn=told.append) as store:
        assert store.done() == {spec.runs[0].run_id}        # the truncated file's run is to be run again
    assert not part.exists() and len(told) == 1 and str(part) in told[0] and "corrupt" in told[0]
    assert [p.name.split(".corrupt-")[0] for p in (out / "corrupt").iterdir()] == ["part-b.parquet"]


# -- signals and SIGKILL of whole commands (process-heavy: slow) --------------------------------------------
def _tree(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        for child in command.children(todo.pop()):
            found.add(child)
            todo.append(child)
    return found


@contextlib.contextmanager
def _started(cmd, cwd):
    """A command in its own process group, killed with its group and reaped however the test ends."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=_env(cwd), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            proc.communicate(timeout=60)


def _wait_for(predicate, proc, timeout=240.0, what="output"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, f"ended before {what}: {proc.returncode}"
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        time.sleep(0.05)


def _workers(proc, n, timeout=240.0) -> set[int]:
    _wait_for(lambda: len(_tree(proc.pid)) >= n, proc, timeout, f"{n} child processes")
    return _tree(proc.pid)


def _signal_midway(cmd, cwd, ready, sig, children=3):
    """Start ``cmd``, wait for its ``children`` (two workers and the resource tracker) and for ``ready()``,
    send ``sig``; its exit status, stderr and the child processes it had."""
    with _started(cmd, cwd) as proc:
        kids = _workers(proc, children)
        _wait_for(ready, proc, what="its first output")
        os.kill(proc.pid, sig)
        _, stderr = proc.communicate(timeout=120)
    return proc.returncode, stderr, kids


@pytest.mark.slow
@needs_library
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_the_benchmark_stopped_or_killed_leaves_no_process(tmp_path, sig):
    pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    code, stderr, kids = _signal_midway([sys.executable, "-m", "snake_mj.benchmark", "--out", str(out), "--quick",
                                         "--workers", "2"], tmp_path, lambda: any((out / "runs").glob("*.rrd")), sig)
    assert code == (-sig if sig == signal.SIGKILL else 128 + sig), stderr
    assert _wait_gone(kids) == [], "children left alive"
    if sig != signal.SIGKILL:
        assert "Traceback" not in stderr and f"interrupted by {sig.name}" in stderr
        assert not (out / "benchmark.json").exists()
        finished = sorted((out / "runs").glob("*.rrd"))
        assert finished and all(rrd.verify(f) for f in finished)
        assert not list((out / "runs").glob("*.partial-*"))


SMALL_SWEEP = "[sweep]\nchunk_size = 1\n[base]\nduration = 4.0\npath = 'straight'\n[grid]\nalpha = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8]\n"


@pytest.mark.slow
@pytest.mark.parametrize("engine,sig", [("local", signal.SIGTERM), ("local", signal.SIGKILL),
                                        ("dask", signal.SIGTERM), ("dask", signal.SIGINT)])
def test_the_sweep_stopped_or_killed_leaves_no_process_and_resumes(tmp_path, engine, sig):
    if engine == "dask":
        pytest.importorskip("distributed")
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SWEEP)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "snake_mj.sweep", str(spec), "--out", str(out), "--engine", engine,
           "--workers", "2", "--quiet"]
    code, stderr, kids = _signal_midway(cmd, tmp_path, lambda: any((out / "runs").glob("part-*.parquet")), sig)
    assert code == (-sig if sig == signal.SIGKILL else 128 + sig), stderr
    assert _wait_gone(kids) == [], "children left alive"
    if sig != signal.SIGKILL:
        assert "the same command resumes" in stderr and "Traceback" not in stderr
    again = _cli("snake_mj.sweep", cmd[3:], tmp_path)
    assert again.returncode == 0, again.stderr
    from snake_mj.sweep import read_runs

    assert read_runs(out).num_rows == 6


@pytest.mark.slow
def test_the_reproduction_stopped_finishes_its_recording(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    with _started([sys.executable, "-m", "snake_mj.reproduce", "--out", str(out), "--quick"], tmp_path) as proc:
        _wait_for(lambda: any(out.glob("*.partial-*.rrd")), proc, what="a recording")
        os.kill(proc.pid, signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    assert "interrupted by SIGTERM" in stderr and "Traceback" not in stderr
    assert not (out / "results.json").exists()
    recordings = sorted(out.glob("*.rrd"))
    assert recordings and all(rrd.verify(f) for f in recordings) and not list(out.glob("*.partial-*"))
