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
