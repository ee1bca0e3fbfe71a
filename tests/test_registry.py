"""One registry of parts, one signal schema, and the layers they keep apart.

The parts are frozen specs with typed, ranged parameters; the CLI, TOML scenarios and the API all take
them from the registry; a user's part registered in the user's own module is selectable everywhere.
"""

import ast
import dataclasses
import json
import math
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

from snake_mj.controllers import (HeadingLaw, Offset, PaperHeadingLaw, SaturatedHeadingPD, make_part, param, parameters,
                         register, registered)
from snake_mj import ParameterError, signals
from snake_mj.run import main
from snake_mj.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = {"model", "plant", "native", "friction", "sim", "batch", "recording", "rrd", "scenario", "run",
             "sweep", "reproduce", "benchmark", "ccontrol", "trajectory", "envs", "learn"}


def test_controllers_import_no_mujoco_and_no_plant_module():
    code = ("import sys, controllers, controllers.parts, controllers.paths; "
            "print(sorted(m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.')"
            " or m.split('.')[0] == 'snake_mj' and m.split('.')[-1] in %r))" % (FORBIDDEN,))
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_no_module_of_controllers_imports_the_plant_or_reads_private_attributes():
    for source in sorted((ROOT / "controllers").glob("*.py")):
        tree = ast.parse(source.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                parts = node.module.split(".")
                assert parts[0] != "mujoco", f"{source.name} imports {node.module}"
                assert not (parts[0] == "snake_mj" and len(parts) > 1 and parts[1] in FORBIDDEN), \
                    f"{source.name} imports {node.module}"
            if isinstance(node, ast.Import):
                for alias in node.names:
                    assert alias.name.split(".")[0] != "mujoco", f"{source.name} imports {alias.name}"
            # obj._private where obj is not self/cls/mem (a part's own memory)
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and node.value.id not in ("self", "cls", "mem")):
                raise AssertionError(f"{source.name}:{node.lineno} reads {node.value.id}.{node.attr}")


def test_the_loop_and_the_plant_import_no_application_module():
    applications = {"run", "reproduce", "benchmark", "sweep", "scenario", "envs", "learn"}
    for name in ("sim", "batch", "ccontrol", "plant", "model", "native", "friction", "trajectory", "signals",
                 "state", "params", "metrics"):
        tree = ast.parse((ROOT / "snake_mj" / f"{name}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("snake_mj."):
                assert node.module.split(".")[1] not in applications, f"snake_mj/{name}.py imports {node.module}"


def test_the_stock_parts_are_registered_with_their_c_kernels():
    assert list(registered("path"))[:4] == ["slope", "straight", "circle", "sine"]
    assert {"lookahead", "rate"} <= set(registered("guidance"))
    assert {"pd", "paper", "zero", "constant"} <= set(registered("heading"))
    assert "serpenoid" in registered("gait")
    kernels = {kind: {name for name, cls in registered(kind).items() if cls.__dict__.get("c_kernel")}
               for kind in ("path", "guidance", "heading", "gait")}
    assert {"slope", "straight", "circle", "sine"} <= kernels["path"]
    assert "paper" not in kernels["heading"]  # the paper's law runs in Python (it stops at t = 0)


@pytest.mark.parametrize("kind,name,values,bad", [
    ("heading", "pd", {"k_p": -1.0}, "heading.k_p"),
    ("heading", "pd", {"phi0_max": math.inf}, "heading.phi0_max"),
    ("heading", "pd", {"k_p": "0.6"}, "heading.k_p"),
    ("heading", "paper", {"regularize": 1}, "heading.regularize"),
    ("guidance", "lookahead", {"distance": 0.0}, "guidance.distance"),
    ("gait", "serpenoid", {"alpha": -0.1}, "gait.alpha"),
    ("path", "circle", {"radius": -2.0}, "path.radius"),
    ("path", "circle", {"radius": 1.0, "kappa_1": 2.0}, "path.kappa_1"),
])
def test_a_bad_parameter_is_a_parameter_error_naming_it(kind, name, values, bad):
    with pytest.raises(ParameterError) as err:
        make_part(kind, name, **values)
    assert err.value.name == bad


def test_parameters_carry_units_ranges_and_sources():
    specs = {s.name: s for s in parameters(PaperHeadingLaw)}
    assert specs["k_theta_p"].info.unit == "1/s^2" and specs["k_theta_p"].info.gt == 0.0
    assert "34" in specs["k_theta_p"].info.eq and specs["k_theta_p"].default == 50.0
    assert [s.name for s in parameters(SaturatedHeadingPD)] == ["k_p", "k_d", "phi0_max"]   # the C order
    assert SaturatedHeadingPD().phi0_max == pytest.approx(math.pi / 4)   # the README's default
    assert SaturatedHeadingPD().k_p == 0.6


def test_numpy_scalars_are_converted():
    import numpy as np

    law = make_part("heading", "pd", k_p=np.float32(0.5), phi0_max=np.int64(1))
    assert type(law.k_p) is float and law.phi0_max == 1.0


def test_parts_are_frozen_and_registration_checks_them():
    with pytest.raises(dataclasses.FrozenInstanceError):
        SaturatedHeadingPD().k_p = 1.0

    class NotFrozen(HeadingLaw):
        name = "not_frozen_test"

    with pytest.raises(TypeError, match="dataclass"):
        register(NotFrozen)

    @dataclass(frozen=True)
    class Taken(HeadingLaw):
        name = "pd"

    with pytest.raises(ValueError, match="already registered"):
        register(Taken)


@register
@dataclass(frozen=True)
class _Bang(HeadingLaw):
    """phi0 = -a sign(theta~): a law registered by this test module."""

    name = "bang_test"
    amplitude: float = param(0.3, "rad", "|phi0|", gt=0.0)

    def __call__(self, ctx, mem=None):
        return Offset(-math.copysign(self.amplitude, ctx.heading_error))


def test_a_registered_part_is_selectable_from_the_scenario_and_toml(tmp_path):
    sc = Scenario(heading="bang_test", **{"heading.amplitude": 0.2}, duration=0.05)
    assert sc.heading == _Bang(amplitude=0.2)
    toml = tmp_path / "s.toml"
    toml.write_text('duration = 0.05\n[heading]\nlaw = "bang_test"\namplitude = 0.25\n')
    assert Scenario.from_toml(toml).heading == _Bang(amplitude=0.25)
    traj = sc.simulate()
    assert traj.completed and traj.controller_backend == ("mixed" if _native() else "python")
    assert set(abs(x) for x in traj.phi0[1:]) == {0.2}


def _native() -> bool:
    from snake_mj import native

    return native.available()


def test_the_example_plugin_runs_from_the_command_line(tmp_path):
    summary = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "snake_mj.run", "--plugin", "examples.plugin_heading",
                        "--heading-law", "proportional", "--heading.k", "0.8", "--duration", "1", "--no-save",
                        "--quiet", "--summary-json", str(summary)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads(summary.read_text())
    assert s["scenario"]["heading"] == {"law": "proportional", "k": 0.8, "phi0_max": 0.7}
    assert s["controller_backend"] == ("mixed" if _native() else "python")
    # and the law is in --help once the plugin is loaded
    h = subprocess.run([sys.executable, "-m", "snake_mj.run", "--plugin", "examples.plugin_heading", "--help"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert "proportional" in h.stdout and "--heading.k" in h.stdout


def test_an_unknown_plugin_exits_2_naming_it(capsys):
    assert main(["--plugin", "no_such_module_xyz", "--no-save"]) == 2
    assert "no_such_module_xyz" in capsys.readouterr().err


def test_todays_flags_and_keys_keep_working(tmp_path):
    s = Scenario.from_dict({"heading_law": "paper", "k_theta_p": 40.0, "regularize": True, "path": "circle",
                            "gamma_law": "rate", "gamma_rate": 0.2, "alpha": 0.4})
    assert s.heading == PaperHeadingLaw(k_theta_p=40.0, regularize=True)
    assert s.path.name == "circle" and s.guidance.name == "rate" and s.guidance.rate == 0.2
    assert s.gait.alpha == 0.4
    # read as attributes, the flat names give the value of the part they belong to
    assert s.heading_law == "paper" and s.k_theta_p == 40.0 and s.pd_k_p == 0.6 and s.lookahead == 0.5


def test_a_key_for_a_part_not_selected_warns_or_fails():
    with pytest.warns(UserWarning, match="ignored"):
        Scenario(heading_law="paper", pd_k_p=0.9)           # an earlier flat name: warned and ignored
    with pytest.raises(ParameterError) as err:
        Scenario(heading="paper", **{"heading.k_p": 0.9})   # a dotted key: an error naming the law
    assert err.value.name == "heading.k_p" and "'paper'" in str(err.value)


def test_layers_are_merged_before_validation_and_errors_name_the_source():
    from snake_mj.scenario import Layer

    config = Layer({"heading": {"law": "paper", "k_theta_p": 40.0}, "duration": 1.0},
                   lambda key: f"config c.toml key {key}")
    flags = Layer({"heading": "pd"}, lambda key: f"flag --{key}")
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # the replaced law's parameter is dropped silently
        s = Scenario.from_layers([config, flags])
    assert s.heading == SaturatedHeadingPD()
    bad = Layer({"heading.k_p": -1.0}, lambda key: f"flag --{key}")
    with pytest.raises(ParameterError, match="flag --heading.k_p"):
        Scenario.from_layers([config, flags, bad])
    with pytest.raises(ParameterError, match="config c.toml key duration"):
        Scenario.from_layers([Layer({"duration": -1.0}, lambda key: f"config c.toml key {key}")])


def test_to_dict_and_flat_round_trip():
    s = Scenario(heading="paper", **{"heading.epsilon": 0.2}, path="sine", c_n=12.0)
    assert Scenario.from_dict(s.to_dict()) == s
    assert Scenario.from_dict(s.flat()) == s
    assert s.flat()["heading.epsilon"] == 0.2 and s.flat()["path"] == "sine"


def test_the_generated_header_is_the_declaration():
    header = (ROOT / "snake_mj" / "_cgen.h").read_text()
    assert header == signals.header(), "run: python -m snake_mj.signals snake_mj/_cgen.h"


def test_the_trajectory_has_one_attribute_per_signal():
    traj = Scenario(duration=0.01).simulate()
    for s in signals.SIGNALS:
        assert getattr(traj, s.name).shape[0] == len(traj)
    assert traj.table.shape[1] == signals.SIGNALS.size(4)
    assert not traj.table.flags.writeable


def test_an_installed_distribution_registers_parts_by_entry_point(tmp_path):
    """A distribution with an entry point in the group snake_mj.parts is loaded the first time the
    registry is asked for names (here a fake one on the path, in a fresh interpreter)."""
    (tmp_path / "fake_snake_part.py").write_text(
        "from dataclasses import dataclass\n"
        "from snake_mj.controllers import HeadingLaw, Offset, register\n"
        "@register\n@dataclass(frozen=True)\nclass Still(HeadingLaw):\n    name = 'still_ep'\n"
        "    def __call__(self, ctx, mem=None):\n        return Offset(0.0)\n")
    info = tmp_path / "fake_snake_part-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-snake-part\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[snake_mj.parts]\nstill = fake_snake_part\n")
    code = "from snake_mj.controllers import registered; print('still_ep' in registered('heading'))"
    env = {"PYTHONPATH": f"{tmp_path}:{ROOT}", "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "True", out.stderr
