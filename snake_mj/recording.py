"""Record a simulation run to Rerun (``.rrd`` file and/or a live viewer).

The simulation loop hands one sample per control step to :class:`Recorder`. The recorder copies it into
preallocated numpy buffers (a few µs) and, every ``block_size`` samples, sends the whole block with
``RecordingStream.send_columns`` (one call per entity). Memory therefore stays bounded however long the
run is, a file grows while the run goes on, and a live viewer follows it block by block. Nothing is
logged per sample with ``rr.log``; only static metadata (series names and colours, the path, the link
dimensions) is logged once.

The recording contract (entity paths, archetypes, units, rates, the default blueprint) is documented in
``docs/recording.md``; the constants of this module are its single source in code. Read a file back
without a viewer with :mod:`snake_mj.rrd`.

Numbering follows the paper (Sec. 2): links 1..N, link 1 the tail, link N the head; joint i (q_i, τ_i)
sits between link i and link i+1, i = 1..N-1.

Example::

    with Recorder(4, 0.14, 0.02, path_polyline=path_xy, save="run.rrd") as rec:
        for k in range(n_steps):
            ...
            rec.append(t, cm=p, heading=theta_bar, theta_d=theta_d, heading_error=theta_d - theta_bar,
                       cross_track=e, q=q, q_ref=q_ref, phi0=phi0, torque=tau,
                       link_cm=xy, link_angle=theta)
    # the file is complete (footer written) even if the loop raised.
"""

from __future__ import annotations

import math
import os
import socket
import time
import warnings
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from snake_mj.params import check_int, check_positive

__all__ = [
    "TIMELINE",
    "CM", "HEADING", "HEADING_ERROR", "CROSS_TRACK", "JOINT_Q", "JOINT_Q_REF", "JOINT_ERROR", "PHI0",
    "TORQUE", "WORLD", "SNAKE", "PATH", "CM_TRAIL", "SIGNAL_ENTITIES",
    "Recorder", "capsule_poses", "default_blueprint", "series_names",
]

# --- The contract (see docs/recording.md) --------------------------------------------------------
TIMELINE = "sim_time"                           # duration timeline, simulated time [s] (1 ns resolution)

CM = "signals/cm"                               # [p_x, p_y] [m] (eq. 5)
HEADING = "signals/heading"                     # [θ̄, θ_d] [rad] (eq. 2)
HEADING_ERROR = "signals/heading_error"         # [θ̃] [rad], as given by the controller
CROSS_TRACK = "signals/cross_track"             # [e] [m], as given by the guidance
JOINT_Q = "signals/joints/q"                    # [q_1 .. q_{N-1}] [rad] (eq. 1)
JOINT_Q_REF = "signals/joints/q_ref"            # [q_ref,1 .. q_ref,N-1] [rad]
JOINT_ERROR = "signals/joints/error"            # [q̃_1 .. q̃_{N-1}] = q_ref - q [rad] (computed here)
PHI0 = "signals/phi0"                           # [φ0] [rad], the gait's offset
TORQUE = "signals/torque"                       # [τ_1 .. τ_{N-1}] [N m]

WORLD = "world"                                 # z up, metres
SNAKE = "world/snake"                           # Capsules3D, one per link, tail first
PATH = "world/path"                             # static LineStrips3D at z = 0
CM_TRAIL = "world/cm"                           # Points3D, one point per geometry sample

SIGNAL_ENTITIES = (CM, HEADING, HEADING_ERROR, CROSS_TRACK, JOINT_Q, JOINT_Q_REF, JOINT_ERROR, PHI0,
                   TORQUE)

AUTO_FLUSH_S = 1.0                              # flush a file sink at most this often while running [s]
FLUSH_TIMEOUT_S = 10.0                          # longest wait for a sink in flush()/close() [s]
DEFAULT_VIEWER_PORT = 9876                      # port of a viewer started with spawn=True

_NAN = math.nan
_NDARRAY = np.ndarray
_SHAPE_2 = (2,)
_SQRT_HALF = math.sqrt(0.5)

# Colours (RGB). Fig. 4 of the paper draws θ̄ green and θ_d blue; Fig. 6 the CM blue.
_BLUE = (31, 119, 180)
_ORANGE = (255, 127, 14)
_GREEN = (44, 160, 44)
_RED = (214, 39, 40)
_PURPLE = (148, 103, 189)
_GREY = (90, 90, 90)
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def _lighter(rgb, amount: float = 0.55):
    return tuple(int(round(c + (255 - c) * amount)) for c in rgb)


def series_names(n_links: int) -> dict[str, list[str]]:
    """The names of the scalar series of each signal entity, in column order, for N = ``n_links``."""
    j = range(1, n_links)
    return {
        CM: ["p_x", "p_y"],
        HEADING: ["θ̄", "θ_d"],
        HEADING_ERROR: ["θ̃"],
        CROSS_TRACK: ["e"],
        JOINT_Q: [f"q_{i}" for i in j],
        JOINT_Q_REF: [f"q_ref_{i}" for i in j],
        JOINT_ERROR: [f"q̃_{i}" for i in j],
        PHI0: ["φ0"],
        TORQUE: [f"τ_{i}" for i in j],
    }


def _series_colors(n_links: int) -> dict[str, list[tuple[int, int, int]]]:
    joint = [_PALETTE[i % len(_PALETTE)] for i in range(n_links - 1)]
    return {
        CM: [_BLUE, _ORANGE],
        HEADING: [_GREEN, _BLUE],
        HEADING_ERROR: [_RED],
        CROSS_TRACK: [_PURPLE],
        JOINT_Q: joint,
        JOINT_Q_REF: [_lighter(c) for c in joint],
        JOINT_ERROR: joint,
        PHI0: [_GREY],
        TORQUE: joint,
    }


def capsule_poses(link_cm, link_angle, half_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Translations and xyzw quaternions that draw link i as a Rerun capsule.

    A Rerun capsule runs along its local +z from its translation. Link i (CM (x_i, y_i), angle θ_i,
    half-length l) is drawn from its rear end r_i - l e(θ_i), e(a) = (cos a, sin a), with its local +z
    turned onto (cos θ_i, sin θ_i, 0): a rotation of π/2 about the unit axis (-sin θ_i, cos θ_i, 0), i.e.
    q = (-sin θ_i / √2, cos θ_i / √2, 0, 1 / √2) in Rerun's xyzw order. Broadcasts over leading axes.

    Args:
        link_cm: (..., N, 2) link CMs [m].
        link_angle: (..., N) absolute link angles [rad].
        half_length: l [m].

    Returns:
        translations (..., N, 3) [m] at z = 0, quaternions (..., N, 4) float32 xyzw.
    """
    link_cm = np.asarray(link_cm, dtype=float)
    link_angle = np.asarray(link_angle, dtype=float)
    c = np.cos(link_angle)
    s = np.sin(link_angle)
    translations = np.zeros(link_angle.shape + (3,), dtype=np.float32)
    translations[..., 0] = link_cm[..., 0] - half_length * c
    translations[..., 1] = link_cm[..., 1] - half_length * s
    quaternions = np.empty(link_angle.shape + (4,), dtype=np.float32)
    quaternions[..., 0] = -_SQRT_HALF * s
    quaternions[..., 1] = _SQRT_HALF * c
    quaternions[..., 2] = 0.0
    quaternions[..., 3] = _SQRT_HALF
    return translations, quaternions


def _check_polyline(path_polyline) -> np.ndarray | None:
    if path_polyline is None:
        return None
    try:
        poly = np.asarray(path_polyline, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("path_polyline: expected a numeric array of shape (M, 2) or (M, 3)") from None
    if poly.ndim != 2 or poly.shape[1] not in (2, 3) or poly.shape[0] < 2:
        raise ValueError("path_polyline: expected shape (M, 2) or (M, 3) with M >= 2, "
                         f"got shape {poly.shape}")
    if not np.all(np.isfinite(poly)):
        raise ValueError("path_polyline: expected finite numbers")
    xyz = np.zeros((poly.shape[0], 3))
    xyz[:, :2] = poly[:, :2]               # the path lies in the ground plane z = 0
    return xyz


def _top_view(path_xyz: np.ndarray | None) -> rrb.archetypes.EyeControls3D:
    """A camera above the path's bounding box, looking straight down, +y up on screen."""
    if path_xyz is None:
        centre = np.zeros(2)
        extent = 2.0
    else:
        lo, hi = path_xyz[:, :2].min(axis=0), path_xyz[:, :2].max(axis=0)
        centre = 0.5 * (lo + hi)
        extent = float(max(hi - lo))
    height = max(1.5, 1.2 * extent + 0.5)
    return rrb.archetypes.EyeControls3D(
        kind=rrb.components.Eye3DKind.Orbital,
        position=(float(centre[0]), float(centre[1]), height),
        look_target=(float(centre[0]), float(centre[1]), 0.0),
        eye_up=(0.0, 1.0, 0.0),
    )


def default_blueprint(n_links: int, path_polyline=None) -> rrb.Blueprint:
    """The layout stored in every file: a top view of ``world`` and one plot per figure of the paper.

    Left: the 3D view of ``world`` seen from above (snake capsules at the time cursor, the whole path,
    the CM trail from the start up to the cursor), with φ0 and τ plots under it. Right, two columns:
    Fig. 3 joints q and q_ref (up) and the joint tracking errors q̃ = q_ref - q (down); Fig. 4 heading θ̄
    vs θ_d; Fig. 5 heading error θ̃; Fig. 6 CM position (p_x, p_y) and the cross-track error e.
    """
    n_links = check_int("n_links", n_links, 2)
    path_xyz = _check_polyline(path_polyline)
    trail_range = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                        end=rrb.TimeRangeBoundary.cursor_relative())
    world = rrb.Spatial3DView(
        origin=WORLD, name="World (top view)", eye_controls=_top_view(path_xyz),
        overrides={CM_TRAIL: trail_range},
    )

    def plot(name: str, *entities: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin="/", contents=[f"+ /{e}" for e in entities], name=name)

    figures = rrb.Grid(
        plot("Fig. 3 joints q, q_ref [rad]", JOINT_Q, JOINT_Q_REF),
        plot("Fig. 3 joint errors q̃ = q_ref − q [rad]", JOINT_ERROR),
        plot("Fig. 4 heading θ̄, θ_d [rad]", HEADING),
        plot("Fig. 5 heading error θ̃ [rad]", HEADING_ERROR),
        plot("Fig. 6 CM p_x, p_y [m]", CM),
        plot("Fig. 6 cross-track error e [m]", CROSS_TRACK),
        grid_columns=2,
        name="Paper figures",
    )
    left = rrb.Vertical(
        world,
        rrb.Horizontal(plot("Offset φ0 [rad]", PHI0), plot("Joint torques τ [N m]", TORQUE)),
        row_shares=[2.0, 1.0],
    )
    return rrb.Blueprint(rrb.Horizontal(left, figures, column_shares=[1.0, 1.2]))


def _rerun_executable() -> str | None:
    from snake_mj.rrd import rerun_executable      # late: rrd imports this module
    try:
        return rerun_executable()
    except FileNotFoundError:
        return None


def _port_open(port: int, timeout_s: float = 0.5) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
            return True
    except OSError:
        return False


# --- argument checks (cheap: they run once per sample) --------------------------------------------

def _as_scalar(name: str, x, optional: bool) -> float:
    if isinstance(x, float):
        return x
    if x is None and optional:
        return _NAN
    if np.ndim(x) != 0:
        raise ValueError(f"{name}: expected a scalar (shape ()), got shape {np.shape(x)}")
    try:
        return float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real number, got {x!r}") from None


def _is_nan(x) -> bool:
    """x is a scalar NaN (how a controller may say "not defined")."""
    return isinstance(x, float) and x != x


def _as_array(name: str, x, shape: tuple[int, ...]) -> np.ndarray:
    if x.__class__ is not np.ndarray:
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected a numeric array of shape {shape}") from None
    if x.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got shape {x.shape}")
    return x


class Recorder:
    """Buffers samples of a run and streams them to Rerun in blocks (see ``docs/recording.md``).

    Args:
        n_links: N (>= 2).
        half_length: l, half the length of a link [m].
        radius: capsule radius for display [m].
        path_polyline: (M, 2) or (M, 3) points of the desired path [m], logged once as the static line
            strip ``world/path`` at z = 0; None logs no path.
        save: write an ``.rrd`` file here (with the default blueprint inside).
        spawn: start a Rerun viewer (on ``viewer_port``) and stream to it. With ``save`` as well, both
            sinks receive everything (``RecordingStream.set_sinks(FileSink, GrpcSink)``). If no viewer
            can be started (no display), a warning is issued and only the file is written; with no file,
            RuntimeError.
        application_id: Rerun application id (a viewer applies the stored blueprint per application).
        recording: an explicit RecordingStream to use (never the global one is used). If neither ``save``,
            ``spawn`` nor ``connect`` is given, its existing sinks are kept and the blueprint is sent to
            it; otherwise its sinks are replaced by the ones asked for.
        geometry_every: send ``world/snake`` and ``world/cm`` for every ``geometry_every``-th sample only
            (samples 0, g, 2g, ... counted from the first); signals go out for every sample.
        block_size: samples buffered before a block is sent.
        connect: gRPC URL of a running viewer or proxy (``rerun+http://host:port/proxy``) to stream to,
            alone or together with ``save``.
        viewer_port: port of the viewer started by ``spawn``.

    Optional signals (``theta_d``, ``heading_error``, ``cross_track``, ``phi0``, ``q_ref``) may be None or
    NaN when a controller does not define them: they are recorded as NaN, in the same rows as the other
    signals. ``signals/joints/error`` = q_ref - q is computed by the recorder and is NaN where q_ref is.

    Always close the recorder (use it as a context manager): ``close()`` sends what is buffered and
    writes the file's footer; without it the file lacks its footer and ``rerun rrd verify`` fails
    (``snake_mj.rrd.repair`` can fix such a file). An exception inside the ``with`` block still closes
    the file with every sample appended so far.
    """

    def __init__(self, n_links: int, half_length: float, radius: float, *,
                 path_polyline: np.ndarray | None,
                 save: str | os.PathLike | None = None, spawn: bool = False,
                 application_id: str = "snake_mj",
                 recording: rr.RecordingStream | None = None, geometry_every: int = 10,
                 block_size: int = 1000, connect: str | None = None,
                 viewer_port: int = DEFAULT_VIEWER_PORT):
        self.n_links = n = check_int("n_links", n_links, 2)
        self.half_length = check_positive("half_length", half_length)
        self.radius = check_positive("radius", radius)
        self.geometry_every = check_int("geometry_every", geometry_every, 1)
        self.block_size = check_int("block_size", block_size, 1)
        self._path_xyz = _check_polyline(path_polyline)
        if recording is None and save is None and not spawn and connect is None:
            raise ValueError("Recorder needs somewhere to send data: give save=, spawn=True, connect= "
                             "or recording=")
        self.path = None if save is None else Path(save)

        j = n - 1
        self.n_joints = j
        # One row of the signal buffer: [p_x p_y | θ̄ θ_d | θ̃ | e | φ0 | q (j) | q_ref (j) | τ (j)].
        self._i_q, self._i_qref, self._i_tau = 7, 7 + j, 7 + 2 * j
        width = 7 + 3 * j
        self._columns = {
            CM: slice(0, 2), HEADING: slice(2, 4), HEADING_ERROR: slice(4, 5), CROSS_TRACK: slice(5, 6),
            PHI0: slice(6, 7), JOINT_Q: slice(7, 7 + j), JOINT_Q_REF: slice(7 + j, 7 + 2 * j),
            TORQUE: slice(7 + 2 * j, 7 + 3 * j),
        }
        self._shape_q = (j,)
        self._shape_link_cm = (n, 2)
        self._shape_link_angle = (n,)
        b = self.block_size
        g_cap = b // self.geometry_every + 1   # most geometry samples among b consecutive samples
        self._t = np.empty(b)
        self._sig = np.empty((b, width))
        self._g_t = np.empty(g_cap)
        self._g_cm = np.empty((g_cap, n, 2))
        self._g_angle = np.empty((g_cap, n))
        self._n = 0            # samples in the buffer
        self._g = 0            # geometry samples in the buffer
        self._count = 0        # samples appended since the start
        self._last_t = -math.inf
        self._closed = False
        self.blocks_sent = 0
        self._last_flush = -math.inf
        self._offset_cache: dict[tuple[int, int], np.ndarray] = {}

        self.blueprint = default_blueprint(n, self._path_xyz)
        self._rec = recording if recording is not None else rr.RecordingStream(application_id)
        self._has_grpc = False
        self._owns_sinks = False
        self._connect_sinks(save, spawn, connect, viewer_port)
        try:
            self._log_static()
        except BaseException:
            self._disconnect()
            raise

    # --- setup -----------------------------------------------------------------------------------

    def _connect_sinks(self, save, spawn: bool, connect: str | None, port: int) -> None:
        rec = self._rec
        if save is None and not spawn and connect is None:
            rec.send_blueprint(self.blueprint, make_active=False, make_default=True)
            return
        sinks: list = []
        if save is not None:
            Path(save).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(save)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        if spawn:
            port = check_int("viewer_port", port, 1)
            if not _port_open(port):
                rr.spawn(port=port, connect=False, executable_path=_rerun_executable(), recording=rec)
            if _port_open(port, timeout_s=2.0):
                url = f"rerun+http://127.0.0.1:{port}/proxy"
                if url != connect:
                    sinks.append(rr.GrpcSink(url))
            elif not sinks:
                raise RuntimeError(f"spawn=True: no Rerun viewer is listening on port {port} (is there a "
                                   "display?) and no file was asked for; pass save= to record anyway")
            else:
                warnings.warn(f"spawn=True: no Rerun viewer is listening on port {port}; recording to "
                              f"{save} only", RuntimeWarning, stacklevel=3)
        self._has_grpc = any(isinstance(s, rr.GrpcSink) for s in sinks)
        rec.set_sinks(*sinks, default_blueprint=self.blueprint)
        self._owns_sinks = True

    def _log_static(self) -> None:
        rec = self._rec
        n = self.n_links
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        names = series_names(n)
        colors = _series_colors(n)
        for entity in SIGNAL_ENTITIES:
            width = 1.5 if entity != JOINT_Q_REF else 1.0
            rec.log(entity, rr.SeriesLines(names=names[entity], colors=colors[entity],
                                           widths=[width] * len(names[entity])), static=True)
        # Link dimensions and colours do not change: log them once, only poses are temporal.
        link_colors = [_lighter(_BLUE, 0.6 * (n - 1 - i) / max(n - 1, 1)) for i in range(n)]
        link_colors[-1] = _ORANGE                              # the head, link N
        rec.log(SNAKE, rr.Capsules3D(lengths=np.full(n, 2.0 * self.half_length, dtype=np.float32),
                                     radii=np.full(n, self.radius, dtype=np.float32),
                                     colors=link_colors), static=True)
        rec.log(CM_TRAIL, rr.Points3D.from_fields(radii=[0.5 * self.radius], colors=[_RED]), static=True)
        if self._path_xyz is not None:
            rec.log(PATH, rr.LineStrips3D([self._path_xyz], colors=[(20, 20, 20)],
                                          radii=[0.25 * self.radius]), static=True)

    # --- appending -------------------------------------------------------------------------------

    def append(self, t, *, cm, heading, theta_d, heading_error, cross_track, q, q_ref, phi0, torque,
               link_cm, link_angle) -> None:
        """Record one sample.

        Args:
            t: simulated time [s]; finite, not decreasing from one sample to the next.
            cm: (2,) p = (p_x, p_y) [m].
            heading: θ̄ [rad].
            theta_d: θ_d [rad], or None/NaN.
            heading_error: θ̃ [rad], or None/NaN.
            cross_track: e [m], or None/NaN.
            q: (N-1,) joint angles [rad].
            q_ref: (N-1,) joint references [rad] (may hold NaN), or None / NaN (all NaN).
            phi0: φ0 [rad], or None/NaN.
            torque: (N-1,) joint torques [N m].
            link_cm: (N, 2) link CMs [m], tail first.
            link_angle: (N,) absolute link angles θ_i [rad], tail first.

        Raises:
            ValueError: an argument has the wrong shape (the message names it and the expected shape),
                or t is not finite or decreases.
            RuntimeError: the recorder is closed.
        """
        if self._closed:
            raise RuntimeError("Recorder is closed")
        if not isinstance(t, float):
            t = _as_scalar("t", t, False)
        if t < self._last_t or not math.isfinite(t):
            self._bad_time(t)
        # Fast path: ndarrays of the right shape and Python/numpy floats pass with one test each.
        shape_q = self._shape_q
        if cm.__class__ is not _NDARRAY or cm.shape != _SHAPE_2:
            cm = _as_array("cm", cm, _SHAPE_2)
        if q.__class__ is not _NDARRAY or q.shape != shape_q:
            q = _as_array("q", q, shape_q)
        if torque.__class__ is not _NDARRAY or torque.shape != shape_q:
            torque = _as_array("torque", torque, shape_q)
        if q_ref is not None and (q_ref.__class__ is not _NDARRAY or q_ref.shape != shape_q):
            q_ref = None if _is_nan(q_ref) else _as_array("q_ref", q_ref, shape_q)
        if link_cm.__class__ is not _NDARRAY or link_cm.shape != self._shape_link_cm:
            link_cm = _as_array("link_cm", link_cm, self._shape_link_cm)
        if link_angle.__class__ is not _NDARRAY or link_angle.shape != self._shape_link_angle:
            link_angle = _as_array("link_angle", link_angle, self._shape_link_angle)
        if not isinstance(heading, float):
            heading = _as_scalar("heading", heading, False)
        if not isinstance(theta_d, float):
            theta_d = _as_scalar("theta_d", theta_d, True)
        if not isinstance(heading_error, float):
            heading_error = _as_scalar("heading_error", heading_error, True)
        if not isinstance(cross_track, float):
            cross_track = _as_scalar("cross_track", cross_track, True)
        if not isinstance(phi0, float):
            phi0 = _as_scalar("phi0", phi0, True)
        # Everything is checked: write the row (nothing is written if a check above raised).
        i = self._n
        row = self._sig[i]
        row[0:2] = cm
        row[2] = heading
        row[3] = theta_d
        row[4] = heading_error
        row[5] = cross_track
        row[6] = phi0
        i_q, i_qref, i_tau = self._i_q, self._i_qref, self._i_tau
        row[i_q:i_qref] = q
        row[i_qref:i_tau] = _NAN if q_ref is None else q_ref
        row[i_tau:] = torque
        self._t[i] = t
        self._last_t = t
        count = self._count
        if count % self.geometry_every == 0:
            g = self._g
            self._g_t[g] = t
            self._g_cm[g] = link_cm
            self._g_angle[g] = link_angle
            self._g = g + 1
        self._count = count + 1
        self._n = i + 1
        if i + 1 == self.block_size:
            self._send_block()

    def append_block(self, t, *, cm, heading, theta_d, heading_error, cross_track, q, q_ref, phi0, torque,
                     link_cm, link_angle) -> None:
        """Record K samples at once: the arguments of :meth:`append` with a leading axis of length K.

        Shapes: t (K,), cm (K, 2), heading / theta_d / heading_error / cross_track / phi0 (K,),
        q / q_ref / torque (K, N-1), link_cm (K, N, 2), link_angle (K, N). Optional signals may be None.
        Equivalent to K calls of :meth:`append`.
        """
        if self._closed:
            raise RuntimeError("Recorder is closed")
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t: expected shape (K,), got shape {t.shape}")
        k = t.shape[0]
        if k == 0:
            return
        if not np.all(np.isfinite(t)):
            raise ValueError("t: expected finite times")
        if t[0] < self._last_t or np.any(np.diff(t) < 0):
            raise ValueError(f"t: times must not decrease (last appended t = {self._last_t})")
        j, n = self.n_joints, self.n_links

        def arr(name, x, shape, optional=False):
            if optional and (x is None or _is_nan(x)):          # undefined: NaN in every row
                return np.full((k,) + shape, _NAN)
            return _as_array(name, x, (k,) + shape)

        cols = np.empty((k, self._sig.shape[1]))
        cols[:, 0:2] = arr("cm", cm, (2,))
        cols[:, 2] = arr("heading", heading, ())
        cols[:, 3] = arr("theta_d", theta_d, (), True)
        cols[:, 4] = arr("heading_error", heading_error, (), True)
        cols[:, 5] = arr("cross_track", cross_track, (), True)
        cols[:, 6] = arr("phi0", phi0, (), True)
        cols[:, self._i_q:self._i_qref] = arr("q", q, (j,))
        cols[:, self._i_qref:self._i_tau] = arr("q_ref", q_ref, (j,), True)
        cols[:, self._i_tau:] = arr("torque", torque, (j,))
        link_cm = arr("link_cm", link_cm, (n, 2))
        link_angle = arr("link_angle", link_angle, (n,))

        done = 0
        while done < k:
            m = min(k - done, self.block_size - self._n)
            i = self._n
            self._t[i:i + m] = t[done:done + m]
            self._sig[i:i + m] = cols[done:done + m]
            first = (-self._count) % self.geometry_every          # first geometry sample in this piece
            sel = np.arange(done + first, done + m, self.geometry_every)
            g = self._g
            self._g_t[g:g + sel.size] = t[sel]
            self._g_cm[g:g + sel.size] = link_cm[sel]
            self._g_angle[g:g + sel.size] = link_angle[sel]
            self._g = g + sel.size
            self._n += m
            self._count += m
            done += m
            if self._n == self.block_size:
                self._send_block()
        self._last_t = float(t[-1])

    def _bad_time(self, t: float):
        if not math.isfinite(t):
            raise ValueError(f"t: expected a finite time, got {t}")
        raise ValueError(f"t: times must not decrease, got t = {t} after t = {self._last_t}")

    # --- sending ---------------------------------------------------------------------------------

    @staticmethod
    def _time_column(t: np.ndarray) -> rr.TimeColumn:
        # Round to ns ourselves: rerun truncates float seconds (1.001 s -> 1000999999 ns).
        return rr.TimeColumn(TIMELINE, duration=np.rint(t * 1e9).astype("timedelta64[ns]"))

    def _send_block(self) -> None:
        """Send the buffered samples (one send_columns per entity) and empty the buffers."""
        n, g = self._n, self._g
        if n == 0 and g == 0:
            return
        self._n = self._g = 0        # the buffers are free again even if a send below fails
        if n:
            times = [self._time_column(self._t[:n])]
            sig = self._sig[:n]
            for entity, cols in self._columns.items():
                self._send_scalars(entity, times, sig[:, cols])
            self._send_scalars(JOINT_ERROR, times,
                               sig[:, self._i_qref:self._i_tau] - sig[:, self._i_q:self._i_qref])
        if g:
            self._send_geometry(g)
        self.blocks_sent += 1
        # The sinks write in the background as data arrive; an explicit flush (≈ 0.3 ms) at most every
        # AUTO_FLUSH_S of wall time bounds how much a killed process can lose. Never with a gRPC sink:
        # a slow or vanished viewer would block the run.
        now = time.monotonic()
        if not self._has_grpc and now - self._last_flush >= AUTO_FLUSH_S:
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            self._last_flush = now

    # Columns are built from component batches with precomputed offsets (rr.ComponentColumn): the
    # same data as Archetype.columns(...).partition(...), at half its Python cost.
    _D_SCALARS = rr.Scalars.descriptor_scalars()
    _D_TRANSLATIONS = rr.Capsules3D.descriptor_translations()
    _D_QUATERNIONS = rr.Capsules3D.descriptor_quaternions()
    _D_POSITIONS = rr.Points3D.descriptor_positions()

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

    def _send_geometry(self, g: int) -> None:
        times = [self._time_column(self._g_t[:g])]
        n = self.n_links
        link_cm = self._g_cm[:g]
        translations, quaternions = capsule_poses(link_cm, self._g_angle[:g], self.half_length)
        off = self._offsets(g, n)
        self._rec.send_columns(SNAKE, indexes=times, columns=[
            rr.ComponentColumn(self._D_TRANSLATIONS, rr.components.Translation3DBatch(
                translations.reshape(-1, 3)), offsets=off),
            rr.ComponentColumn(self._D_QUATERNIONS, rr.components.RotationQuatBatch(
                quaternions.reshape(-1, 4)), offsets=off),
        ], strict=True)
        centre = np.zeros((g, 3), dtype=np.float32)
        centre[:, :2] = link_cm.mean(axis=1)                 # p = mean of the link CMs (eq. 5)
        self._rec.send_columns(CM_TRAIL, indexes=times, columns=[
            rr.ComponentColumn(self._D_POSITIONS, rr.components.Position3DBatch(centre),
                               offsets=self._offsets(g, 1)),
        ], strict=True)

    # --- flushing and closing --------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def samples(self) -> int:
        """Samples appended since the start."""
        return self._count

    @property
    def recording(self) -> rr.RecordingStream:
        return self._rec

    def flush(self) -> None:
        """Send the buffered samples and flush the stream (the rows reach the file)."""
        if self._closed:
            return
        self._send_block()
        self._flush_stream()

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
        """Send what is buffered, flush and disconnect (writes the footer). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._send_block()
            self._flush_stream()
        finally:
            self._disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return (f"Recorder(n_links={self.n_links}, path={str(self.path) if self.path else None!r}, "
                f"samples={self._count}, {state})")
