"""Command line: run a scenario, stream it to a Rerun recording, print a summary.

    python -m snake_mj.run --path slope                # the paper's scenario -> runs/slope.rrd
    python -m snake_mj.run --path slope --spawn        # and watch it live
    python -m snake_mj.run --heading-law paper         # the paper's heading law as written

Exit status: 0 the run completed; 1 a write failed (the recording, the summary or stdout: a one-line
cause on stderr; what was written is kept where possible) or the run failed unexpectedly; 2 invalid input
(nothing was simulated); 3 the run stopped early (controller fault or divergence; the recording keeps
everything up to the stop); 130, 143, 129 stopped by SIGINT (Ctrl-C), SIGTERM, SIGHUP (the recording and
the summary are finished first and keep everything so far). ``docs/reliability.md`` says what each
guarantees.
"""

from __future__ import annotations

import signal

if __name__ == "__main__":
    # a signal while the modules below load (a second or so) is remembered; main() then does not start
    # the run. Python's default would print a KeyboardInterrupt traceback (SIGINT) or just die (SIGTERM).
    _EARLY_SIGNALS: list[int] = []
    for _name in ("SIGINT", "SIGTERM", "SIGHUP"):
        _sig = getattr(signal, _name, None)
        if _sig is not None and signal.getsignal(_sig) is not signal.SIG_IGN:
            signal.signal(_sig, lambda signum, frame: _EARLY_SIGNALS.append(signum))

import argparse
import contextlib
import hashlib
import json
import math
import os
import sys
import threading
import tomllib
import warnings
from pathlib import Path

import numpy as np

from snake_mj.controllers.parts import load_plugins, parameters, plugin_is_file, registered
from snake_mj import command, limits
from snake_mj.metrics import contact_metrics, run_metrics
from snake_mj.params import ParameterError
from snake_mj.progress import ProgressBar
from snake_mj.scenario import Layer, Scenario
from snake_mj.sim import CONTROLLER_BACKENDS, FRICTION_MODES

__all__ = ["default_save_path", "log_outcome", "main", "summarize"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_STOPPED, EXIT_INTERRUPTED = (command.EXIT_OK, command.EXIT_FAILED, command.EXIT_USAGE,
                                                          command.EXIT_STOPPED, command.EXIT_INTERRUPTED)
PROG = "python -m snake_mj.run"
#: the signals that stop a run cleanly (exit status 128 + the signal's number)
STOP_SIGNALS = command.STOP_SIGNALS
#: seconds the recording may take to be finished (flushed, footer written) before the run gives up on
#: it (exit 1); the environment variable SNAKE_MJ_CLOSE_TIMEOUT_S overrides it
CLOSE_TIMEOUT_S = 60.0
#: seconds the parts may take to be evaluated at the start (the path projected, sampled) before the
#: scenario is refused (exit 2)
PREFLIGHT_TIMEOUT_S = 10.0
#: the recording is stopped (exit 1, the file finished and kept) when its disk has less free space than
#: this, plus 4 blocks of samples: what finishing the file needs
DISK_MARGIN_BYTES = 4 * 2**20
#: records per block the recorder sends at once (snake_mj.recording.Recorder's default block_size)
_RECORDER_BLOCK = 1000
#: bytes the recording takes: about this many times the samples' bytes in memory (measured: 1.3x at
#: N = 4, 0.9x at N = 40), plus the static part (blueprint, path) below
_RECORDING_PER_ROW, _RECORDING_STATIC = 1.5, 512 * 2**10

# flag -> scenario key (flags override the config file); --KIND.PARAM flags map to "KIND.PARAM"
_FLAG_KEYS = {
    "path": "path", "heading_law": "heading", "guidance": "guidance", "gamma_law": "guidance",
    "gait": "gait", "joint_law": "joint", "duration": "duration", "n_links": "n_links", "timestep": "timestep",
    "control_period": "control_period", "c_t": "c_t", "c_n": "c_n", "mu_t": "mu_t", "mu_n": "mu_n",
    "lookahead": "lookahead", "gamma_rate": "gamma_rate", "integrator": "integrator", "friction": "friction",
    "incline": "incline", "incline_direction": "incline_direction", "friction_mismatch": "friction_mismatch",
    "torque_limit": "torque_limit",
    "regularize": "regularize",
}
_KIND_FLAGS = {"path": "--path", "guidance": "--guidance", "heading": "--heading-law", "gait": "--gait",
               "joint": "--joint-law"}


_Parser = command.ArgumentParser   # exit status 2 with one line (and a did-you-mean), no traceback


def _value(text: str):
    """A flag's value in TOML syntax (numbers, true/false, [[x, y], ...], "text"); bare words are text.
    A point can also be written ``1,2`` or ``(1, 2)`` (read as ``[1, 2]``)."""
    for candidate in (text, _as_list(text)):
        if candidate is None:
            continue
        try:
            return tomllib.loads(f"v = {candidate}")["v"]
        except tomllib.TOMLDecodeError:
            pass
    return text


def _as_list(text: str) -> str | None:
    """``(a, b)`` and ``a,b`` as the TOML list ``[a, b]`` (parentheses nested too), else None."""
    stripped = text.strip()
    if stripped.startswith("(") and stripped.endswith(")"):
        return stripped.replace("(", "[").replace(")", "]")
    if "," in stripped and not stripped.startswith(("[", '"', "'")):
        return f"[{stripped}]"
    return None


def _names(kind: str) -> str:
    return ", ".join(registered(kind))


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m snake_mj.run", description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_parts_help())
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE|FILE.py",
                   help="import MODULE (or the Python file FILE.py) first: it registers its own parts "
                        "(repeatable)")
    p.add_argument("--list-parts", action="store_true", help="list the registered parts and exit")
    parts = p.add_argument_group("the controller's parts (the registry; parameters: --KIND.PARAM, below)")
    parts.add_argument("--path", metavar="NAME", help=f"desired path: {_names('path')} (default: slope, Sec. 8)")
    parts.add_argument("--guidance", metavar="NAME",
                       help=f"guidance law: {_names('guidance')} (default: lookahead)")
    parts.add_argument("--gamma-law", metavar="NAME", help="the earlier name of --guidance")
    parts.add_argument("--heading-law", metavar="NAME",
                       help=f"heading law: {_names('heading')} (default: pd, converges; paper: eqs. (32), (34), "
                            "(40) as written)")
    parts.add_argument("--gait", metavar="NAME", help=f"gait: {_names('gait')} (default: serpenoid)")
    parts.add_argument("--joint-law", metavar="NAME",
                       help=f"joint law: {_names('joint')} (default: pfl, eqs. (29) with PFL (21); pd: a compliant "
                            "servo)")
    parts.add_argument("--regularize", action="store_true", default=None,
                       help="paper law: floor |sum beta| and clip phi0 instead of stopping (not the paper's law)")
    parts.add_argument("--lookahead", type=float, help="look-ahead distance Delta [m] (--guidance.distance)")
    parts.add_argument("--gamma-rate", type=float, help="d gamma/dt for --guidance rate (--guidance.rate)")
    for kind in ("path", "guidance", "heading", "gait", "joint"):
        seen = {}
        for name, cls in registered(kind).items():
            for spec in parameters(cls):
                seen.setdefault(spec.name, []).append((name, spec))
        for param_name, owners in seen.items():
            _, spec = owners[0]
            laws = ", ".join(n for n, _ in owners)
            parts.add_argument(f"--{kind}.{param_name}", dest=f"part:{kind}.{param_name}", metavar="V",
                               type=_value, help=f"[{spec.info.unit}] {spec.info.doc} ({laws})")
    _obstacle_flags(p)
    p.add_argument("--duration", type=float, help="simulated time [s] (default 200)")
    p.add_argument("--n-links", type=int, help="number of links N (default 4)")
    p.add_argument("--timestep", type=float, help="physics timestep [s] (default 0.001)")
    p.add_argument("--control-period", type=float, help="controller period [s] (default 0.001)")
    p.add_argument("--integrator", choices=("rk4", "euler", "implicit", "implicitfast"))
    p.add_argument("--friction", choices=FRICTION_MODES,
                   help="how friction reaches MuJoCo (default auto: the compiled callback at every "
                        "integrator stage if built, else the Python one; see snake_mj.sim)")
    p.add_argument("--controller-backend", choices=CONTROLLER_BACKENDS, default="auto",
                   help="evaluate the controller in C (native: every part's kernel) or Python; auto "
                        "(default): C, calling back in Python only the parts without a kernel")
    p.add_argument("--c-t", type=float, help="tangential viscous friction c_t [N s/m] (default 1)")
    p.add_argument("--c-n", type=float, help="normal viscous friction c_n [N s/m] (default 20)")
    p.add_argument("--mu-t", type=float, help="tangential Coulomb coefficient (default 0)")
    p.add_argument("--mu-n", type=float, help="normal Coulomb coefficient (default 0)")
    dist = p.add_argument_group("disturbances of the plant (the controller's model stays the nominal robot "
                                "on flat ground)")
    dist.add_argument("--incline", type=float, metavar="DEG",
                      help="ground incline [deg] (default 0): gravity tilted in MuJoCo, m g sin(incline) "
                           "downhill on each link, Coulomb normal force m g cos(incline)")
    dist.add_argument("--incline-direction", type=float, metavar="DEG",
                      help="downhill direction, from +x counter-clockwise [deg] (default 0)")
    dist.add_argument("--friction-mismatch", type=float, metavar="F",
                      help="the plant's c_t, c_n are (1 + F) times the controller's model (default 0)")
    dist.add_argument("--torque-limit", type=float, metavar="NM",
                      help="|tau_i| <= NM at the plant's joints [N m] (default 0: none); the record keeps "
                           "the demanded (torques) and applied (applied_torques) torques")
    p.add_argument("--config", metavar="FILE", help="TOML scenario; flags override it")
    p.add_argument("--save", metavar="PATH", help="recording file; replaced if it exists (default: runs/ and a name for the scenario, "
                   "e.g. runs/slope.rrd, runs/slope-paper.rrd; never replacing another scenario's recording)")
    p.add_argument("--no-save", action="store_true", help="do not write a recording")
    p.add_argument("--spawn", action="store_true",
                   help="stream to a live Rerun viewer (needs a display; without one: rerun --web-viewer FILE)")
    p.add_argument("--record-rate", type=float, default=None,
                   help="samples per second of simulated time in the recording and the summary (default "
                        "100, or the control rate if lower; at most the control rate)")
    p.add_argument("--summary-json", metavar="PATH", help="write the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary on stdout")
    return p


#: the --obstacles.KEY flags: key of the scenario's [obstacles] table -> help (values in TOML syntax)
_OBSTACLE_FLAGS = {
    "pegs": "pegs [[x, y, r], ...] [m] (snake_mj.obstacles)",
    "walls": "walls [[x0, y0, x1, y1, thickness], ...] [m]",
    "channels": "channels [[x0, y0, x1, y1, width, thickness], ...] [m]",
    "lattices": 'lattice fields, e.g. {kind = "hex", spacing = 0.25, radius = 0.02, area = [-2, -2, 2, 2]}',
    "random": "random fields, e.g. {density = 10, radius = 0.02, seed = 1, min_gap = 0.05, area = [...]}",
    "contact.mu": "friction coefficient links-obstacles (0: frictionless, the default)",
    "contact.condim": "MuJoCo condim when mu > 0: 1 or 3 (default 3)",
    "contact.solref": "MuJoCo solref [timeconst, dampratio] (default [0.005, 1])",
    "contact.solimp": "MuJoCo solimp [dmin, dmax, width, midpoint, power]",
    "contact.margin": "contact margin [m] (default 0)",
    "self_collision": "links also collide with each other (true/false)",
}


def _obstacle_flags(p: argparse.ArgumentParser) -> None:
    group = p.add_argument_group("obstacles (the scenario's [obstacles] table; values in TOML syntax)")
    for key, text in _OBSTACLE_FLAGS.items():
        group.add_argument(f"--obstacles.{key}", dest=f"part:obstacles.{key}", metavar="V", type=_value, help=text)


def _parts_help() -> str:
    """The registry, as the epilog of --help (and --list-parts)."""
    lines = ["registered parts (select with --path, --guidance, --heading-law, --gait, --joint-law, or [path] "
             "name =, [heading] law = ... in a TOML config; set a parameter with --KIND.PARAM V):"]
    for kind in ("path", "guidance", "heading", "gait", "joint"):
        lines.append(f"  {kind}:")
        for name, cls in registered(kind).items():
            kernel = "C kernel" if cls.__dict__.get("c_kernel") else "Python"
            doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
            lines.append(f"    {name} ({kernel}): {doc}")
            for spec in parameters(cls):
                where = f" in {spec.info.range_text()}" if spec.type in ("float", "int") else ""
                lines.append(f"      {kind}.{spec.name} = {spec.default!r} [{spec.info.unit}]{where}: "
                             f"{spec.info.doc}" + (f" ({spec.info.eq})" if spec.info.eq else ""))
    return "\n".join(lines)


def _preload_plugins(argv: list[str] | None) -> None:
    """Import the plugins named by --plugin and by the config file's ``plugins`` before the parser is
    built, so that their parts are in its choices and help."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--plugin", action="append", default=[])
    pre.add_argument("--config")
    known, _ = pre.parse_known_args(argv)
    modules = list(known.plugin)
    if known.config:
        try:
            modules += list(Scenario.read_toml(known.config).get("plugins", []))
        except (ParameterError, TypeError):
            pass  # reported when the scenario is read
    load_plugins(modules)


def _plugin_path(plugin: str) -> str:
    """A plugin file's absolute path (the scenario then names the same file from any directory); a
    module name as it is."""
    return os.path.abspath(plugin) if plugin_is_file(plugin) else plugin


def _scenario(args) -> tuple[Scenario, list[str]]:
    """Defaults, the config file, then the flags: merged, then validated once (errors name the source);
    and ``key = value (source)`` of every value given (for messages about the whole scenario)."""
    layers = []
    if args.config:
        layers.append(Layer(Scenario.read_toml(args.config), lambda key: f"config {args.config} key {key}"))
    flags, origin = {}, {}
    for dest, key in _FLAG_KEYS.items():
        value = getattr(args, dest)
        if value is not None:
            flags[key] = value
            origin[key] = "--" + dest.replace("_", "-")
    for dest, value in vars(args).items():
        if dest.startswith("part:") and value is not None:
            key = dest[len("part:"):]
            flags[key] = value
            origin[key] = f"--{key}"
    if args.plugin:
        flags["plugins"] = [_plugin_path(m) for m in args.plugin] + \
            [m for layer in layers for m in layer.values.get("plugins", [])]
        origin["plugins"] = "--plugin"
    layers.append(Layer(flags, lambda key: f"flag {origin.get(key, key)}"))
    given = [f"{key} = {value!r} ({layer.where(key)})" for layer in layers for key, value in layer.values.items()
             if key != "plugins"]
    return Scenario.from_layers(layers), given


def _check_output(path: Path, what: str, devices: bool) -> Path:
    """``snake_mj.command.check_output``: ParameterError unless ``path`` can be written."""
    return command.check_output(path, what, devices)


_in_place = command.in_place


#: the part each kind takes by default: a default save name names only the parts that differ
_DEFAULT_PARTS = ("guidance", "heading", "gait")


def default_save_path(scenario: Scenario, folder: str | os.PathLike = "runs") -> Path:
    """The recording's default file, named after the scenario: ``FOLDER/<path>.rrd`` for the paper's
    scenario on that path; then ``-<part>`` for each of the guidance, heading law and gait that is not the
    default one (``runs/slope-ilos-cascaded.rrd``), and ``-<8 hex digits>`` of the scenario's values when
    any other value differs from the defaults of those parts (``runs/slope-paper-1c0e4b2a.rrd``): two
    different scenarios do not share a default name."""
    base = Scenario(path=scenario.path.name, **{k: getattr(scenario, k).name for k in _DEFAULT_PARTS})
    stem = [scenario.path.name] + [getattr(scenario, k).name for k in _DEFAULT_PARTS
                                   if getattr(scenario, k).name != getattr(Scenario(), k).name]
    mine, theirs = _scenario_values(scenario), _scenario_values(base)
    if mine != theirs:
        stem.append(hashlib.sha256(json.dumps(mine, sort_keys=True, default=repr).encode()).hexdigest()[:8])
    return Path(folder) / ("-".join(stem) + ".rrd")


def _scenario_values(scenario: Scenario) -> dict:
    return {k: v for k, v in scenario.to_dict().items() if k != "plugins"}


def _recorded_parameters(path: Path) -> str | None:
    """The ``run/parameters`` text of an existing recording, or None (not one of ours, unreadable)."""
    from snake_mj.rrd import read_static

    try:
        value = read_static(path, "run/parameters", "TextDocument:text")
    except Exception:  # noqa: BLE001 - any file we cannot read is "another recording"
        return None
    return value[0] if isinstance(value, list) and value else value if isinstance(value, str) else None


def _choose_save(args, scenario: Scenario) -> tuple[Path, str | None]:
    """The recording's file and a note for stderr (or None). ``--save PATH`` replaces PATH if it exists,
    and says so; the default name (``default_save_path``) replaces only a recording of the same scenario:
    a file there that holds another one (or one we cannot read) is kept, and the run goes to the first
    free ``NAME-2.rrd``, ``NAME-3.rrd``, ..., saying so."""
    if args.save:
        path = Path(args.save)
        # os.path.isfile: a name the file system refuses is reported by _check_output, not here
        note = f"--save {path}: replacing the existing file (as asked)" if os.path.isfile(path) else None
        return path, note
    from snake_mj.recording.text import parameters_markdown

    wanted = parameters_markdown(scenario.flat())
    first = candidate = default_save_path(scenario)
    for n in range(2, 10_000):
        if not candidate.exists():
            break
        if candidate.is_file() and _recorded_parameters(candidate) == wanted:
            return candidate, f"recording: replacing {candidate}, an earlier recording of the same scenario"
        candidate = first.with_name(f"{first.stem}-{n}{first.suffix}")
    if candidate == first:
        return candidate, None
    return candidate, (f"recording: {first} holds a recording of another scenario and is kept; this run goes "
                       f"to {candidate} (--save PATH chooses the file)")


def has_display() -> bool:
    """Whether a desktop viewer can open here: on Linux and the BSDs an X or Wayland display is set
    (``DISPLAY``, ``WAYLAND_DISPLAY``); macOS and Windows always have one."""
    if sys.platform.startswith(("darwin", "win", "cygwin")):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _check_collisions(outputs: dict[str, Path | None], config: str | None) -> None:
    """ParameterError if two outputs, or an output and the config file, are the same file."""
    command.check_distinct(outputs, {"--config": config} if config else None)


def summarize(traj, duration: float, path=None) -> dict:
    """The run's status, times, real-time factor and its metrics (``snake_mj.metrics.run_metrics``,
    the keys the laws benchmark and the sweeps use) for a ``Trajectory`` on ``path``."""
    n = len(traj)
    sim_time = max(float(traj.t[-1]) if n else 0.0, float(traj.details.get("t", 0.0)))
    return {
        "status": traj.status,
        "message": traj.message,
        "details": {k: float(v) for k, v in traj.details.items()},
        "duration_requested": duration,
        "simulated_time": sim_time,
        "wall_time": traj.wall_time,
        "real_time_factor": sim_time / traj.wall_time if traj.wall_time > 0 else None,
        "controller_backend": traj.controller_backend,
        **run_metrics(traj, path),
        **contact_metrics(traj),
        "final_cm": traj.cm[-1].tolist() if n else None,
    }


class _Stop(KeyboardInterrupt):
    """What stops the loop early, as Ctrl-C does (``snake_mj.sim`` keeps everything so far): a signal, or
    the recording's disk running out of space."""


class _Signals(command.Signals):
    """``snake_mj.command.Signals`` for a run: the stop is ``_Stop`` and is raised only while
    ``raising()`` is active (the simulation); at any other time (setting up, finishing the recording and
    the summary) a signal is only remembered, and the run does not start or the finishing goes on. A
    signal that arrived while the modules loaded (``python -m``) counts as the first."""

    def __init__(self):
        super().__init__(PROG, "the recording and the summary", stop=_Stop,
                         early=tuple(globals().get("_EARLY_SIGNALS", ())),
                         giving_up="the recording may lack its footer (snake_mj.rrd.repair restores it)")


_Outputs = command._Streams   # stdout's write failure, remembered (``command.say``)
_say, _silence, _standard_streams = command.say, command.silence, command.standard_streams


@contextlib.contextmanager
def _one_line_warnings():
    """Python's warnings (and MuJoCo's) as one line on stderr each, without the source line."""
    from snake_mj import mjlog

    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        _say(f"{PROG}: warning: {message}", sys.stderr)

    warnings.showwarning = show
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = show
            with mjlog.one_line_warnings(lambda text: _say(f"{PROG}: {text}", sys.stderr)):
                yield
    finally:
        warnings.showwarning = previous


def _print_summary(s: dict, save: Path | None) -> None:
    def f(x, unit):
        return "n/a" if x is None else f"{x:.4g} {unit}"

    _say(f"status: {s['status']}" + (f" ({s['message']})" if s["message"] else ""))
    _say(f"simulated {f(s['simulated_time'], 's')} in {f(s['wall_time'], 's')} wall "
         f"({f(s['real_time_factor'], 'x real time')}, {s['controller_backend']} controller)")
    _say(f"cross-track error: final {f(s['final_cross_track'], 'm')}, last quarter max |e| "
         f"{f(s['last_quarter_max_abs_cross_track'], 'm')}, mean |e| "
         f"{f(s['last_quarter_mean_abs_cross_track'], 'm')}")
    _say(f"heading error: final {f(s['final_heading_error'], 'rad')}, last quarter mean |e| "
         f"{f(s['last_quarter_mean_abs_heading_error'], 'rad')}")
    if save is not None:
        _say(f"recording: {save}  (view: rerun {save})")


def _diagnostic(traj) -> str:
    lines = [f"run stopped early: {traj.status}: {traj.message}"]
    d = traj.details
    if "sum_beta" in d:
        lines.append(f"  at t = {d.get('t', math.nan):.4f} s: sum(beta) = {d['sum_beta']:.4g}, demanded phi0 = "
                     f"{d.get('phi0_demanded', math.nan):.4g} rad, sigma = {d.get('sigma', math.nan):.4g}, "
                     f"f_N = {d.get('f_N', math.nan):.4g}")
    explanation = _explanation(traj)
    if explanation:
        lines.append("  " + explanation)
    return "\n".join(lines)


def _json_safe(value):
    """``value`` with non-finite floats as None (JSON has no NaN or infinity) and numpy numbers as
    Python ones."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _write_summary(path: Path, summary: dict) -> None:
    """Write the summary as JSON (``snake_mj.command.write_atomic``: a temporary sibling, flushed to
    disk, renamed onto ``path``; in place for a stream or device). OSError on failure."""
    command.write_atomic(path, json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n")


class _Guarded:
    """The recorder, seen by the loop. A block of samples reaches the recorder whole (a signal meanwhile
    is raised after it); after each block the free space of the recording's file system (``path``) is
    checked and the run stopped (``_Stop``, as a signal would) when less than ``margin`` bytes are left,
    so that the file can still be finished (its footer written) and verified with everything up to the
    stop. ``failed`` says why it stopped; later blocks are dropped."""

    def __init__(self, recorder, path: Path | None, margin: int, signals: _Signals):
        self.recorder, self.path, self.margin, self.signals = recorder, path, margin, signals
        self.failed: str | None = None

    def append_rows(self, rows) -> None:
        if self.failed is not None:
            return
        error = None
        with self.signals.deferred():
            try:
                self.recorder.append_rows(rows)   # the margin has room for this block
            except (OSError, RuntimeError) as exc:
                # the disk filled faster than the check below saw (another process wrote): Rerun's file
                # sink failed ("File-writer thread shut down prematurely"); the run stops as for too
                # little room
                error = exc
            free = _free_bytes(self.path) if self.path is not None else None
        if error is not None:
            where = f"--save {self.path}" if self.path is not None else "the recording"
            room = f"; its disk has {free / 2**20:.3g} MiB free" if free is not None else ""
            self.failed = f"{where}: writing it failed ({_one_line(str(error))}){room}"
            raise _Stop(self.failed)
        if free is not None and free < self.margin:
            self.failed = (f"--save {self.path}: its disk has {free / 2**20:.3g} MiB free, less than the "
                           f"{self.margin / 2**20:.3g} MiB needed to finish the recording safely")
            raise _Stop(self.failed)

    def __getattr__(self, name):
        return getattr(self.recorder, name)


def _free_bytes(path: Path) -> int | None:
    try:
        st = os.statvfs(path.parent if str(path.parent) else ".")
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _close_recorder(recorder, save: Path | None, signals: _Signals) -> str | None:
    """Finish the recording (``recorder.close()``: flush, footer) in a helper thread, waiting at most
    CLOSE_TIMEOUT_S (Rerun's file sink never answers once a write failed); None, or the one-line cause
    of the failure."""
    timeout = float(os.environ.get("SNAKE_MJ_CLOSE_TIMEOUT_S", CLOSE_TIMEOUT_S))
    done, errors = threading.Event(), []

    def close():
        try:
            recorder.close()
        except BaseException as exc:  # noqa: BLE001 - reported as the cause
            errors.append(exc)
        finally:
            done.set()

    threading.Thread(target=close, name="snake_mj-close-recording", daemon=True).start()
    while not done.wait(0.1):
        timeout -= 0.1
        if timeout <= 0:
            return (f"the recording {save} could not be finished within "
                    f"{float(os.environ.get('SNAKE_MJ_CLOSE_TIMEOUT_S', CLOSE_TIMEOUT_S)):g} s (Rerun's "
                    "file sink stopped answering: a write failed, e.g. the disk is full); the file may "
                    "lack its footer (snake_mj.rrd.repair restores it)")
    if errors:
        exc = errors[0]
        return f"the recording {save} could not be finished: {type(exc).__name__}: {_one_line(str(exc))}"
    return None


def log_outcome(recorder, traj, summary: dict) -> None:
    """How the run ended, in its recording, as the command line writes it: ``run/status`` (the status,
    the cause and its numbers, why the paper's law stops, and ``summary``, e.g. ``summarize(...)``, without
    the keys the status already shows) and the last line of ``run/log``. The benchmark's recordings are
    written with it too."""
    recorder.log_outcome(traj, summary={k: v for k, v in summary.items()
                                        if k not in ("scenario", "details", "message", "status")},
                         explanation=_explanation(traj))


def _explanation(traj) -> str:
    """Why a run of the paper's law stops, in words ("" for other stops)."""
    if "sum_beta" not in traj.details:
        return ""
    return ("the paper's law (32)/(40) divides by k_p*sum(beta), which is 0 in the straight shape and changes "
            "sign along the gait; see README ('The paper's heading law').")


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit status. Invalid input raises
    SystemExit(2), as argparse does."""
    _standard_streams()
    _Outputs.failed = None
    signals = _Signals()
    signals.install()
    try:
        with _one_line_warnings():
            code = _main(argv, signals)
    except KeyboardInterrupt:  # a KeyboardInterrupt from elsewhere (main() called without our handlers)
        _say(f"{PROG}: interrupted before the run could start or finish", sys.stderr)
        code = EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - a bug: one line, not a traceback (unless asked for)
        if os.environ.get("SNAKE_MJ_TRACEBACK"):
            raise
        _say(f"{PROG}: error: {type(exc).__name__}: {_one_line(str(exc))} (an internal error; "
             "SNAKE_MJ_TRACEBACK=1 shows the traceback)", sys.stderr)
        code = EXIT_FAILED
    finally:
        signals.restore()
    if _Outputs.failed is not None and code != EXIT_FAILED:
        _say(f"{PROG}: error: writing the summary to {_Outputs.failed}", sys.stderr)
        code = EXIT_FAILED
    if signals.received is not None and code in (EXIT_OK, EXIT_STOPPED, EXIT_INTERRUPTED):
        code = 128 + signals.received
    return code


def _main(argv: list[str] | None, signals: _Signals) -> int:
    try:
        _preload_plugins(argv)
    except ParameterError as exc:
        _say(f"{PROG}: error: {exc}", sys.stderr)
        return EXIT_USAGE
    parser = _parser()
    args = parser.parse_args(argv)
    if args.list_parts:
        _say(_parts_help())
        return EXIT_OK
    try:
        with warnings.catch_warnings(record=True) as early:    # shown now, and kept for the recording
            warnings.simplefilter("always")
            scenario, given = _scenario(args)
        for w in early:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if args.spawn and not has_display():   # before anything is written
            file = args.save or default_save_path(scenario)
            parser.exit(EXIT_USAGE, f"{parser.prog}: error: --spawn: no display to open the Rerun viewer on "
                                    f"(DISPLAY and WAYLAND_DISPLAY are unset); run without --spawn and watch the "
                                    f"recording in a browser with `rerun --web-viewer {file}`\n")
        save = save_note = None
        if not args.no_save:
            save, save_note = _choose_save(args, scenario)
            save = _check_output(save, "--save", devices=False)
        summary_path = _check_output(Path(args.summary_json), "--summary-json", devices=True) \
            if args.summary_json else None
        _check_collisions({"--save": save, "--summary-json": summary_path}, args.config)
        record_every = _record_every(args.record_rate, scenario.control_period, scenario.duration)
        _check_resources(scenario, record_every, save, args.record_rate)
        _check_backend(args.controller_backend, scenario)
        path, polyline = _preflight(scenario, given, args.controller_backend)
    except ParameterError as exc:
        parser.exit(EXIT_USAGE, f"{parser.prog}: error: {exc}\n")

    if save_note is not None:
        _say(save_note, sys.stderr)
    params = scenario.params()
    progress = ProgressBar(enabled=_isatty(sys.stderr) and not args.quiet)
    recorder = guard = None
    failures: list[str] = []
    traj = None
    if save is not None or args.spawn:
        from snake_mj.recording import Recorder, RecordingBusy

        try:
            recorder = Recorder.for_scenario(scenario, save=save, spawn=args.spawn, geometry_every=4,
                                             recording_name=save.stem if save else scenario.path.name)
        except RecordingBusy as exc:
            parser.exit(EXIT_USAGE, f"{parser.prog}: error: --save {save}: {exc.strerror}\n")
        except (OSError, RuntimeError) as exc:
            what = f"--save {save}: the recording cannot be written" if save is not None else \
                "--spawn: no viewer to stream to"
            failures.append(f"{what}: {_one_line(str(exc))}")
        else:
            guard = _Guarded(recorder, save, _disk_margin(params.n_links), signals)
            for w in early:
                recorder.log_event(f"{w.category.__name__}: {w.message}", "WARN", 0.0)
    if not failures:
        try:
            with signals.raising(), (recorder.capture_warnings() if recorder is not None
                                     else contextlib.nullcontext()):
                traj = scenario.simulate(recorder=guard, sample_every=record_every, progress=progress,
                                         controller_backend=args.controller_backend)
        except KeyboardInterrupt:  # before the loop started (a signal while setting up)
            traj = None
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - a part raised (or exited): the loop kept
            traj = getattr(exc, "trajectory", None)   # what it had (sent to the recorder), and says so
            at = f" at t = {traj.details.get('t', 0.0):.4f} s" if traj is not None else ""
            failures.append(f"the run failed{at}: {type(exc).__name__}: {_one_line(str(exc))} (the recording "
                            "keeps the run so far)")
        finally:
            progress.close()
    if guard is not None and guard.failed:
        failures.insert(0, guard.failed + "; the run was stopped there")
    if recorder is not None and traj is not None:   # the outcome, in the recording itself
        told = _summary(traj, scenario, save, signals, failures)
        with contextlib.suppress(Exception):      # a failed write is reported by the close below
            log_outcome(recorder, traj, told)
    if recorder is not None and failures and signals.received is None and (traj is None or not len(traj)) \
            and not recorder.samples:
        # it failed before its first sample: an earlier recording at --save stays as it was
        recorder.discard()
        failures[0] = failures[0].replace(" (the recording keeps the run so far)", "") + \
            (f"; nothing was recorded ({save} was left as it was)" if save is not None else "")
        recorder = save = None
    if recorder is not None:
        why = _close_recorder(recorder, save, signals)
        if why:
            failures.append(why)
    summary = _summary(traj, scenario, save, signals, failures)
    code = _exit_status(traj, failures)
    summary["exit_status"] = 128 + signals.received if signals.received is not None and code != EXIT_FAILED \
        else code
    if summary_path is not None:
        try:
            _write_summary(summary_path, summary)
        except OSError as exc:
            failures.append(f"--summary-json {summary_path}: {exc.strerror or exc}")
            code = EXIT_FAILED
    _report(traj, signals, failures, summary, save if recorder is not None else None, args.quiet)
    if failures and recorder is not None and any("could not be finished within" in f for f in failures):
        # Rerun's sink thread is stuck: the interpreter's exit would wait for it for ever
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(EXIT_FAILED)
    return EXIT_FAILED if failures else code


_one_line = command.one_line


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError, OSError):
        return False


def _disk_margin(n_links: int) -> int:
    return DISK_MARGIN_BYTES + 4 * _RECORDER_BLOCK * limits.row_bytes(n_links)


def _summary(traj, scenario: Scenario, save: Path | None, signals: _Signals, failures: list[str]) -> dict:
    if traj is not None:
        summary = summarize(traj, scenario.duration, scenario.make_path())
    else:   # nothing was simulated (stopped before the loop, or the run failed)
        summary = {"status": "interrupted" if signals.received is not None else "failed", "message": "",
                   "details": {}, "duration_requested": scenario.duration, "simulated_time": 0.0,
                   "wall_time": 0.0, "real_time_factor": None, "controller_backend": None, "final_cm": None}
    if failures:
        summary["status"] = "write_failed" if traj is not None and traj.status != "failed" else "failed"
        summary["message"] = failures[0]
    elif signals.received is not None and summary["status"] == "interrupted":
        summary["message"] = f"{signals.name}" + (f": {summary['message']}" if summary["message"] else "")
    summary["signal"] = signals.name
    summary["recording"] = str(save) if save is not None else None
    summary["scenario"] = scenario.to_dict()
    return summary


def _exit_status(traj, failures: list[str]) -> int:
    if failures:
        return EXIT_FAILED
    if traj is None:
        return EXIT_INTERRUPTED
    return {"completed": EXIT_OK, "interrupted": EXIT_INTERRUPTED}.get(traj.status, EXIT_STOPPED)


def _report(traj, signals: _Signals, failures: list[str], summary: dict, save: Path | None, quiet: bool) -> None:
    for failure in failures:
        _say(f"{PROG}: error: {failure}", sys.stderr)
    if traj is not None and traj.status in ("controller_fault", "diverged"):
        _say(_diagnostic(traj), sys.stderr)
    elif signals.received is not None and traj is not None and traj.status == "completed":
        _say(f"{PROG}: {signals.name} while finishing the recording and the summary of the completed run; "
             "both were finished", sys.stderr)
    elif signals.received is not None:
        at = f" at t = {summary['simulated_time']:.4f} s" if traj is not None else " before the run started"
        _say(f"{PROG}: interrupted by {signals.name}{at}; the recording and the summary keep the run so far",
             sys.stderr)
    elif traj is not None and traj.status == "interrupted" and not failures:
        _say(f"interrupted: {traj.message}; the recording keeps the run so far", sys.stderr)
    if not quiet and traj is not None:
        _print_summary(summary, save)


def _check_resources(scenario: Scenario, record_every: int, save: Path | None, rate_flag) -> None:
    """ParameterError before anything runs when the kept samples would not fit in memory
    (``snake_mj.limits``) or the recording would not fit on its disk."""
    n = scenario.n_links
    rows = limits.kept_rows(scenario.duration, scenario.control_period, record_every)
    limit, _ = limits.sample_memory_limit()
    most = max(limit // limits.row_bytes(n), 2)
    rate = 1.0 / (record_every * scenario.control_period)
    limits.check_sample_memory(rows, n, "--record-rate" if rate_flag is not None else "--duration",
                               rate if rate_flag is not None else scenario.duration,
                               hint=f"at this duration, --record-rate <= {most / scenario.duration:.3g} Hz")
    if save is None:
        return
    need = int(_RECORDING_STATIC + _RECORDING_PER_ROW * rows * limits.row_bytes(n)) + _disk_margin(n)
    free = _free_bytes(save)
    if free is not None and need > free:
        raise ParameterError("--save", str(save), f"a file system with room for the recording: it needs about "
                             f"{need / 2**20:.3g} MiB with the margin to finish it, {free / 2**20:.3g} MiB are "
                             "free (lower --record-rate or --duration, or save elsewhere)")


class _TooSlow(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: float):
    """Raise _TooSlow in the main thread after ``seconds`` (SIGALRM; no limit in other threads)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def expire(signum, frame):
        raise _TooSlow()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _simulation(scenario: Scenario, backend: str):
    """The run's ``Simulation`` (its model compiled, the controller's C form configured and checked), not
    run."""
    from snake_mj.sim import Simulation

    return Simulation(scenario.params(), scenario.make_controller(), timestep=scenario.timestep,
                      control_period=scenario.control_period, integrator=scenario.integrator,
                      friction=scenario.friction, controller_backend=backend, initial=scenario.initial_state())


def _culprit(scenario: Scenario, backend: str) -> str | None:
    """The key whose value, set back to its default alone, lets ``_simulation`` be built (None if no
    single key does)."""
    flat = scenario.flat()
    defaults = Scenario().flat()
    for key, value in flat.items():
        kind, _, name = key.partition(".")
        if name:
            part = getattr(scenario, kind)
            default = type(part)().values().get(name) if flat.get(kind) == part.name else None
        else:
            default = defaults.get(key)
        if default is None or value == default or key in ("heading", "guidance", "gait", "path"):
            continue
        try:
            _simulation(Scenario.from_dict({**flat, key: default}), backend)
        except (ValueError, ArithmeticError):
            continue
        return key
    return None


def _preflight(scenario: Scenario, given: list[str], backend: str = "auto"):
    """The path and its polyline for the recording, after evaluating the parts at the start (within
    PREFLIGHT_TIMEOUT_S): a value that breaks them (an overflow, a division by zero, a non-finite point)
    or makes them too slow to evaluate is a ParameterError naming the values given, before anything is
    written."""
    path = scenario.make_path()
    values = ", ".join(given) or "the defaults"
    try:
        with _time_limit(PREFLIGHT_TIMEOUT_S), np.errstate(all="ignore"):  # the failure is the message
            controller = scenario.make_controller()
            if hasattr(controller, "reset"):
                controller.reset(scenario.control_period, scenario.params())
            scenario.initial_state()
            from snake_mj.model import build_model
            from snake_mj.sim import resolve_friction

            build_model(scenario.params(), timestep=scenario.timestep, integrator=scenario.integrator,
                        friction_actuators=resolve_friction(scenario.friction) == "actuators")  # compiles
            try:
                _simulation(scenario, backend)   # the model with the C form of the controller, checked
            except ValueError as exc:            # the C configuration refuses a value: which one?
                key = _culprit(scenario, backend)
                if key is None:
                    raise
                raise ParameterError(key, scenario.flat()[key], f"a value the run can take: with it "
                                     f"{_one_line(str(exc))} (the values given: {values})") from None
            polyline = scenario.path_polyline()
        if not np.isfinite(polyline).all():
            raise ValueError("the path's points are not finite")
    except ParameterError as exc:
        if exc.name in scenario.to_dict() or exc.name.partition(".")[0] in scenario.parts():
            raise   # about a value the user can name (e.g. friction 'native' without the library)
        raise ParameterError("scenario", values, f"values whose model compiles and whose parts can be "
                             f"evaluated at the start; they fail with {_one_line(str(exc))}") from None
    except (ArithmeticError, ValueError) as exc:
        raise ParameterError("scenario", values, f"values whose model compiles and whose parts can be "
                             f"evaluated at the start; they fail with {type(exc).__name__}: "
                             f"{_one_line(str(exc))}") from None
    except _TooSlow:
        raise ParameterError("scenario", values, f"values whose parts can be evaluated at the start within "
                             f"{PREFLIGHT_TIMEOUT_S:g} s (projecting the start onto the path and sampling it "
                             "took longer: e.g. a sine path with very many waves between the snake and the "
                             "path)") from None
    return path, polyline


def _check_backend(backend: str, scenario: Scenario) -> None:
    """ParameterError before anything is written if ``--controller-backend native`` cannot be had."""
    if backend != "native":
        return
    from snake_mj.ccontrol import native_support
    from snake_mj.sim import resolve_friction

    why = native_support(scenario.make_controller(), strict=True)
    if not why and resolve_friction(scenario.friction) == "actuators":
        why = "the friction 'actuators' has no native friction for the C controller to map"
    if why:
        raise ParameterError("--controller-backend", backend, f"'auto' or 'python' ({why})")


def _record_every(rate: float | None, control_period: float, duration: float) -> int:
    """Control periods per recorded sample for ``rate`` recorded samples per simulated second (None: the
    default, 100 Hz or the control rate if lower); a rate below one sample per run keeps the first and
    the last instant."""
    from snake_mj.params import check_positive

    control_rate = 1.0 / control_period
    if rate is None:
        return max(1, int(round(control_rate / min(100.0, control_rate))))
    rate = check_positive("--record-rate", rate)
    if rate > control_rate * (1 + 1e-9):
        raise ParameterError("--record-rate", rate, f"a rate > 0 and <= the control rate {control_rate:g} Hz")
    periods = max(1, int(round(duration / control_period)))
    every = control_rate / rate
    return periods if not every < periods else max(1, int(round(every)))




if __name__ == "__main__":
    sys.exit(main())
