"""The sweep spec: a TOML file that names the runs of a sweep.

    [sweep]                 # how every run is simulated (optional; the defaults shown)
    sample_every = 10       # kept samples (snake_mj.simulate); 10 = the CLI's 100 Hz at 1 kHz control
    controller_backend = "auto"
    trajectory_every = 0.5  # also keep downsampled trajectories, one sample per 0.5 s (default: none)
    chunk_size = 16         # runs per task (default: from the number of runs and workers)

    [base]                  # scenario keys shared by every run (snake_mj.scenario.Scenario.from_dict)
    duration = 20.0
    path = "straight"

    [grid]                  # the Cartesian product of these axes
    alpha = [0.3, 0.4, 0.5]
    omega = [0.8, 1.2]

    [zip]                   # axes varied together (equal lengths): one axis of the product
    c_n = [5.0, 10.0, 20.0]
    k_p = [100.0, 200.0, 500.0]

    [random]                # seeded samples from stated ranges: one more axis of the product
    samples = 8
    seed = 1
    delta = { uniform = [0.2, 0.8] }        # also log_uniform = [lo, hi] (lo > 0),
    n_links = { integers = [3, 6] }         # integers = [lo, hi] (inclusive), choice = [a, b, ...]

The runs are the Cartesian product of the grid axes (in the order written, the last varying fastest),
the zip rows and the random samples (each section optional). An axis name is a scenario key exactly as
``Scenario.from_dict`` takes it, dotted keys of registered parts included: ``"heading.k_p" = [...]`` or
``heading.k_p = [...]`` (TOML reads that as a nested table; it is flattened back to the dotted name).
Each run's scenario is ``Scenario.from_dict(mapping)`` of ONE mapping: ``[base]`` as written, with the
run's axis values set on top (an axis replaces the same key in ``[base]``, dotted or nested).

``load_spec(path)`` reads and checks a spec and builds every run's scenario before anything runs; any
error is a ``ParameterError`` whose ``name`` is the spec key (``grid.alpha``, ``base.duration``,
``random.delta``, ``sweep.chunk_size``), with the run's axis values when a scenario refuses them.
Runs whose full scenarios are equal are one run (a duplicate is dropped and counted).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import tomllib
import warnings
from pathlib import Path

import numpy as np

from snake_mj.params import ParameterError
from snake_mj.scenario import Scenario
from snake_mj.sim import CONTROLLER_BACKENDS
from snake_mj.sweep.store import RESULT_COLUMNS

__all__ = ["Run", "Spec", "load_spec", "merge", "parse_spec", "run_id"]

SECTIONS = ("sweep", "base", "grid", "zip", "random")
DISTRIBUTIONS = ("uniform", "log_uniform", "integers", "choice")


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of the plan: its position in the spec's order, its id and its axis values."""

    index: int
    run_id: str
    values: tuple


@dataclasses.dataclass(frozen=True)
class Spec:
    """A checked sweep spec.

    Attributes:
        base: the ``[base]`` table as written.
        axes: the axis names, grid first, then zip, then random.
        runs: the plan, one ``Run`` per distinct scenario, in the spec's order.
        axis_types: "bool", "int", "float" or "str" per axis (the column type of the results table).
        sample_every, controller_backend: ``snake_mj.simulate`` arguments of every run.
        trajectory_every: seconds of simulated time between kept trajectory samples, or None.
        chunk_size: runs per task, or None (chosen by the driver).
        code: the code version in every run id (``snake_mj.sweep.worker.code_version``).
        duplicates: runs dropped because their scenario equals an earlier run's.
        text: the spec file's text, kept in the output directory.
        notes: the warnings building the runs' scenarios gave (e.g. a friction ratio c_n/c_t <= 1, where
            the snake cannot move), one line each: how many runs, the first one's axis values, the text.
            Collected instead of shown (the command line prints them as ``note:`` lines).
    """

    base: dict
    axes: tuple[str, ...]
    runs: tuple[Run, ...]
    axis_types: tuple[str, ...]
    sample_every: int = 10
    controller_backend: str = "auto"
    trajectory_every: float | None = None
    chunk_size: int | None = None
    code: str = ""
    duplicates: int = 0
    text: str = dataclasses.field(default="", repr=False)
    notes: tuple[str, ...] = ()

    def mapping(self, run: Run) -> dict:
        """The one mapping handed to ``Scenario.from_dict`` for ``run``."""
        return merge(self.base, self.axes, run.values)

    def options(self) -> dict:
        """The simulation options shared by every run (part of every run id)."""
        return {"sample_every": self.sample_every, "controller_backend": self.controller_backend}

    def digest(self) -> str:
        """A hash of the plan (every run id in order) and the outputs asked for: equal for equal sweeps."""
        h = hashlib.sha256()
        h.update(json.dumps({"axes": self.axes, "trajectory_every": self.trajectory_every}).encode())
        for r in self.runs:
            h.update(r.run_id.encode())
        return h.hexdigest()[:16]


def merge(base: dict, axes: tuple[str, ...], values: tuple) -> dict:
    """``base`` with each axis set to its value; an axis replaces the same key of ``base`` whether
    ``base`` holds it flat (``"heading.k_p"``) or nested (``{"heading": {"k_p": ...}}``)."""
    out = _copy_tables(base)
    for name, value in zip(axes, values):
        _drop_nested(out, name.split("."))
        out[name] = value
    return out


def _copy_tables(table: dict) -> dict:
    return {k: _copy_tables(v) if isinstance(v, dict) else v for k, v in table.items()}


def _drop_nested(table: dict, parts: list[str]) -> None:
    """Remove ``a.b.c`` from ``table`` as a nested key; drop tables left empty."""
    if len(parts) == 1:
        table.pop(parts[0], None)
        return
    sub = table.get(parts[0])
    if isinstance(sub, dict):
        _drop_nested(sub, parts[1:])
        if not sub:
            del table[parts[0]]
    # a flat dotted key of the same name is replaced by the caller


def run_id(scenario: Scenario, options: dict, code: str) -> str:
    """A stable 16-hex-digit hash of the run's full scenario (``to_dict()``), its simulation options and
    the code version."""
    payload = json.dumps({"scenario": scenario.to_dict(), "options": options, "code": code},
                         sort_keys=True, default=repr)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def load_spec(path, code: str | None = None) -> Spec:
    """Read, check and expand the spec file at ``path`` (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError("spec", str(path), f"a readable TOML file ({exc})") from None
    return parse_spec(text, code=code, source=str(path))


def parse_spec(text: str, code: str | None = None, source: str = "spec") -> Spec:
    """``load_spec`` of the text of a spec."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("spec", source, f"valid TOML ({exc})") from None
    for key in data:
        if key not in SECTIONS or not isinstance(data[key], dict):
            raise ParameterError(str(key), data[key], "a section: " + ", ".join(f"[{s}]" for s in SECTIONS))
    options = _options(data.get("sweep", {}))
    base = data.get("base", {})
    _check_size(data)
    sections: list[tuple[str, list[str], list[tuple]]] = []  # (section, axis names, rows)
    for name, builder in (("grid", _grid), ("zip", _zip), ("random", _random)):
        if name in data:
            sections.extend(builder(data[name]))
    axes: list[str] = []
    where: dict[str, str] = {}  # axis -> spec key
    for section, names, _ in sections:
        for a in names:
            if a in where:
                raise ParameterError(f"{section}.{a}", a, f"an axis named once (also {where[a]})")
            if a in RESULT_COLUMNS:
                raise ParameterError(f"{section}.{a}", a, "an axis name other than the result columns "
                                     + ", ".join(sorted(RESULT_COLUMNS)))
            where[a] = f"{section}.{a}"
            axes.append(a)
    combos = itertools.product(*(rows for _, _, rows in sections)) if sections else iter([()])
    values = [tuple(itertools.chain.from_iterable(c)) for c in combos]
    types = tuple(_axis_type(where[a], [v[i] for v in values]) for i, a in enumerate(axes))
    values = [tuple(float(x) if t == "float" else x for x, t in zip(v, types)) for v in values]

    if code is None:
        from snake_mj.sweep.worker import code_version

        code = code_version()
    spec = Spec(base=base, axes=tuple(axes), runs=(), axis_types=types, code=code, text=text, **options)
    runs, seen, duplicates = [], set(), 0
    noted: dict[str, list] = {}      # warning text -> [runs, the first run's axis values]
    for i, v in enumerate(values):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                scenario = Scenario.from_dict(merge(base, tuple(axes), v))
        except ParameterError as exc:
            raise _run_error(exc, base, tuple(axes), v, where, i) from None
        for w in caught:
            noted.setdefault(str(w.message), [0, v])[0] += 1
        rid = run_id(scenario, spec.options(), code)
        if rid in seen:
            duplicates += 1
            continue
        seen.add(rid)
        runs.append(Run(len(runs), rid, v))
    notes = tuple(f"{n} of {len(values)} runs (the first: "
                  f"{', '.join(f'{a} = {x!r}' for a, x in zip(axes, first)) or 'the base'}): {text}"
                  for text, (n, first) in noted.items())
    return dataclasses.replace(spec, runs=tuple(runs), duplicates=duplicates, notes=notes)


#: the tail Scenario.from_dict adds to the accepted range: where the value came from
_ORIGIN = re.compile(r"\s*\(the value comes from key (?P<key>.+)\)$")


def _run_error(exc: ParameterError, base: dict, axes: tuple, values: tuple, where: dict,
               i: int) -> ParameterError:
    """The scenario's error, named by the spec key the offending key of the run's mapping came from
    (the scenario may name the value by its resolved key, e.g. ``gait.alpha`` for the axis ``alpha``)."""
    accepted = str(exc.accepted)
    origin = getattr(exc, "origin", None)      # "key alpha": the key of the run's mapping (Scenario)
    name = origin[len("key "):] if origin and origin.startswith("key ") else str(exc.name)
    tail = _ORIGIN.search(accepted)
    if tail:
        accepted = accepted[:tail.start()]
    if name in where:
        key = where[name]
    elif name in base or name.split(".")[0] in base:
        key = f"base.{name}"
    else:
        key = name
    if str(exc.name) != name:
        accepted += f" (scenario key {exc.name})"
    run = ", ".join(f"{a}={v!r}" for a, v in zip(axes, values))
    return ParameterError(key, exc.value, f"{accepted} (run {i}" + (f": {run})" if run else ")"))


def _check_size(data: dict) -> int:
    """The number of runs the spec's axes make (before duplicates are dropped), counted from the lengths of
    the axes without building anything; ParameterError naming the largest factor when the plan passes
    ``snake_mj.limits.check_plan`` (SWEEP_RUNS_MAX runs, the plan's memory)."""
    from snake_mj import limits

    factors: list[tuple[str, int]] = []
    for name, value in _flatten(data.get("grid", {})):
        if isinstance(value, list):
            factors.append((f"grid.{name}", len(value)))
    zipped = [(f"zip.{n}", len(v)) for n, v in _flatten(data.get("zip", {})) if isinstance(v, list)]
    if zipped:
        factors.append(zipped[0])
    samples = data.get("random", {}).get("samples") if isinstance(data.get("random"), dict) else None
    if isinstance(samples, int) and not isinstance(samples, bool) and samples > 0:
        factors.append(("random.samples", samples))
    runs = math.prod(n for _, n in factors) if factors else 1
    if factors:
        name = max(factors, key=lambda f: f[1])[0]
        try:
            limits.check_plan(runs, name)
        except ParameterError as exc:
            shown = " x ".join(f"{n} ({k})" for k, n in factors)
            raise ParameterError(name, dict(factors)[name], f"{exc.accepted}; this spec makes {shown} = "
                                 f"{runs} runs") from None
    return runs


def _options(table: dict) -> dict:
    from snake_mj.params import check_int, check_positive

    out = {}
    for key, value in table.items():
        name = f"sweep.{key}"
        if key == "sample_every":
            out[key] = check_int(name, value, 1)
        elif key == "chunk_size":
            out[key] = check_int(name, value, 1)
        elif key == "controller_backend":
            if value not in CONTROLLER_BACKENDS:
                raise ParameterError(name, value, "one of " + ", ".join(CONTROLLER_BACKENDS))
            out[key] = value
        elif key == "trajectory_every":
            out[key] = check_positive(name, value)
        else:
            raise ParameterError(name, value, "one of sample_every, controller_backend, trajectory_every, "
                                 "chunk_size")
    return out


def _flatten(table: dict, prefix: str = "", stop=lambda v: False):
    """(dotted name, value) for every leaf of a nested TOML table; ``stop(v)`` marks a table as a leaf."""
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and not stop(value):
            yield from _flatten(value, name + ".", stop)
        else:
            yield name, value


def _values(section: str, name: str, value) -> list:
    key = f"{section}.{name}"
    if not isinstance(value, list) or not value:
        raise ParameterError(key, value, "a non-empty list of values")
    for x in value:
        if isinstance(x, dict | list) or (isinstance(x, float) and not math.isfinite(x)):
            raise ParameterError(key, x, "finite numbers, strings or booleans")
    return value


def _grid(table: dict):
    for name, value in _flatten(table):
        yield "grid", [name], [(x,) for x in _values("grid", name, value)]


def _zip(table: dict):
    names, columns = [], []
    for name, value in _flatten(table):
        column = _values("zip", name, value)
        if columns and len(column) != len(columns[0]):
            raise ParameterError(f"zip.{name}", value, f"a list of {len(columns[0])} values, as long as "
                                 f"zip.{names[0]}")
        names.append(name)
        columns.append(column)
    if names:
        yield "zip", names, list(zip(*columns))


def _is_distribution(value: dict) -> bool:
    return len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def _random(table: dict):
    from snake_mj.params import check_int

    rest = dict(table)
    samples = check_int("random.samples", rest.pop("samples", None), 1) if "samples" in rest else None
    seed = check_int("random.seed", rest.pop("seed", 0), 0)
    axes = list(_flatten(rest, stop=_is_distribution))
    if not axes:
        return
    if samples is None:
        raise ParameterError("random.samples", None, "an integer >= 1 (how many samples to draw)")
    rng = np.random.default_rng(seed)
    names, columns = [], []
    for name, value in axes:
        names.append(name)
        columns.append(_draw(f"random.{name}", value, samples, rng))
    yield "random", names, list(zip(*columns))


def _draw(key: str, value, n: int, rng: np.random.Generator) -> list:
    """``n`` samples of the distribution table ``value``, as Python numbers or the choices themselves."""
    if not isinstance(value, dict) or not _is_distribution(value):
        raise ParameterError(key, value, "a table of one distribution: " + ", ".join(
            f"{{{d} = [...]}}" for d in DISTRIBUTIONS))
    (kind, args), = value.items()
    if kind == "choice":
        section, name = key.split(".", 1)
        choices = _values(section, name, args)
        return [choices[i] for i in rng.integers(0, len(choices), n)]
    if not (isinstance(args, list) and len(args) == 2
            and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in args)
            and args[0] < args[1]):
        raise ParameterError(key, value, f"{kind} = [lo, hi] with finite numbers lo < hi")
    lo, hi = args
    if kind == "uniform":
        return [float(x) for x in rng.uniform(lo, hi, n)]
    if kind == "log_uniform":
        if lo <= 0:
            raise ParameterError(key, value, "log_uniform = [lo, hi] with 0 < lo < hi")
        return [float(x) for x in np.exp(rng.uniform(math.log(lo), math.log(hi), n))]
    if not (isinstance(lo, int) and isinstance(hi, int)):
        raise ParameterError(key, value, "integers = [lo, hi] with integers lo < hi")
    return [int(x) for x in rng.integers(lo, hi + 1, n)]


def _axis_type(key: str, values: list) -> str:
    kinds = {type(v) for v in values}
    if kinds <= {bool}:
        return "bool"
    if kinds <= {int}:
        return "int"
    if kinds <= {int, float}:
        return "float"
    if kinds <= {str}:
        return "str"
    raise ParameterError(key, sorted({repr(v) for v in values})[:4], "values of one type (numbers, strings "
                         "or booleans)")
