"""``Recorder``: stream a run's samples to Rerun in blocks, with what the run says about itself.

The simulation loop hands the recorder rows of the run's sample table (``append_rows``; one row per kept
control instant, the columns of ``snake_mj.signals.SIGNALS``). The recorder copies them into a
preallocated buffer and, every ``block_size`` rows (and, to a file, at least once per second), sends
the block with ``RecordingStream.send_columns``: one call per signal entity (``contract.entity_columns``)
and per geometry entity. Memory stays bounded however long the run is; a file grows while the run goes
on; a live viewer follows it. Nothing is logged per sample with ``rr.log``.

Besides the signals the recording holds the snake (capsules drawn from ``cm`` and ``link_angles``), the
path, a ground grid, a frame that follows the CM, and text: the run's parameters, its status (with the
stop cause and its numbers) and a log of events on the timeline (start, warnings, the end).

Example::

    sc = Scenario(duration=20.0)
    with Recorder.for_scenario(sc, save="runs/run.rrd") as rec:
        traj = sc.simulate(recorder=rec, sample_every=10)
        rec.log_outcome(traj)
    # the file is complete and renamed onto runs/run.rrd, also if the block raised.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
import uuid
import warnings
from pathlib import Path

import numpy as np
import rerun as rr

from snake_mj import signals as _signals
from snake_mj.params import ParameterError, check_int, check_positive
from snake_mj.recording.blueprint import default_blueprint
from snake_mj.recording.contract import (
    APPLICATION_ID, CM_TRAIL, CONTACT_SCALE, CONTACTS, FOLLOW, FOLLOW_ARROWS, GRID, OBSTACLES, PATH, RUN_LOG,
    RUN_PARAMETERS, RUN_STATUS, SAME_BRANCH, SNAKE, TIMELINE, WORLD, derived_entities, entity_columns,
    same_branch,
)
from snake_mj.recording.geometry import capsule_poses, check_polyline, ground_grid, scene_box
from snake_mj.recording.sinks import RecordingFile, port_open
from snake_mj.recording.text import outcome_markdown, outcome_text, parameters_markdown
from snake_mj.state import link_positions

__all__ = ["AUTO_FLUSH_S", "DEFAULT_VIEWER_PORT", "FLUSH_TIMEOUT_S", "SYNC_S", "Recorder", "scenario_blueprint"]

AUTO_FLUSH_S = 1.0          # a file sink gets what is buffered at least this often while running [s wall]
SYNC_S = 2.0                # ... and the partial file is fsync'ed this often [s wall]
FLUSH_TIMEOUT_S = 10.0      # longest wait for a sink in flush()/close() [s]
DEFAULT_VIEWER_PORT = 9876  # port of a viewer started with spawn=True

_NAN = math.nan

# Colours (RGB). Fig. 4 of the paper draws θ̄ green and θ_d blue; Fig. 6 the CM blue.
_BLUE, _ORANGE, _GREEN = (31, 119, 180), (255, 127, 14), (44, 160, 44)
_RED, _PURPLE, _GREY = (214, 39, 40), (148, 103, 189), (90, 90, 90)
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
#: colours of the one- and two-column signals by name; others take the palette
_SIGNAL_COLORS = {"cm": (_BLUE, _ORANGE), "heading": (_GREEN,), "theta_d": (_BLUE,),
                  "heading_error": (_RED,), "cross_track": (_PURPLE,), "phi0": (_GREY,),
                  "sum_beta": (_PURPLE,)}
_LEVELS = {"completed": "INFO", "interrupted": "WARN"}


def _lighter(rgb, amount: float = 0.55):
    return tuple(int(round(c + (255 - c) * amount)) for c in rgb)


def scenario_blueprint(scenarios) -> rr.blueprint.Blueprint:
    """One default blueprint for the recordings of several scenarios (a benchmark, a sweep): the
    whole-path view covers every path, the follow view fits the longest snake. Hand it to each
    ``Recorder.for_scenario(..., blueprint=bp)`` so that the recordings open side by side with one layout."""
    scenarios = list(scenarios)
    polys = [p for sc in scenarios for p in scene_polylines(sc)]
    length = max([2 * sc.link_half_length * sc.n_links for sc in scenarios] or [1.12])
    return default_blueprint(polys, snake_length=length)


def scene_polylines(scenario) -> list[np.ndarray]:
    """What the whole-path view must show of a run of ``scenario``: its path, and the snake where it
    starts (the initial error may put it outside the path's box, e.g. off a circle)."""
    state = scenario.initial_state()
    half = scenario.link_half_length * scenario.n_links
    e = np.array([np.cos(state.heading), np.sin(state.heading)])
    start = np.array([state.cm - half * e, state.cm + half * e])
    return [scenario.path_polyline(), start]


class Recorder:
    """Buffers the rows of a run and streams them to Rerun in blocks (see ``docs/recording.md``).

    Args:
        n_links: N (>= 2).
        half_length: l, half the length of a link [m].
        radius: capsule radius for display [m].
        path_polyline: (M, 2) or (M, 3) points of the desired path [m], logged once as the static line
            strip ``world/path`` at z = 0; None logs no path.
        save: write an ``.rrd`` file here (with the default blueprint inside). The run writes to a
            partial sibling and renames it onto ``save`` when the recorder closes; a file at ``save``
            stays untouched until then (``snake_mj.recording.sinks.RecordingFile``). Another run writing
            to the same ``save`` meanwhile: ``RecordingBusy``.
        spawn: start a Rerun viewer (on ``viewer_port``) and stream to it. With ``save`` as well, both
            sinks receive everything. If no viewer can be started (no display), a warning is issued and
            only the file is written; with no file, RuntimeError.
        application_id: Rerun application id; keep the default ``"snake_mj"`` so that every recording of
            the project opens in one viewer with one layout.
        recording_name: the name the viewer lists the recording under (e.g. the run's name in a sweep).
        recording: an explicit RecordingStream to use (the global one is never used). If neither
            ``save``, ``spawn`` nor ``connect`` is given, its sinks are kept and the blueprint is sent to
            it; otherwise its sinks are replaced by the ones asked for.
        blueprint: the default blueprint to store (default: ``default_blueprint(path_polyline, 2 l N)``);
            the recordings of one benchmark or sweep should share one (``scenario_blueprint``).
        parameters: the run's parameters (a mapping, shown as a table, or Markdown text) for
            ``run/parameters``; also ``log_parameters`` later.
        geometry_every: send the snake, the CM trail and the follow frame for every
            ``geometry_every``-th row only (rows 0, g, 2g, ... counted from the first); signals go out
            for every row.
        block_size: rows buffered before a block is sent.
        flush_every_s: with a file (and no viewer), what is buffered is sent and flushed at least this
            often [s of wall time], and the file fsync'ed every ``SYNC_S``; ``math.inf``: only per block.
        connect: gRPC URL of a running viewer or proxy (``rerun+http://host:port/proxy``).
        viewer_port: port of the viewer started by ``spawn``.
        obstacles: the run's ``snake_mj.obstacles.Obstacles`` (drawn in the world at ``OBSTACLES``; the
            contact forces as arrows at ``CONTACTS``), or None.

    Close the recorder (use it as a context manager): ``close()`` sends what is buffered, writes the
    file's footer and renames the file onto ``save``. It is idempotent and may be called from a signal
    handler (see ``close``).
    """

    def __init__(self, n_links: int, half_length: float, radius: float, *,
                 path_polyline: np.ndarray | None,
                 save: str | os.PathLike | None = None, spawn: bool = False,
                 application_id: str = APPLICATION_ID, recording_name: str | None = None,
                 recording: rr.RecordingStream | None = None, blueprint=None, parameters=None,
                 geometry_every: int = 10, block_size: int = 1000, connect: str | None = None,
                 viewer_port: int = DEFAULT_VIEWER_PORT, flush_every_s: float = AUTO_FLUSH_S,
                 obstacles=None):
        self.n_links = n = check_int("n_links", n_links, 2)
        self.half_length = check_positive("half_length", half_length)
        self.radius = check_positive("radius", radius)
        self.geometry_every = check_int("geometry_every", geometry_every, 1)
        self.block_size = check_int("block_size", block_size, 1)
        self.flush_every_s = float(flush_every_s)
        if not self.flush_every_s > 0:
            raise ParameterError("flush_every_s", flush_every_s, "a number of seconds > 0 (math.inf: per block)")
        self._path_xyz = check_polyline(path_polyline)
        self.obstacles = obstacles if obstacles else None
        if recording is None and save is None and not spawn and connect is None:
            raise ValueError("Recorder needs somewhere to send data: give save=, spawn=True, connect= "
                             "or recording=")
        layout = _signals.SIGNALS
        self.width = layout.size(n)
        off = layout.offsets(n)
        self._i_t = off["t"][0]
        self._cm = slice(*off["cm"])
        self._theta = slice(*off["link_angles"])
        self._i_heading = off["heading"][0]
        self._i_theta_d = off["theta_d"][0] if "theta_d" in off else None
        self._sig_offsets = off
        self._contact_cols = {name: slice(*off[name]) for name in _signals.CONTACT_SIGNALS if name in off}
        # each signal entity: its columns; the columns drawn on another's branch: (position, reference)
        self._entities = []
        for e in entity_columns(n, layout):
            branch = []
            for name in e.signals:
                if name in SAME_BRANCH and SAME_BRANCH[name] in off:
                    lo, hi = off[name]
                    pos = int(np.flatnonzero(e.columns == lo)[0])
                    branch.append((slice(pos, pos + hi - lo), slice(*off[SAME_BRANCH[name]])))
            self._entities.append((e.entity, e.columns, tuple(branch)))
        self._derived = [(entity, slice(*off[a]), slice(*off[b]))
                         for entity, (_, a, b) in derived_entities(layout).items()]
        b = self.block_size
        g_cap = b // self.geometry_every + 1     # most geometry rows among b consecutive rows
        self._rows = np.empty((b, self.width))
        self._g_rows = np.empty((g_cap, self.width))
        self._n = 0            # rows in the buffer
        self._g = 0            # geometry rows in the buffer
        self._count = 0        # rows appended since the start
        self._first_t = _NAN
        self._last_t = -math.inf
        self._closed = False
        self._closing = False
        self._outcome_logged = False
        self.blocks_sent = 0
        self._last_flush = self._last_sync = time.monotonic()
        self._offset_cache: dict[tuple[int, int], np.ndarray] = {}

        if blueprint is None:
            blueprint = default_blueprint(self._path_xyz, snake_length=2.0 * self.half_length * n)
        self.blueprint = blueprint
        self.file: RecordingFile | None = None
        self.path = None if save is None else Path(save)
        self._rec = recording if recording is not None else rr.RecordingStream(
            application_id, recording_id=str(uuid.uuid4()))
        self._has_grpc = False
        self._owns_sinks = False
        if save is not None:
            self.file = RecordingFile(save)     # may raise RecordingBusy: nothing written yet
        try:
            self._connect_sinks(spawn, connect, viewer_port)
            if recording_name:
                self._rec.send_recording_name(str(recording_name))
            self._log_static()
            if parameters is not None:
                self.log_parameters(parameters)
            if self.file is not None and self.file.earlier_partials:
                names = ", ".join(p.name for p in self.file.earlier_partials)
                warnings.warn(f"{self.path}: partial recordings of earlier runs that did not end are "
                              f"beside it ({names}); recover one with `python -m snake_mj.rrd recover "
                              f"{self.path}`", RuntimeWarning, stacklevel=2)
        except BaseException:
            self._disconnect()
            if self.file is not None:
                self.file.commit()
            raise

    @classmethod
    def for_scenario(cls, scenario, **kwargs) -> Recorder:
        """A recorder for a run of ``scenario`` (a ``snake_mj.scenario.Scenario``): its robot, enough of its
        path, and its parameters in ``run/parameters``. ``kwargs`` go to ``Recorder`` (``save``, ``spawn``,
        ``recording_name``, ``blueprint``, ``geometry_every``, ...)."""
        params = scenario.params()
        scene = scene_polylines(scenario)
        kwargs.setdefault("path_polyline", scene[0])
        if kwargs.get("blueprint") is None:
            kwargs["blueprint"] = default_blueprint(scene, snake_length=2.0 * params.link_half_length *
                                                    params.n_links)
        kwargs.setdefault("parameters", scenario.flat())
        if getattr(scenario, "obstacles", None):
            kwargs.setdefault("obstacles", scenario.obstacles)
        rec = cls(params.n_links, params.link_half_length, params.link_radius, **kwargs)
        parts = ", ".join(f"{kind} {getattr(scenario, kind).describe()}"
                          for kind in ("path", "guidance", "heading", "gait"))
        rec.log_event(f"run started: N = {params.n_links}, {scenario.duration:g} s, control period "
                      f"{scenario.control_period:g} s; {parts}", "INFO", 0.0)
        return rec

    # --- setup -----------------------------------------------------------------------------------

    def _connect_sinks(self, spawn: bool, connect: str | None, port: int) -> None:
        rec = self._rec
        if self.file is None and not spawn and connect is None:
            rec.send_blueprint(self.blueprint, make_active=False, make_default=True)
            return
        sinks: list = []
        if self.file is not None:
            sinks.append(rr.FileSink(str(self.file.partial)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        if spawn:
            port = check_int("viewer_port", port, 1)
            if not port_open(port):
                rr.spawn(port=port, connect=False, executable_path=_rerun_executable(), recording=rec)
            if port_open(port, timeout_s=2.0):
                url = f"rerun+http://127.0.0.1:{port}/proxy"
                if url != connect:
                    sinks.append(rr.GrpcSink(url))
            elif not sinks:
                raise RuntimeError(f"spawn=True: no Rerun viewer is listening on port {port} (is there a "
                                   "display?) and no file was asked for; pass save= to record anyway")
            else:
                warnings.warn(f"spawn=True: no Rerun viewer is listening on port {port}; recording to "
                              f"{self.path} only", RuntimeWarning, stacklevel=4)
        self._has_grpc = any(isinstance(s, rr.GrpcSink) for s in sinks)
        rec.set_sinks(*sinks, default_blueprint=self.blueprint)
        self._owns_sinks = True

    def _log_static(self) -> None:
        rec = self._rec
        n = self.n_links
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for entity, names, colors in self._series_styles():
            widths = [1.0 if entity.endswith("q_ref") else 1.5] * len(names)
            rec.log(entity, rr.SeriesLines(names=names, colors=colors, widths=widths), static=True)
        # Link dimensions and colours do not change: log them once, only poses are temporal.
        link_colors = [_lighter(_BLUE, 0.6 * (n - 1 - i) / max(n - 1, 1)) for i in range(n)]
        link_colors[-1] = _ORANGE                              # the head, link N
        rec.log(SNAKE, rr.Capsules3D(lengths=np.full(n, 2.0 * self.half_length, dtype=np.float32),
                                     radii=np.full(n, self.radius, dtype=np.float32),
                                     colors=link_colors), static=True)
        # Line widths and point sizes in UI points (negative radii): visible at any zoom.
        rec.log(CM_TRAIL, rr.Points3D.from_fields(radii=[-1.5], colors=[_RED]), static=True)
        # the arrows start just above the capsules, so that they are not hidden under the body
        rec.log(FOLLOW_ARROWS, rr.Arrows3D.from_fields(origins=[(0.0, 0.0, 1.5 * self.radius)] * 2,
                                                       colors=[_GREEN, _BLUE], radii=[-1.5]), static=True)
        lo, hi = scene_box([self._path_xyz])
        rec.log(GRID, rr.LineStrips3D(ground_grid(lo, hi), colors=[(225, 225, 225)], radii=[-0.5]),
                static=True)
        if self._path_xyz is not None:
            rec.log(PATH, rr.LineStrips3D([self._path_xyz], colors=[(20, 20, 20)], radii=[-1.0]), static=True)
        if self.obstacles is not None:
            self._log_obstacles()
        rec.log(RUN_STATUS, rr.TextDocument(
            "### Status: running\n\nThis recording was still being written when it was last saved: the run "
            "did not end cleanly (the process was killed or the machine stopped). It holds the run up to "
            "the last sample shown.", media_type=rr.MediaType.MARKDOWN), static=True)

    def _log_obstacles(self) -> None:
        """The obstacles as static capsules: pegs upright through the plane, walls lying in it."""
        caps, k = self.obstacles.capsules, self.obstacles.n_pegs
        h = self.obstacles.peg_height
        pegs, walls = caps[:k], caps[k:]
        translations = np.zeros((len(caps), 3), dtype=np.float32)
        quaternions = np.zeros((len(caps), 4), dtype=np.float32)
        lengths = np.empty(len(caps), dtype=np.float32)
        translations[:k, :2], translations[:k, 2] = pegs[:, :2], -h
        quaternions[:k, 3] = 1.0
        lengths[:k] = 2 * h
        if len(walls):
            d = walls[:, 2:4] - walls[:, 0:2]
            half = 0.5 * np.hypot(d[:, 0], d[:, 1])
            t, q = capsule_poses(0.5 * (walls[:, 0:2] + walls[:, 2:4]), np.arctan2(d[:, 1], d[:, 0]), half)
            translations[k:], quaternions[k:], lengths[k:] = t, q, 2 * half
        self._rec.log(OBSTACLES, rr.Capsules3D(lengths=lengths, radii=caps[:, 4].astype(np.float32),
                                               translations=translations, quaternions=quaternions,
                                               colors=[(120, 120, 130)]), static=True)
        self._rec.log(CONTACTS, rr.Arrows3D.from_fields(colors=[_RED], radii=[-1.5]), static=True)

    def _send_contacts(self, rows: np.ndarray, times) -> None:
        """Per geometry row, an arrow for each touching link: its total contact force, from its
        strongest contact's point, just above the body."""
        c = self._contact_cols
        normal = rows[:, c["contact_normal"]]
        touching = (normal > 0) & np.isfinite(normal)
        counts = touching.sum(axis=1)
        origins = np.zeros((int(counts.sum()), 3), dtype=np.float32)
        vectors = np.zeros_like(origins)
        origins[:, 0] = rows[:, c["contact_point_x"]][touching]
        origins[:, 1] = rows[:, c["contact_point_y"]][touching]
        origins[:, 2] = 1.5 * self.radius
        vectors[:, 0] = CONTACT_SCALE * rows[:, c["contact_force_x"]][touching]
        vectors[:, 1] = CONTACT_SCALE * rows[:, c["contact_force_y"]][touching]
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._rec.send_columns(CONTACTS, indexes=times, columns=[
            rr.ComponentColumn(rr.Arrows3D.descriptor_origins(), rr.components.Position3DBatch(origins),
                               offsets=offsets),
            rr.ComponentColumn(self._D_VECTORS, rr.components.Vector3DBatch(vectors), offsets=offsets),
        ], strict=True)

    def _series_styles(self):
        """(entity, series names, colours) of every signal entity, the derived ones included."""
        n = self.n_links
        joint = [_PALETTE[i % len(_PALETTE)] for i in range(n)]
        layout = _signals.SIGNALS
        out = []
        for e in entity_columns(n, layout):
            colors, wide = [], 0
            for name in e.signals:
                s = layout[name]
                k = s.size(n)
                if s.width in ("J", "N", "JJ"):
                    base = joint[:k] if s.width != "JJ" else [_PALETTE[i % 10] for i in range(k)]
                    colors += [_lighter(c) for c in base] if wide else base
                    wide += 1
                else:
                    own = _SIGNAL_COLORS.get(name, ())
                    colors += [own[i] if i < len(own) else _PALETTE[(len(colors) + i) % 10] for i in range(k)]
            out.append((e.entity, list(e.labels), colors))
        for entity, (pattern, a, _) in derived_entities(layout).items():
            k = layout[a].size(n)
            out.append((entity, [pattern.format(i=i) for i in range(1, k + 1)], joint[:k]))
        return out

    # --- appending -------------------------------------------------------------------------------

    def append(self, t, **values) -> None:
        """Record one sample given by signal name (``snake_mj.signals.SIGNALS``): ``cm=(2,)``,
        ``heading=``, ``joint_angles=(N-1,)``, ``link_angles=(N,)``, ``torques=``, ``q_ref=``, ``phi0=``,
        ``theta_d=``, ... A signal not given (or None) is NaN. The snake is drawn from ``cm`` and
        ``link_angles``.

        Raises:
            ValueError: an unknown name, a value of the wrong shape (the message names it and the
                expected shape), or t not finite or decreasing.
            RuntimeError: the recorder is closed.
        """
        row = np.full(self.width, _NAN)
        row[self._i_t] = _scalar("t", t)
        layout = _signals.SIGNALS
        for name, value in values.items():
            if name not in layout or name == "t":
                raise ValueError(f"{name}: not a signal of snake_mj.signals.SIGNALS "
                                 f"({', '.join(layout.names[1:])})")
            if value is None:
                continue
            lo, hi = self._sig_offsets[name]
            if layout[name].width == "1":
                row[lo] = _scalar(name, value)
            else:
                row[lo:hi] = _array(name, value, (hi - lo,))
        self.append_rows(row[None, :])

    def append_rows(self, rows) -> None:
        """Record K rows of the sample table: ``rows`` (K, W), the columns of ``snake_mj.signals.SIGNALS``
        for N links (``SIGNALS.offsets(N)``). Times (column ``t``) must be finite and not decrease.

        Raises:
            ValueError: wrong shape, or times not finite or decreasing (nothing of the call is kept).
            RuntimeError: the recorder is closed.
        """
        if self._closed:
            raise RuntimeError("Recorder is closed")
        if rows.__class__ is not np.ndarray or rows.dtype != np.float64:
            rows = _array("rows", rows, None)
        if rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"rows: expected shape (K, {self.width}) for N = {self.n_links}, got shape "
                             f"{rows.shape}")
        k = rows.shape[0]
        if k == 0:
            return
        t = rows[:, self._i_t]
        if not np.isfinite(t).all():
            raise ValueError("t: expected finite times")
        if t[0] < self._last_t or (k > 1 and bool((t[1:] < t[:-1]).any())):
            raise ValueError(f"t: times must not decrease (got t = {t[0]} after t = {self._last_t})")
        self._take(rows, t)

    def _take(self, rows: np.ndarray, t: np.ndarray) -> None:
        if self._count == 0:
            self._first_t = float(t[0])
        k, done, every = rows.shape[0], 0, self.geometry_every
        while done < k:
            m = min(k - done, self.block_size - self._n)
            self._rows[self._n:self._n + m] = rows[done:done + m]
            first = (-self._count) % every                      # first geometry row in this piece
            sel = np.arange(done + first, done + m, every)
            self._g_rows[self._g:self._g + sel.size] = rows[sel]
            self._g += sel.size
            self._n += m
            self._count += m
            done += m
            if self._n == self.block_size:
                self._send_block()
        self._last_t = float(t[-1])
        now = time.monotonic()
        if self.file is not None and not self._has_grpc and now - self._last_flush >= self.flush_every_s:
            self._send_block()
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            self._last_flush = now
            if now - self._last_sync >= max(SYNC_S, self.flush_every_s):
                self.file.sync()
                self._last_sync = now

    # --- what the run says about itself ------------------------------------------------------------

    @property
    def last_time(self) -> float:
        """The time of the last row appended [s] (0 before the first)."""
        return self._last_t if self._count else 0.0

    def log_event(self, text: str, level: str = "INFO", t: float | None = None) -> None:
        """A line in ``run/log`` at simulated time ``t`` (default: the last row's), with a marker on the
        timeline. ``level``: "INFO", "WARN", "ERROR", ... (Rerun's TextLogLevel)."""
        if self._closed:
            return
        t = self.last_time if t is None else float(t)
        if not math.isfinite(t):
            t = self.last_time
        self._rec.send_columns(RUN_LOG, indexes=[_time_column(np.array([t]))],
                               columns=rr.TextLog.columns(text=[str(text)], level=[level]))

    def log_parameters(self, parameters) -> None:
        """The run's parameters in ``run/parameters`` (static): a mapping (a table of key, value) or
        Markdown text."""
        if self._closed:
            return
        text = parameters if isinstance(parameters, str) else parameters_markdown(parameters)
        self._rec.log(RUN_PARAMETERS, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def log_outcome(self, traj, summary: dict | None = None, explanation: str = "") -> None:
        """How the run ended, from its ``Trajectory``: a line in ``run/log`` at the last simulated instant
        (INFO completed, WARN interrupted, ERROR stopped, with the cause and its numbers) and the
        ``run/status`` document (status, cause, the numbers of ``traj.details``, ``explanation``, and the
        ``summary`` mapping, e.g. the command line's summary)."""
        if self._closed:
            return
        last = float(traj.t[-1]) if len(traj) else 0.0
        t_end = float(traj.details.get("t", last))          # a stop's own time, else the last sample's
        level = _LEVELS.get(traj.status, "ERROR")
        self.log_event(outcome_text(traj.status, traj.message, traj.details, t_end), level, t_end)
        doc = outcome_markdown(traj.status, traj.message, traj.details, t_end, summary, explanation)
        self._rec.log(RUN_STATUS, rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True)
        self._outcome_logged = True

    @contextlib.contextmanager
    def capture_warnings(self):
        """Within the block, every warning shown is also written to ``run/log`` (level WARN) at the
        simulated time of the last row; it is still shown as usual."""
        original = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            self.log_event(f"{category.__name__}: {message}", "WARN")
            original(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        try:
            yield self
        finally:
            if warnings.showwarning is show:
                warnings.showwarning = original

    # --- sending ---------------------------------------------------------------------------------

    def _send_block(self) -> None:
        """Send the buffered rows (one send_columns per entity) and empty the buffers."""
        n, g = self._n, self._g
        if n == 0 and g == 0:
            return
        self._n = self._g = 0        # the buffers are free again even if a send below fails
        if n:
            rows = self._rows[:n]
            times = [_time_column(rows[:, self._i_t])]
            for entity, cols, branch in self._entities:
                values = rows[:, cols]
                for pos, ref in branch:
                    values[:, pos] = same_branch(values[:, pos], rows[:, ref])
                self._send_scalars(entity, times, values)
            for entity, a, b in self._derived:
                self._send_scalars(entity, times, rows[:, a] - rows[:, b])
        if g:
            self._send_geometry(self._g_rows[:g])
        self.blocks_sent += 1

    # Columns are built from component batches with precomputed offsets (rr.ComponentColumn): the
    # same data as Archetype.columns(...).partition(...), at half its Python cost.
    _D_SCALARS = rr.Scalars.descriptor_scalars()
    _D_TRANSLATIONS = rr.Capsules3D.descriptor_translations()
    _D_QUATERNIONS = rr.Capsules3D.descriptor_quaternions()
    _D_POSITIONS = rr.Points3D.descriptor_positions()
    _D_FRAME = rr.Transform3D.descriptor_translation()
    _D_VECTORS = rr.Arrows3D.descriptor_vectors()

    def _offsets(self, rows: int, width: int) -> np.ndarray:
        key = (rows, width)
        off = self._offset_cache.get(key)
        if off is None:
            off = np.arange(0, (rows + 1) * width, width, dtype=np.int32)
            if len(self._offset_cache) < 16:
                self._offset_cache[key] = off
        return off

    def _send_scalars(self, entity: str, times, values: np.ndarray) -> None:
        rows, width = values.shape
        column = rr.ComponentColumn(self._D_SCALARS, rr.components.ScalarBatch(values.ravel()),
                                    offsets=self._offsets(rows, width))
        self._rec.send_columns(entity, indexes=times, columns=[column], strict=True)

    def _send_geometry(self, rows: np.ndarray) -> None:
        """The snake, the CM trail, the follow frame and its arrows of the geometry rows whose cm and
        link angles are finite."""
        cm, theta = rows[:, self._cm], rows[:, self._theta]
        ok = np.isfinite(cm).all(axis=1) & np.isfinite(theta).all(axis=1)
        if not ok.any():
            return
        rows, cm, theta = rows[ok], cm[ok], theta[ok]
        g, n = rows.shape[0], self.n_links
        times = [_time_column(rows[:, self._i_t])]
        translations, quaternions = capsule_poses(link_positions(cm, theta, self.half_length), theta,
                                                  self.half_length)
        off = self._offsets(g, n)
        self._rec.send_columns(SNAKE, indexes=times, columns=[
            rr.ComponentColumn(self._D_TRANSLATIONS, rr.components.Translation3DBatch(
                translations.reshape(-1, 3)), offsets=off),
            rr.ComponentColumn(self._D_QUATERNIONS, rr.components.RotationQuatBatch(
                quaternions.reshape(-1, 4)), offsets=off),
        ], strict=True)
        centre = np.zeros((g, 3), dtype=np.float32)
        centre[:, :2] = cm
        one = self._offsets(g, 1)
        self._rec.send_columns(CM_TRAIL, indexes=times, columns=[
            rr.ComponentColumn(self._D_POSITIONS, rr.components.Position3DBatch(centre), offsets=one)],
            strict=True)
        self._rec.send_columns(FOLLOW, indexes=times, columns=[
            rr.ComponentColumn(self._D_FRAME, rr.components.Translation3DBatch(centre), offsets=one)],
            strict=True)
        # the heading θ̄ and the desired heading θ_d as arrows from the CM, one snake length long
        length = 2.0 * self.half_length * n
        heading = rows[:, self._i_heading]
        desired = rows[:, self._i_theta_d] if self._i_theta_d is not None else np.full(g, _NAN)
        vectors = np.zeros((g, 2, 3), dtype=np.float32)
        for j, angle in enumerate((heading, desired)):
            good = np.isfinite(angle)
            vectors[good, j, 0] = length * np.cos(angle[good])
            vectors[good, j, 1] = length * np.sin(angle[good])
        self._rec.send_columns(FOLLOW_ARROWS, indexes=times, columns=[
            rr.ComponentColumn(self._D_VECTORS, rr.components.Vector3DBatch(vectors.reshape(-1, 3)),
                               offsets=self._offsets(g, 2))], strict=True)
        if self.obstacles is not None and len(self._contact_cols) == len(_signals.CONTACT_SIGNALS):
            self._send_contacts(rows, times)

    # --- flushing and closing --------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def samples(self) -> int:
        """Rows appended since the start."""
        return self._count

    @property
    def recording(self) -> rr.RecordingStream:
        return self._rec

    def flush(self) -> None:
        """Send the buffered rows and flush the stream (the rows reach the file, which is fsync'ed)."""
        if self._closed:
            return
        self._send_block()
        self._flush_stream()
        if self.file is not None:
            self.file.sync()

    def _flush_stream(self) -> None:
        try:
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:           # a gRPC sink that cannot reach its viewer
            if not self._has_grpc:
                raise
            warnings.warn(f"Rerun flush: {exc}", RuntimeWarning, stacklevel=3)

    def _disconnect(self) -> None:
        if self._owns_sinks:
            self._rec.disconnect()            # writes the file's footer

    def close(self) -> None:
        """Send what is buffered, flush, disconnect (writes the footer) and rename the file onto ``save``.

        Idempotent, and safe to call from a signal handler (Python runs handlers in the main thread,
        between two bytecodes): a second call, also one that interrupts the first, returns at once. If
        the handler interrupted an ``append_rows``, the rows of that call may be missing or only partly
        sent; everything appended before it is in the file. After ``close`` the recorder refuses new
        rows (RuntimeError), so a handler that closes the recorder should then end the run (raise or
        exit)."""
        if self._closed or self._closing:
            return
        self._closing = True
        try:
            if not self._outcome_logged:
                self._log_unreported()
            self._send_block()
            self._flush_stream()
        finally:
            self._closed = True
            try:
                self._disconnect()
            finally:
                if self.file is not None:
                    self.file.commit()

    def discard(self) -> None:
        """Close without keeping anything: the sinks are disconnected and the partial file removed, so
        that a file already at ``save`` (an earlier run's) stays as it was. For a run that failed before
        its first sample; idempotent, and nothing happens after ``close``."""
        if self._closed or self._closing:
            return
        self._closing = True
        try:
            with contextlib.suppress(Exception):
                self._disconnect()
        finally:
            self._closed = True
            if self.file is not None:
                self.file.discard()

    def _log_unreported(self) -> None:
        if self._count:
            span = f"{self._count} samples from t = {self._first_t:.4f} s to t = {self._last_t:.4f} s"
        else:
            span = "no samples"
        self._rec.log(RUN_STATUS, rr.TextDocument(
            f"### Status: not reported\n\nThe recorder was closed with {span}; whoever ran it did not "
            "report how the run ended (`Recorder.log_outcome`).", media_type=rr.MediaType.MARKDOWN),
            static=True)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return (f"Recorder(n_links={self.n_links}, path={str(self.path) if self.path else None!r}, "
                f"samples={self._count}, {state})")


def _time_column(t: np.ndarray) -> rr.TimeColumn:
    # Round to ns ourselves: rerun truncates float seconds (1.001 s -> 1000999999 ns).
    return rr.TimeColumn(TIMELINE, duration=np.rint(np.asarray(t, float) * 1e9).astype("timedelta64[ns]"))


def _scalar(name: str, x) -> float:
    if isinstance(x, float):
        return x
    if np.ndim(x) != 0:
        raise ValueError(f"{name}: expected a scalar (shape ()), got shape {np.shape(x)}")
    try:
        return float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real number, got {x!r}") from None


def _array(name: str, x, shape: tuple[int, ...] | None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a numeric array" + (f" of shape {shape}" if shape else "")) from None
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got shape {a.shape}")
    return a


def _rerun_executable() -> str | None:
    from snake_mj.rrd import rerun_executable      # late: rrd imports this package
    try:
        return rerun_executable()
    except FileNotFoundError:
        return None
