"""python -m snake_mj.sweep: one row per run in OUT/runs, the CLI summary's numbers, nothing lost or twice.

The engine tests use real Dask distributed: an embedded LocalCluster, and a scheduler and workers
started as separate processes (``python -m dask scheduler`` / ``worker`` on 127.0.0.1). Every process a
test starts is started in a session of its own and its whole process group is killed at teardown.
"""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from snake_mj import native
from snake_mj.metrics import METRIC_KEYS
from snake_mj.params import ParameterError
from snake_mj.run import summarize
from snake_mj.scenario import Scenario
from snake_mj.sweep import load_spec, read_runs
from snake_mj.sweep.driver import chunk_id
from snake_mj.sweep.store import SUMMARY_TYPES
from snake_mj.sweep.worker import run_chunk
from tests.waiting import WAIT_S, wait_until

ROOT = Path(__file__).resolve().parent.parent
#: columns that say where and how fast a run ran, not what it computed
VOLATILE = ("worker", "wall_time", "real_time_factor")

SPEC = """
[sweep]
chunk_size = 2
trajectory_every = 0.25
[base]
duration = 1.0
path = "straight"
[grid]
alpha = [0.3, 0.5]
omega = [1.0, 1.6]
heading_law = ["pd", "paper"]   # the paper's law stops at t = 0: a controller_fault row
initial_error_y = [0.5, 1.0]
"""


def _comparable(table):
    return [{k: v for k, v in row.items() if k not in VOLATILE} for row in table.to_pylist()]


def _tasks(spec):
    return [(r.index, r.run_id, r.values) for r in spec.runs]


def _options(spec):
    return {**spec.options(), "trajectory_every": spec.trajectory_every}


def _spec_file(tmp_path, text=SPEC, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


class Processes:
    """Processes a test starts, each the leader of its own process group; all groups killed at the end."""

    def __init__(self):
        self.started = []

    def start(self, args, **kw):
        p = subprocess.Popen(args, cwd=ROOT, start_new_session=True, env=_env(), **kw)
        self.started.append(p)
        return p

    def kill_group(self, p, sig=signal.SIGKILL):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass

    def close(self):
        for p in self.started:
            self.kill_group(p)
            try:
                p.wait(timeout=WAIT_S)
            except subprocess.TimeoutExpired:
                pass


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")  # the source tree, as the tests
    return env


@pytest.fixture
def procs():
    p = Processes()
    yield p
    p.close()


def _sweep_cmd(spec_path, out, *extra):
    return [sys.executable, "-m", "snake_mj.sweep", str(spec_path), "--out", str(out), *extra]


def _run(cmd, timeout=180):
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=timeout)
    return proc


# -- rows: what a worker computes -------------------------------------------------------------------------

def test_the_summary_columns_are_the_cli_summary_s():
    sc = Scenario(duration=0.5)
    keys = set(summarize(sc.simulate(sample_every=10), sc.duration, sc.make_path()))
    assert keys == set(SUMMARY_TYPES) | set(METRIC_KEYS)


def test_a_row_holds_the_numbers_of_the_cli_summary(tmp_path):
    spec = load_spec(_spec_file(tmp_path, "[base]\nduration = 2.0\npath = 'straight'\n[grid]\nalpha = [0.4]\n"))
    (row,), _ = run_chunk(spec.base, spec.axes, _tasks(spec), _options(spec), spec.code)
    config = tmp_path / "scenario.toml"
    config.write_text("duration = 2.0\npath = 'straight'\nalpha = 0.4\n")
    summary = tmp_path / "summary.json"
    proc = _run([sys.executable, "-m", "snake_mj.run", "--config", str(config), "--no-save", "--quiet",
                 "--summary-json", str(summary)])
    assert proc.returncode == 0, proc.stderr
    cli = json.loads(summary.read_text())
    for key in (*METRIC_KEYS, "status", "message", "simulated_time", "duration_requested", "final_cm",
                "controller_backend"):
        assert row[key] == cli[key], key                  # the same code and samples: bit for bit
    assert row["alpha"] == 0.4 and row["status"] == "completed"


# building the cascaded law's C form with zeta_f = 1e308 overflows (inf * 0) before the configuration refuses it
@pytest.mark.filterwarnings("ignore:invalid value encountered in multiply:RuntimeWarning")
def test_a_run_that_faults_or_raises_is_a_row():
    # MuJoCo's actuators model only viscous friction: with Coulomb friction the scenario refuses the run
    # when the spec is planned (issue 19, point 3), before anything runs
    with pytest.raises(ParameterError, match="actuators.*run 1: mu_t=0.1"):
        load_spec_text("[base]\nduration = 0.5\nfriction = 'actuators'\n[grid]\nmu_t = [0.0, 0.1]\n")
    if native.available():   # the C configuration refuses zeta_f = 1e308 only when the run is built
        spec = load_spec_text("[base]\nduration = 0.5\nheading = 'cascaded'\n[grid]\n"
                              "'heading.zeta_f' = [1.0, 1e308]\n")
        rows, _ = run_chunk(spec.base, spec.axes, _tasks(spec), _options(spec), spec.code)
        assert [r["status"] for r in rows] == ["completed", "error"]
        assert rows[1]["message"].startswith("ValueError: ") and rows[1].get("mean_speed") is None
    spec = load_spec_text("[base]\nduration = 0.5\nheading_law = 'paper'\n")
    (row,), _ = run_chunk(spec.base, spec.axes, _tasks(spec), _options(spec), spec.code)
    assert row["status"] == "controller_fault" and json.loads(row["details"])["t"] == 0.0


def test_a_worker_with_other_code_refuses_the_chunk():
    from snake_mj.sweep.worker import CodeMismatch

    spec = load_spec_text("[base]\nduration = 0.5\n")
    with pytest.raises(CodeMismatch):
        run_chunk(spec.base, spec.axes, _tasks(spec), _options(spec), "0.0.0+other")


def load_spec_text(text):
    from snake_mj.sweep import parse_spec

    return parse_spec(text)


# -- the table, over real engines ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The table of SPEC from one uninterrupted sweep on an embedded Dask LocalCluster of 2 workers."""
    pytest.importorskip("distributed")
    tmp = tmp_path_factory.mktemp("reference")
    spec_path = _spec_file(tmp)
    proc = _run(_sweep_cmd(spec_path, tmp / "out", "--workers", "2"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return tmp / "out", proc


def test_embedded_cluster_writes_one_row_per_run(reference):
    out, proc = reference
    spec = load_spec(out / "spec.toml")
    table = read_runs(out)
    assert table.num_rows == len(spec.runs) == 16
    assert table.column_names[:6] == ["run_index", "run_id", "alpha", "omega", "heading_law", "initial_error_y"]
    assert table.column("run_index").to_pylist() == list(range(16))
    assert table.column("run_id").to_pylist() == [r.run_id for r in spec.runs]
    statuses = table.column("status").to_pylist()
    laws = table.column("heading_law").to_pylist()
    assert all(s == ("controller_fault" if law == "paper" else "completed") for s, law in zip(statuses, laws))
    assert {w.split(":")[0] for w in table.column("worker").to_pylist()} == {"tcp"}
    assert len(set(table.column("worker").to_pylist())) == 2                 # both workers took chunks
    assert "16 of 16 runs done" in proc.stdout and "completed 8, controller_fault 8" in proc.stdout
    assert (out / "spec.toml").read_text() == SPEC
    traj = pq.read_table(out / "trajectories")
    done = {r["run_id"] for r in table.to_pylist() if r["status"] == "completed"}
    assert set(traj.column("run_id").to_pylist()) >= done
    one = [t for rid, t in zip(traj.column("run_id").to_pylist(), traj.column("t").to_pylist())
           if rid == next(iter(done))]
    assert one == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0], abs=1e-12)       # every 25th of 100 Hz


def test_rerunning_a_finished_sweep_runs_nothing(reference, tmp_path):
    out, _ = reference
    before = sorted(p.name for p in (out / "runs").iterdir())
    proc = _run(_sweep_cmd(out / "spec.toml", out, "--workers", "2"))
    assert proc.returncode == 0, proc.stderr
    assert "this session: nothing to run (all 16 were done before; no engine started)" in proc.stdout
    assert sorted(p.name for p in (out / "runs").iterdir()) == before


def test_another_spec_into_the_same_out_is_refused(reference, tmp_path):
    out, _ = reference
    other = _spec_file(tmp_path, SPEC.replace("[0.5, 1.0]", "[0.5, 1.5]"))
    proc = _run(_sweep_cmd(other, out))
    assert proc.returncode == 2 and "holds another one" in proc.stderr


def test_the_local_pool_gives_the_same_table(reference, tmp_path):
    out, _ = reference
    proc = _run(_sweep_cmd(out / "spec.toml", tmp_path / "local", "--engine", "local", "--workers", "2"))
    assert proc.returncode == 0, proc.stderr
    assert "local pool of 2 worker processes" in proc.stdout
    assert _comparable(read_runs(tmp_path / "local")) == _comparable(read_runs(out))


# -- nothing lost, nothing twice --------------------------------------------------------------------------

#: about the same work per run with the C controller or without the native library (the Python one is
#: ~10 times slower): what is killed is the sweep, whatever its runs simulate
RUN_SECONDS = 2.0 if native.available() else 0.25
KILL_SPEC = f"""
[sweep]
chunk_size = 2
[base]
duration = {RUN_SECONDS}
path = "straight"
[grid]
alpha = [0.3, 0.4, 0.5, 0.6, 0.7]
omega = [0.8, 1.2, 1.6, 2.0]
initial_error_y = [0.5, 1.0, 1.5]
"""


@pytest.fixture(scope="module")
def kill_reference(tmp_path_factory):
    pytest.importorskip("distributed")
    tmp = tmp_path_factory.mktemp("kill_reference")
    proc = _run(_sweep_cmd(_spec_file(tmp, KILL_SPEC), tmp / "out", "--workers", "2"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return read_runs(tmp / "out")


@pytest.mark.slow
@pytest.mark.processes
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGKILL, -9)])
def test_a_driver_killed_mid_sweep_resumes_to_the_same_table(kill_reference, tmp_path, procs, sig, code):
    spec_path = _spec_file(tmp_path, KILL_SPEC)
    out = tmp_path / "out"
    driver = procs.start(_sweep_cmd(spec_path, out, "--workers", "2"), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    wait_until(lambda: len(list((out / "runs").glob("part-*.parquet"))) >= 3, "three chunks written",
               proc=driver, poll_s=0.01)
    os.kill(driver.pid, sig)
    stdout, stderr = driver.communicate(timeout=WAIT_S)
    assert driver.returncode == code, stderr[-3000:]
    done = len(list((out / "runs").glob("part-*.parquet")))
    assert 0 < done < 30, done                             # stopped mid-sweep (30 chunks in all)
    if sig != signal.SIGKILL:
        assert "the same command resumes" in stderr and "rerun the same command" in stdout
    procs.kill_group(driver)                               # a SIGKILLed driver leaves its workers to exit
    proc = _run(_sweep_cmd(spec_path, out, "--workers", "2"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = read_runs(out)
    assert len(set(table.column("run_id").to_pylist())) == table.num_rows == 60
    assert _comparable(table) == _comparable(kill_reference)
    assert not list((out / "runs").glob(".tmp-*"))


@pytest.mark.slow
@pytest.mark.processes
def test_a_worker_killed_mid_sweep_is_retried_on_another(tmp_path, procs):
    distributed = pytest.importorskip("distributed")
    text = f"""
[sweep]
chunk_size = 1
[base]
path = "straight"
[zip]
duration = [{20 * RUN_SECONDS}, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
initial_error_y = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2]
"""
    spec_path = _spec_file(tmp_path, text)
    spec = load_spec(spec_path)
    long_run = spec.runs[0]                                   # 40 s simulated (5 s in Python): ~0.5 s of work
    scheduler_file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    procs.start([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                 "--scheduler-file", str(scheduler_file)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_until(scheduler_file.exists, "the scheduler wrote its file")
    workers = {name: procs.start([*dask, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                                  "--nworkers", "1", "--name", name, "--host", "127.0.0.1", "--no-dashboard"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for name in ("w1", "w2")}
    client = distributed.Client(scheduler_file=str(scheduler_file), timeout=WAIT_S)
    try:
        client.wait_for_workers(2, timeout=WAIT_S)
        address = client.scheduler_info()["address"]
        names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
        driver = procs.start(_sweep_cmd(spec_path, tmp_path / "out", "--scheduler", address),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        prefix = f"snake-mj-sweep-{chunk_id([long_run])}-"

        def processing_the_long_run():
            return next((addr for addr, keys in client.processing().items()
                         if any(str(k).startswith(prefix) for k in keys)), None)

        victim = wait_until(processing_the_long_run, "a worker processing the long run", proc=driver,
                            poll_s=0.005)
        procs.kill_group(workers[names[victim]])              # the worker and its nanny: it does not come back
        stdout, stderr = driver.communicate(timeout=WAIT_S)
    finally:
        client.close()
    assert driver.returncode == 0, stderr[-3000:]
    table = read_runs(tmp_path / "out")
    survivor = next(a for a in names if a != victim)
    rows = {r["run_id"]: r for r in table.to_pylist()}
    assert rows[long_run.run_id]["worker"] == survivor and rows[long_run.run_id]["status"] == "completed"
    expected, _ = run_chunk(spec.base, spec.axes, _tasks(spec), _options(spec), spec.code)
    assert _comparable(table) == _comparable(pa.Table.from_pylist(expected, schema=table.schema))


@pytest.mark.slow
@pytest.mark.processes
def test_a_local_pool_worker_killed_mid_sweep_loses_nothing(kill_reference, tmp_path, procs):
    import psutil

    spec_path = _spec_file(tmp_path, KILL_SPEC)
    out = tmp_path / "out"
    driver = procs.start(_sweep_cmd(spec_path, out, "--engine", "local", "--workers", "2"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_until(lambda: len(list((out / "runs").glob("part-*.parquet"))) >= 3, "three chunks written",
               proc=driver, poll_s=0.01)
    pool = [c for c in psutil.Process(driver.pid).children() if "spawn_main" in " ".join(c.cmdline())]
    assert len(pool) == 2
    pool[0].kill()                                         # breaks the pool: every chunk in flight fails
    stdout, stderr = driver.communicate(timeout=WAIT_S)
    assert driver.returncode == 0, stderr[-3000:]
    assert len(list((out / "runs").glob("part-*.parquet"))) == 30  # the lost chunks ran again as they were
    table = read_runs(out)
    assert len(set(table.column("run_id").to_pylist())) == table.num_rows == 60
    assert _comparable(table) == _comparable(kill_reference)


def test_the_speed_map_draws_a_sweep(reference, tmp_path):
    pytest.importorskip("matplotlib")
    out, _ = reference
    png = tmp_path / "map.png"
    proc = _run([sys.executable, str(ROOT / "scripts" / "speed_map.py"), str(out), str(png), "--x", "alpha",
                 "--y", "omega"])
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 10_000 and "simulation / model from" in proc.stdout
