"""The package as a user installs it (issue 20): the README's commands alone, one top-level import with a
console script, the same code identity wherever Python starts, and (slow) the wheel installed into a fresh
environment, every documented command run from outside the repository."""

import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
import venv
from pathlib import Path

import pytest

from snake_mj import cli
from snake_mj.sweep import worker

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _names(requirements):
    return {re.split(r"[<>=!~\[ ;]", r, maxsplit=1)[0].lower() for r in requirements}


# -- the README's commands, and CI runs exactly them --------------------------------------------------
def test_the_test_extra_alone_brings_what_the_suite_needs():
    extras = PYPROJECT["project"]["optional-dependencies"]
    # the suite draws the benchmark's, the reproduction's and the speed map's figures (matplotlib) and runs
    # the real-Dask sweeps: `pip install ".[test]"` alone (the README's test command) must bring them
    assert _names(extras["plot"]) <= _names(extras["test"])
    assert _names(extras["distributed"]) <= _names(extras["test"])
    # the wheel is built without build isolation (offline): the build system's own requirement
    build = _names(r for r in PYPROJECT["build-system"]["requires"] if r.startswith("setuptools"))
    assert build <= _names(extras["test"])


def _readme_test_command() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Run the tests", 1)[1]
    return re.search(r"```sh\n(.*?)\n```", section, re.S).group(1).strip()


def test_ci_installs_exactly_what_the_readme_says_then_runs_its_test_command():
    install, test = (part.strip() for part in _readme_test_command().split("&&"))
    assert install == 'pip install ".[test]"' and test == "python -m pytest"
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    installs = [line for line in lines if "pip install" in line and "--upgrade pip" not in line]
    assert installs[0] == f"python -m {install.replace('pip install', 'pip install --quiet')}"
    runs = [line for line in lines if line.startswith("python -m pytest")]
    assert runs[0].split(" 2>&1")[0] == test     # the README's test command comes first, as it is
    # what CI installs after it (the training's extra, for the tests marked rl) the README says too
    readme = (ROOT / "README.md").read_text()
    for line in installs[1:]:
        extra = line.replace("python -m pip install --quiet ", "pip install ")
        assert f"{extra} && python -m pytest -m rl" in readme, line


def test_one_top_level_import_and_a_console_script():
    assert PYPROJECT["project"]["scripts"] == {"snake-mj": "snake_mj.cli:main"}
    found = PYPROJECT["tool"]["setuptools"]["packages"]["find"]
    assert found["include"] == ["snake_mj", "snake_mj.*"]
    assert set(cli.COMMANDS) == {"run", "benchmark", "sweep", "reproduce", "rrd"}


def test_the_console_script_dispatches_and_says_what_it_has(capsys):
    assert cli.main(["rrd", "verify", str(ROOT / "README.md")]) == 1     # rrd verify: not a recording
    assert cli.main(["rnu"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'rnu'" in err and "did you mean 'run'?" in err and err.count("\n") == 1
    assert cli.main([]) == 2 and "usage: snake-mj COMMAND" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "--help"])
    assert exc.value.code == 0 and "--heading-law" in capsys.readouterr().out


# -- the sweep's code identity ---------------------------------------------------------------------
def test_code_files_follow_the_controllers_link_once():
    files = worker.code_files()
    assert "controllers/parts.py" in files and "run.py" in files and "_ccontrol.c" in files
    assert not any(k.startswith(("snake_mj/", "/")) or "__pycache__" in k for k in files)
    assert len([k for k in files if k.endswith("/parts.py")]) == 1


def _identity_in(package_parent: Path, cwd: Path) -> tuple[str, str]:
    code = ("import json, snake_mj.sweep.worker as w; print(json.dumps([w.code_version(), "
            "getattr(w, 'code_files', dict)(), getattr(w, 'code_origin', str)()]))")
    env = dict(os.environ, PYTHONPATH=str(package_parent), SNAKE_MJ_NATIVE="0")
    r = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_same_code_has_the_same_identity_wherever_python_starts(tmp_path):
    # an installed copy: the package's files with the controllers link replaced by a plain directory,
    # as a wheel has them; imported from another directory
    copy = tmp_path / "site-packages"
    shutil.copytree(ROOT / "snake_mj", copy / "snake_mj", symlinks=False,
                    ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    assert not (copy / "snake_mj" / "controllers").is_symlink()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    tree = _identity_in(ROOT, ROOT)
    installed = _identity_in(copy, elsewhere)
    assert tree[0] == installed[0]
    assert tree[1] == installed[1]
    assert tree[2].startswith("the source tree ") and installed[2].startswith("the installed copy ")
    # one file changed: another identity, and the difference names the file
    gait = copy / "snake_mj" / "controllers" / "gait.py"
    gait.write_text(gait.read_text(encoding="utf-8") + "# changed\n", encoding="utf-8")
    changed = _identity_in(copy, elsewhere)
    assert changed[0] != tree[0]
    assert worker.code_difference(changed[1], tree[1]) == "changed: controllers/gait.py"


def test_a_mismatch_says_which_files_differ(tmp_path):
    from snake_mj.params import ParameterError
    from snake_mj.sweep import parse_spec
    from snake_mj.sweep.store import OutputDir

    spec = parse_spec("[base]\nduration = 0.5\n[grid]\nc_n = [10.0, 20.0]\n")
    out = tmp_path / "out"
    OutputDir(out, spec).open().close()
    meta = out / "sweep.json"
    theirs = json.loads(meta.read_text())
    theirs["code"], theirs["plan_digest"] = "0.1.0+000000000000", "another"
    theirs["code_files"] = dict(theirs["code_files"], **{"sim.py": "0" * 16, "old.py": "1" * 16})
    meta.write_text(json.dumps(theirs))
    with pytest.raises(ParameterError) as exc:
        OutputDir(out, spec).open()
    text = str(exc.value)
    assert "the code changed since" in text and "changed: sim.py" in text and "only there: old.py" in text
    assert "the source tree" in text
    assert worker.code_difference({}, {}) == ""


def test_a_worker_with_other_code_names_the_files(monkeypatch):
    from snake_mj.sweep import parse_spec

    spec = parse_spec("[base]\nduration = 0.5\n")
    theirs = dict(worker.code_files(), **{"trajectory.py": "f" * 16})
    options = {**spec.options(), "trajectory_every": None, "code_files": theirs}
    with pytest.raises(worker.CodeMismatch) as exc:
        worker.run_chunk(spec.base, spec.axes, [(0, spec.runs[0].run_id, spec.runs[0].values)], options,
                         "0.0.0+other")
    assert "changed: trajectory.py" in str(exc.value) and "the source tree" in str(exc.value)


# -- the wheel, installed elsewhere ------------------------------------------------------------------
def _site_packages() -> str:
    import sysconfig

    return sysconfig.get_paths()["purelib"]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_wheel_installed_elsewhere_runs_every_documented_command(tmp_path):
    """Build the wheel from this tree, install it (no dependencies: those of this environment are
    reached through a .pth file, so that it is quick and offline) into a fresh virtual environment, and
    run the documented commands from a directory outside the repository: what they import must be the
    installed copy, and it must be complete."""
    from importlib.metadata import version

    assert int(version("setuptools").split(".")[0]) >= 77, "the test extra brings setuptools >= 77"
    wheels, src = tmp_path / "wheels", tmp_path / "src"
    # built from a copy (the controllers link kept a link), so the build leaves nothing in the tree
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", "build", "runs", "*.egg-info", "__pycache__", "_csnake*.so", ".venv"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(wheels), str(src)], check=True, timeout=300, cwd=tmp_path)
    (wheel,) = wheels.glob("snake_mj-*.whl")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
                    "-q", str(wheel)], check=True, timeout=300)
    # then this environment's packages, after the fresh one's own (its snake_mj, if any, is shadowed)
    Path(purelib, "zz_deps.pth").write_text(_site_packages() + "\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env['PATH']}"
    env.pop("DISPLAY", None)

    def run(*args, ok=(0,)):
        r = subprocess.run(list(args), cwd=work, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode in ok, f"{args}: exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        return r

    identity = "import snake_mj.sweep.worker as w; print(w.code_origin()); print(w.code_version())"
    env["SNAKE_MJ_NATIVE"] = "0"        # the identity compares the files (and MuJoCo), not the compilers
    installed = run(str(py), "-c", "import snake_mj.benchmark; " + identity).stdout.splitlines()
    tree = subprocess.run([sys.executable, "-c", identity], cwd=ROOT, capture_output=True, text=True, check=True,
                          env=dict(env, PYTHONPATH=str(ROOT))).stdout.splitlines()
    del env["SNAKE_MJ_NATIVE"]
    assert installed[0] == f"the installed copy {Path(purelib) / 'snake_mj'}", installed
    assert tree[0] == f"the source tree {ROOT / 'snake_mj'}"
    assert installed[1] == tree[1]                        # the same identity wherever Python starts
    assert not Path(purelib, "controllers").exists()      # one top-level import name
    bin_ = env_dir / "bin"
    run(str(py), "-m", "snake_mj.run", "--path", "slope", "--duration", "1", "--quiet")
    assert (work / "runs" / default_name()).is_file()
    run(str(bin_ / "snake-mj"), "run", "--path", "circle", "--duration", "0.5", "--quiet", "--save", "c.rrd")
    run(str(bin_ / "snake-mj"), "rrd", "verify", "c.rrd")
    assert "usage: snake-mj COMMAND" in run(str(py), "-m", "snake_mj", "--help").stdout
    run(str(py), "-m", "snake_mj.rrd", "verify", "c.rrd")
    run(str(py), "-m", "snake_mj.benchmark", "--help")
    run(str(bin_ / "snake-mj"), "benchmark", "--help")
    run(str(py), "-m", "snake_mj.reproduce", "--help")
    run(str(bin_ / "snake-mj"), "reproduce", "--help")
    spec = ROOT / "examples" / "sweeps" / "speed_alpha_friction.toml"
    run(str(py), "-m", "snake_mj.sweep", str(spec), "--out", "sweep", "--dry-run")
    run(str(bin_ / "snake-mj"), "sweep", str(spec), "--out", "sweep", "--dry-run")
    run(str(py), "-m", "snake_mj.run", "--plugin", str(ROOT / "examples" / "plugin_heading.py"),
        "--heading-law", "proportional", "--duration", "0.5", "--no-save", "--quiet")
    for scenario in sorted((ROOT / "examples" / "scenarios").glob("*.toml")):
        run(str(py), "-m", "snake_mj.run", "--config", str(scenario), "--duration", "0.5", "--no-save", "--quiet")


def default_name() -> str:
    from snake_mj.run import default_save_path
    from snake_mj.scenario import Scenario

    return default_save_path(Scenario(duration=1.0)).name
