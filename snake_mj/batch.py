"""Many paper scenarios in lockstep: ``mujoco.batch.Batch`` with the controller vectorised over the batch.

``simulate_batch(scenarios, duration)`` steps B snakes at once and returns a ``BatchTrajectory`` whose
arrays are (B, T, ...). It computes what ``Scenario.simulate()`` with ``friction="actuators"`` computes,
snake by snake (``tests/test_batch.py`` checks it to 1e-9), but:

* the physics runs in MuJoCo's batch API: C threads, no Python between the integrator stages. The batch
  refuses Python callbacks, so friction (eqs. 10-16) comes from the velocity actuators that
  ``build_model(..., friction_actuators=True)`` adds (``drag_t_i``, ``drag_n_i`` at the link CMs, ctrl = 0);
  MuJoCo evaluates them at every RK4 stage. ``mujoco.rollout`` does not fit: it is open loop, and a
  Python control callback would serialise it on the GIL.
* the controller is one numpy computation over the B snakes per control period, with the same equations
  as ``controllers.PathFollowingController``:

  1. LOS guidance (57)-(58) on an affine path p_d(gamma) = o + gamma d (``Slope``, ``Straight``): the
     closest point gamma* = (p - o) . c is affine in the CM (c = d / (d . d), or the unit direction), the
     look-ahead adds Delta / |d| (``Lookahead``) or gamma = gamma0 + rate t (``ConstantRate``); theta_d =
     atan2 of p_d(gamma) - p; cross-track e = (p - p_d(gamma*)) . n (left unit normal).
  2. heading law: phi0 = -sat_{phi0_max}(k theta~ - k_d theta_bar'), theta~ = wrap(theta_d - theta_bar)
     (``SaturatedHeadingPD``; ``"zero"`` gives phi0 = 0). The paper's law (32)-(40) is not vectorised.
  3. serpenoid reference q_ref = alpha sin(omega t + (i-1) delta) + phi0 (eq. 28) and the joint law
     vartheta = q_ref'' + k_d (q_ref' - q') + k_p (q_ref - q) (eq. 29).
  4. PFL (eq. 21): tau = (M_aa - M_au M_uu^-1 M_ua) vartheta + h_a - M_au M_uu^-1 h_u, written as
     tau = M_aa vartheta + h_a - M_au y with M_uu y = M_ua vartheta + h_u, one 3x3 solve per snake by an
     explicit Cholesky factorisation vectorised over B.

Where M and h come from: every ``Batch.step`` ends with ``stage=mjSTAGE_ACC`` (``mj_forward`` at the new
state), and the batch copies out three fields per snake:

* ``M``: the sparse lower triangle of the mass matrix (MuJoCo 4: ``d.M`` with ``model.M_rowadr``,
  ``M_colind``). ``mass_matrix_addresses`` maps each dense (i, j) to its address once, so every block is
  one fancy index; ``dense_mass_matrix`` equals ``mj_fullM`` exactly.
* ``qfrc_bias``: Coriolis and centrifugal forces.
* ``qfrc_actuator``: the drag actuators' generalized friction tau_f (eq. 16) plus the motors' torques
  under the ctrl that the forward pass used (the previous period's); the motors' part, gear x ctrl on
  their dofs, is subtracted, and h = qfrc_bias - tau_f as in ``snake_mj.plant.Dynamics``. The velocity
  stage alone would not do: its actuator moments are sparse with a state-dependent pattern (MuJoCo drops
  exact zeros), whereas qfrc_actuator is a dense (nv,) vector.

The control period is a whole number of timesteps, the torques are held over it (as in
``snake_mj.sim``), and row k of the trajectory holds the state at t_k = k * control_period and the
torques computed from it.

Cost, measured on 2 shared cores for N = 4 (``scripts/bench.py``): a bare RK4 step costs ~9.2 us per
snake; observing the new state (the forward pass with stage ACC; MuJoCo does not continue an RK4 step
from it, so ``persistent=True`` does not help) adds ~2.2 us, the numpy controller ~1.3 us per snake at
B = 256, so the closed loop runs at ~0.7 of bare ``Batch`` stepping on one thread.

Scope: every scenario must have the same N, timestep, control period and integrator; the physical
parameters (mass, friction, ...) may differ per scenario (each distinct set gets its own compiled model,
``Batch.set_models``). Coulomb friction, ``friction="held"``, the paper's heading law and curved paths
raise ``ParameterError`` naming the field.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from controllers.heading import wrap_angle
from snake_mj.model import SnakeIndex, build_model
from snake_mj.params import ParameterError, SnakeParams, check_int, check_positive
from snake_mj.paths import Slope, Straight
from snake_mj.plant import Plant
from snake_mj.scenario import Scenario
from snake_mj.sim import check_period
from snake_mj.state import (SnakeState, head_offset_coefficients, link_angles, params_match_state,
                            tail_sum_matrix)

__all__ = ["BatchTrajectory", "MAX_RECORD_BYTES", "SUPPORTED_HEADING_LAWS", "SUPPORTED_PATHS",
           "dense_mass_matrix", "mass_matrix_addresses", "simulate_batch"]

SUPPORTED_PATHS = ("slope", "straight")
SUPPORTED_HEADING_LAWS = ("pd", "zero")

#: Largest trajectory simulate_batch allocates [bytes]; raise record_every for longer or larger batches.
MAX_RECORD_BYTES = 4 * 2**30

_STAGE_ACC = mujoco.mjtStage.mjSTAGE_ACC
_STAGE_NONE = mujoco.mjtStage.mjSTAGE_NONE


# ----------------------------------------------------------------------------------- mass matrix

def mass_matrix_addresses(model: mujoco.MjModel) -> np.ndarray:
    """(nv, nv) int array: the address in ``MjData.M`` of the dense element (i, j), or -1.

    MuJoCo 4 stores the lower triangle of M row by row: row i has ``M_rownnz[i]`` elements starting at
    ``M_rowadr[i]``, in columns ``M_colind``. M is symmetric, so (i, j) and (j, i) share an address.
    -1 marks a structural zero (dofs in different kinematic trees).
    """
    nv = model.nv
    adr = np.full((nv, nv), -1, dtype=np.intp)
    for i in range(nv):
        start = int(model.M_rowadr[i])
        for k in range(int(model.M_rownnz[i])):
            j = int(model.M_colind[start + k])
            adr[i, j] = adr[j, i] = start + k
    return adr


def dense_mass_matrix(model: mujoco.MjModel, sparse: np.ndarray,
                      addresses: np.ndarray | None = None) -> np.ndarray:
    """Dense M (..., nv, nv) from sparse rows ``MjData.M`` (..., nM), e.g. a batch's bound ``M``."""
    adr = mass_matrix_addresses(model) if addresses is None else addresses
    sparse = np.asarray(sparse, float)
    padded = np.concatenate([sparse, np.zeros(sparse.shape[:-1] + (1,))], axis=-1)
    return padded[..., np.where(adr < 0, sparse.shape[-1], adr)]


# ------------------------------------------------------------------------------------ trajectory

@dataclass(frozen=True, eq=False)
class BatchTrajectory:
    """Samples of B snakes at the recorded control instants (every ``record_every``-th one, and the last).

    Row k of snake b holds the state at t[k] and the torques computed from it, as in
    ``snake_mj.Trajectory``; the rows of a snake that stopped early are NaN after its stop.

    Attributes:
        t: (T,) sample times, the same for every snake [s].
        cm: (B, T, 2) [m]; heading: (B, T) theta_bar [rad]; joint_angles: (B, T, N-1) q [rad];
        cm_velocity: (B, T, 2) [m/s]; heading_rate: (B, T) [rad/s]; joint_rates: (B, T, N-1) [rad/s];
        torques: (B, T, N-1) [N m]; q_ref: (B, T, N-1) [rad]; phi0: (B, T) [rad];
        theta_d: (B, T) [rad]; heading_error: (B, T) [rad]; cross_track: (B, T) [m];
        gamma: (B, T) path variable of the target point [path units].
        status: (B,) "completed", "diverged", "controller_fault" or "interrupted" per snake.
        message: (B,) why a snake stopped ("" when completed).
        record_every: control periods between two samples.
        control_period: [s]; steps: physics steps per snake in a completed run.
        wall_time: seconds spent in the loop (all snakes).
    """

    t: np.ndarray
    cm: np.ndarray
    heading: np.ndarray
    joint_angles: np.ndarray
    cm_velocity: np.ndarray
    heading_rate: np.ndarray
    joint_rates: np.ndarray
    torques: np.ndarray
    q_ref: np.ndarray
    phi0: np.ndarray
    theta_d: np.ndarray
    heading_error: np.ndarray
    cross_track: np.ndarray
    gamma: np.ndarray
    status: tuple[str, ...]
    message: tuple[str, ...]
    record_every: int
    control_period: float
    steps: int
    wall_time: float

    @property
    def n_snakes(self) -> int:
        return self.cm.shape[0]

    @property
    def completed(self) -> bool:
        """True if every snake completed."""
        return all(s == "completed" for s in self.status)

    def __len__(self) -> int:
        return self.t.size

    def link_angles(self) -> np.ndarray:
        """theta_1..theta_N (B, T, N) (eq. 7)."""
        return link_angles(self.heading, self.joint_angles)


_RECORDED = {"cm": 2, "heading": 0, "joint_angles": -1, "cm_velocity": 2, "heading_rate": 0,
             "joint_rates": -1, "torques": -1, "q_ref": -1, "phi0": 0, "theta_d": 0,
             "heading_error": 0, "cross_track": 0, "gamma": 0}
_OBSERVED = ("cm", "heading", "joint_angles", "cm_velocity", "heading_rate", "joint_rates")


# ---------------------------------------------------------------------------------- the controller

class _BatchController:
    """``PathFollowingController`` with ``SaturatedHeadingPD`` (or phi0 = 0), vectorised over B snakes.

    Every parameter is a (B,) or (B, k) array, so the snakes may differ in path, guidance, gait, joint
    gains and heading gains. ``observe`` and ``__call__`` read the batch's bound arrays and write nothing.
    """

    def __init__(self, scenarios: Sequence[Scenario], model: mujoco.MjModel, idx: SnakeIndex):
        for s in scenarios:
            _check_supported(s)
        n = idx.n_links
        self.n_joints = n - 1
        col = lambda name: np.array([float(getattr(s, name)) for s in scenarios])  # noqa: E731

        # paper coordinates from qpos/qvel (as Plant.state_arrays)
        self.root_qpos, self.root_dof = idx.root_qpos, idx.root_dof
        self.joint_qpos, self.joint_dof = idx.joint_qpos, idx.joint_dof
        self.z_over_n = np.arange(1, n) / n
        # theta_i = theta_N + sum_{t=i}^{N-1} q_t, as q @ tail_sums: (N-1, N)
        self.tail_sums = tail_sum_matrix(n).T
        # head front end minus CM = sum_j a_j e(theta_j) (eqs. 3, 5), per snake: (B, N)
        self.tip_coeff = head_offset_coefficients(n, col("link_half_length"))

        # path p_d(gamma) = origin + gamma * direction; gamma* = (p - origin) . proj
        origin, direction, proj, ahead, normal = [], [], [], [], []
        for s in scenarios:
            path = s.make_path()
            if isinstance(path, Slope):
                d = np.array([1.0 / path.kappa_1, 1.0 / path.kappa_2])
                origin.append(np.zeros(2))
                direction.append(d)
                proj.append(d / np.dot(d, d))
            elif isinstance(path, Straight):
                d = np.asarray(path.direction) / np.linalg.norm(path.direction)
                origin.append(np.asarray(path.origin, float))
                direction.append(d)
                proj.append(d)
            else:  # pragma: no cover - _check_supported rejects it first
                raise ParameterError("path", s.path, f"one of {', '.join(SUPPORTED_PATHS)}")
            ahead.append(path.lookahead(0.0, s.lookahead))                # Delta / |dp_d/dgamma|
            u = path.unit_tangent(0.0)
            normal.append(np.array([-u[1], u[0]]))
        self.origin, self.direction = np.array(origin), np.array(direction)
        self.proj, self.normal = np.array(proj), np.array(normal)
        self.lookahead = np.array([s.gamma_law == "lookahead" for s in scenarios])
        self.step_ahead = np.array(ahead)
        self.gamma_rate = col("gamma_rate")

        # heading law: phi0 = -clip(k_p theta~ - k_d theta_bar', +-phi0_max); "zero": all gains 0
        pd = np.array([s.heading_law == "pd" for s in scenarios], float)
        self.pd_k_p, self.pd_k_d = pd * col("pd_k_p"), pd * col("pd_k_d")
        self.phi0_max = col("phi0_max")

        # gait (eq. 28) and joint law (eq. 29)
        self.alpha, self.omega, self.delta = col("alpha"), col("omega"), col("delta")
        self.alpha_omega = self.alpha * self.omega
        self.minus_alpha_omega2 = -self.alpha * self.omega * self.omega
        self.joint_index = np.arange(n - 1, dtype=float)
        self.k_p, self.k_d = col("k_p")[:, None], col("k_d")[:, None]

        # PFL blocks as addresses into the sparse M rows (u: root dofs, a: joints)
        adr = mass_matrix_addresses(model)
        u, a = idx.root_dof, idx.joint_dof
        if (adr[np.ix_(np.r_[u, a], np.r_[u, a])] < 0).any():  # pragma: no cover - a chain is dense
            raise ValueError("the snake's mass matrix has structural zeros; expected one kinematic chain")
        self.adr_uu = [[int(adr[i, k]) for k in u] for i in u]
        self.adr_au = adr[np.ix_(a, u)].copy()      # (N-1, 3)
        self.adr_aa = adr[np.ix_(a, a)].copy()      # (N-1, N-1)
        self.motor_gear = model.actuator_gear[idx.motors, 0].copy()
        self.motors = idx.motors

    # -- eqs. 1, 2, 5, 7 --------------------------------------------------------------------------
    def observe(self, qpos: np.ndarray, qvel: np.ndarray):
        """(cm, heading, q, cm_velocity, heading_rate, q_dot) of every snake, (B, ...) each."""
        theta_n, theta_n_dot = qpos[:, self.root_qpos[2]], qvel[:, self.root_dof[2]]
        q = qpos[:, self.joint_qpos]
        qd = qvel[:, self.joint_dof]
        heading = theta_n + q @ self.z_over_n                                   # eq. (7)
        heading_rate = theta_n_dot + qd @ self.z_over_n
        theta = theta_n[:, None] + q @ self.tail_sums                           # theta_i, eqs. (1), (7)
        theta_dot = theta_n_dot[:, None] + qd @ self.tail_sums
        c, s = np.cos(theta), np.sin(theta)
        a = self.tip_coeff
        ac, as_ = a * c, a * s
        cm = qpos[:, self.root_qpos[:2]] - np.stack([ac.sum(axis=1), as_.sum(axis=1)], axis=1)
        cm_vel = qvel[:, self.root_dof[:2]] + np.stack([(as_ * theta_dot).sum(axis=1),
                                                        -(ac * theta_dot).sum(axis=1)], axis=1)
        return cm, heading, q, cm_vel, heading_rate, qd

    def __call__(self, t: float, obs, mass: np.ndarray, bias: np.ndarray, actuator: np.ndarray,
                 ctrl: np.ndarray) -> dict:
        """Joint torques (B, N-1) and the internal signals at time t.

        ``mass``, ``bias``, ``actuator``: the bound ``M``, ``qfrc_bias``, ``qfrc_actuator`` (B, ...) of the
        forward pass at this state; ``ctrl``: the controls that pass used.
        """
        cm, heading, q, _, heading_rate, qd = obs
        # guidance (57)-(58) on the affine path
        gamma_c = ((cm - self.origin) * self.proj).sum(axis=1)
        gamma = np.where(self.lookahead, gamma_c + self.step_ahead, self.gamma_rate * t)
        target = self.origin + gamma[:, None] * self.direction
        to_target = target - cm
        theta_d = np.arctan2(to_target[:, 1], to_target[:, 0])
        closest = self.origin + gamma_c[:, None] * self.direction
        cross_track = ((cm - closest) * self.normal).sum(axis=1)
        heading_error = wrap_angle(theta_d - heading)
        # saturated PD heading law
        demand = self.pd_k_p * heading_error - self.pd_k_d * heading_rate
        phi0 = -np.clip(demand, -self.phi0_max, self.phi0_max)
        # serpenoid (28) and joint law (29); phi0' = phi0'' = 0
        phase = self.omega[:, None] * t + self.joint_index * self.delta[:, None]
        sin, cos = np.sin(phase), np.cos(phase)
        S = self.alpha[:, None] * sin
        S_dot = self.alpha_omega[:, None] * cos
        S_ddot = self.minus_alpha_omega2[:, None] * sin
        q_ref = S + phi0[:, None]
        vartheta = S_ddot + self.k_d * (S_dot - qd) + self.k_p * (q_ref - q)
        # PFL (21) with h = qfrc_bias - tau_f, tau_f = qfrc_actuator - motors' part
        tau_f = actuator.copy()
        tau_f[:, self.joint_dof] -= self.motor_gear * ctrl[:, self.motors]
        h = bias - tau_f
        m_au = mass[:, self.adr_au]                                       # (B, N-1, 3)
        m_aa = mass[:, self.adr_aa]                                       # (B, N-1, N-1)
        rhs = np.einsum("bai,ba->bi", m_au, vartheta) + h[:, self.root_dof]  # M_ua vartheta + h_u
        y = _solve_spd3(mass, self.adr_uu, rhs)
        tau = (np.einsum("bij,bj->bi", m_aa, vartheta) + h[:, self.joint_dof]
               - np.einsum("bai,bi->ba", m_au, y))
        return {"torques": tau, "q_ref": q_ref, "phi0": phi0, "theta_d": theta_d,
                "heading_error": heading_error, "cross_track": cross_track, "gamma": gamma}


def _solve_spd3(mass: np.ndarray, adr: list[list[int]], rhs: np.ndarray) -> np.ndarray:
    """y (B, 3) with M_uu y = rhs for B symmetric positive definite 3x3 blocks (Cholesky, vectorised).

    ``adr[i][k]``: address of M_uu[i, k] in the sparse rows ``mass`` (B, nM).
    """
    a00, a10, a11 = mass[:, adr[0][0]], mass[:, adr[1][0]], mass[:, adr[1][1]]
    a20, a21, a22 = mass[:, adr[2][0]], mass[:, adr[2][1]], mass[:, adr[2][2]]
    l00 = np.sqrt(a00)
    l10, l20 = a10 / l00, a20 / l00
    l11 = np.sqrt(a11 - l10 * l10)
    l21 = (a21 - l20 * l10) / l11
    l22 = np.sqrt(a22 - l20 * l20 - l21 * l21)
    z0 = rhs[:, 0] / l00
    z1 = (rhs[:, 1] - l10 * z0) / l11
    z2 = (rhs[:, 2] - l20 * z0 - l21 * z1) / l22
    y2 = z2 / l22
    y1 = (z1 - l21 * y2) / l11
    y0 = (z0 - l10 * y1 - l20 * y2) / l00
    return np.stack([y0, y1, y2], axis=1)


_WARNINGS = [w for w in mujoco.mjtWarning.__members__.values() if w != mujoco.mjtWarning.mjNWARNING]


def _warning_names(counts: np.ndarray) -> str:
    """"mjWARN_BADQVEL (1x), ..." for the non-zero warning counters of one snake."""
    return ", ".join(f"{w.name} ({int(counts[int(w)])}x)" for w in _WARNINGS if counts[int(w)] > 0)


@contextlib.contextmanager
def _interruptible(alive: np.ndarray, stop):
    """On Ctrl-C, stop the running snakes with status "interrupted" and keep what was computed."""
    try:
        yield
    except KeyboardInterrupt:
        stop(alive.copy(), "interrupted", "interrupted")


# ---------------------------------------------------------------------------------- input checks

def _check_supported(s: Scenario) -> None:
    if s.path not in SUPPORTED_PATHS:
        raise ParameterError("path", s.path, f"a straight path in the batch: one of "
                             f"{', '.join(SUPPORTED_PATHS)} (use Scenario.simulate() for curved paths)")
    if s.heading_law not in SUPPORTED_HEADING_LAWS:
        raise ParameterError("heading_law", s.heading_law, f"one of {', '.join(SUPPORTED_HEADING_LAWS)} "
                             "in the batch (the paper's law is not vectorised; use Scenario.simulate())")
    if s.mu_t > 0.0 or s.mu_n > 0.0:
        raise ParameterError("mu_t" if s.mu_t > 0.0 else "mu_n", s.mu_t if s.mu_t > 0.0 else s.mu_n,
                             "0 in the batch (its friction is MuJoCo's viscous velocity actuators)")
    if s.friction == "held":
        raise ParameterError("friction", s.friction, "'auto', 'native', 'stage' or 'actuators' in the "
                             "batch (it always evaluates friction inside MuJoCo at every integrator "
                             "stage, with velocity actuators)")


def _normalise(scenarios) -> tuple[list[Scenario], list[SnakeState]]:
    """(scenarios, initial states) from a list of Scenario or a pair (Scenario, initial states)."""
    if (isinstance(scenarios, tuple) and len(scenarios) == 2 and isinstance(scenarios[0], Scenario)
            and not isinstance(scenarios[1], Scenario)):
        base, initial = scenarios
        initial = list(initial)
        if not initial:
            raise ParameterError("initial_states", initial, "at least one SnakeState")
        for k, state in enumerate(initial):
            if not isinstance(state, SnakeState):
                raise ParameterError(f"initial_states[{k}]", state, "a SnakeState")
        return [base] * len(initial), initial
    scenarios = list(scenarios)
    if not scenarios:
        raise ParameterError("scenarios", scenarios, "at least one Scenario")
    for k, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise ParameterError(f"scenarios[{k}]", s, "a Scenario")
    return scenarios, [s.initial_state() for s in scenarios]


def _common(scenarios: list[Scenario], name: str):
    values = {getattr(s, name) for s in scenarios}
    if len(values) > 1:
        raise ParameterError(name, sorted(values), "the same value for every scenario of a batch")
    return values.pop()


# ------------------------------------------------------------------------------------ simulation

def simulate_batch(scenarios, duration: float | None = None, record_every: int = 1, *,
                   nthread: int = 0, persistent: bool = False,
                   progress: Callable[[float, float], None] | None = None) -> BatchTrajectory:
    """Simulate B scenarios in lockstep (see the module docstring).

    Args:
        scenarios: a list of ``Scenario`` (each starts from ``Scenario.initial_state()``), or a pair
            ``(scenario, initial_states)``: one scenario from B initial ``SnakeState``.
        duration: simulated time [s], a whole number of control periods (default: the scenarios'
            common ``duration``).
        record_every: keep every ``record_every``-th control instant (0, r, 2r, ...) and the last one in
            the trajectory (as ``sample_every`` of ``snake_mj.simulate``); the controller runs at every
            control period.
        nthread: threads of the MuJoCo batch (0: all CPUs).
        persistent: keep one MjData per snake (``mujoco.batch.Batch(persistent=True)``). MuJoCo would
            then continue each step from the stages computed to observe it, but it does not for RK4:
            measured, persistent is no faster (slightly slower) here. Results are identical either way.
        progress: optional callable ``(t, duration)``, called about every 1 % of the run.

    Returns:
        A ``BatchTrajectory`` with arrays (B, T, ...), T = n_periods // record_every + 1 (+ 1 when
        record_every does not divide n_periods).

    Example:
        >>> from snake_mj.scenario import Scenario
        >>> runs = [Scenario(initial_error_x=x, duration=2.0) for x in (1.0, 2.0, 3.0)]
        >>> traj = simulate_batch(runs)
        >>> traj.cm.shape
        (3, 2001, 2)
    """
    scenarios, initial = _normalise(scenarios)
    n_links = _common(scenarios, "n_links")
    timestep = _common(scenarios, "timestep")
    control_period = _common(scenarios, "control_period")
    integrator = _common(scenarios, "integrator")
    if duration is None:
        duration = _common(scenarios, "duration")
    duration = check_positive("duration", duration)
    record_every = check_int("record_every", record_every, 1)
    nthread = check_int("nthread", nthread, 0)
    substeps = check_period(control_period, timestep, "control_period", "timestep")
    n_ticks = check_period(duration, control_period, "duration", "control period")
    n_sim = len(scenarios)
    rows = n_ticks // record_every + 1 + (n_ticks % record_every != 0)  # ... and the last instant
    nj = n_links - 1
    width = sum(1 if w == 0 else (nj if w < 0 else w) for w in _RECORDED.values())
    if n_sim * rows * width * 8 > MAX_RECORD_BYTES:
        raise ParameterError("record_every", record_every,
                             f"a value that keeps the trajectory under {MAX_RECORD_BYTES / 2**30:g} GiB "
                             f"({n_sim} snakes x {rows} rows x {width} values would take "
                             f"{n_sim * rows * width * 8 / 2**30:.1f} GiB)")

    # one compiled model per distinct set of physical parameters
    params = [s.params() for s in scenarios]
    models: dict[SnakeParams, mujoco.MjModel] = {}
    for p in params:
        if p not in models:
            m = build_model(p, timestep=timestep, integrator=integrator, friction_actuators=True)
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # as snake_mj.sim
            models[p] = m
    model = models[params[0]]
    idx = SnakeIndex.from_model(model)
    controller = _BatchController(scenarios, model, idx)

    # initial qpos/qvel from the paper's coordinates (Plant.set_state), one plant per parameter set
    plants = {p: Plant(p, m) for p, m in models.items()}
    qpos0, qvel0 = np.empty((n_sim, model.nq)), np.empty((n_sim, model.nv))
    for k, (p, state) in enumerate(zip(params, initial)):
        params_match_state(p, state)
        plants[p].set_state(state)
        qpos0[k], qvel0[k] = plants[p].data.qpos, plants[p].data.qvel

    batch = mujoco.batch.Batch(model, n_sim, nthread, persistent)
    if len(models) > 1:
        batch.set_models([models[p] for p in params])
    qpos, qvel, ctrl = batch.bind("qpos"), batch.bind("qvel"), batch.bind("ctrl")
    mass, bias, actuator = batch.bind("M"), batch.bind("qfrc_bias"), batch.bind("qfrc_actuator")
    batch.reset(stage=_STAGE_NONE)
    qpos[:], qvel[:], ctrl[:] = qpos0, qvel0, 0.0
    batch.forward(stage=_STAGE_ACC)

    out = {name: np.full((n_sim, rows) if w == 0 else (n_sim, rows, nj if w < 0 else w), np.nan)
           for name, w in _RECORDED.items()}
    t_out = np.append(np.arange(n_ticks // record_every + 1) * record_every,
                      [n_ticks] if n_ticks % record_every else []) * control_period
    alive = np.ones(n_sim, dtype=bool)
    status, message = ["completed"] * n_sim, [""] * n_sim
    progress_every = max(1, n_ticks // 100)
    motors = idx.motors
    warning_counts = batch.warning[:, :, 1]  # (B, mjNWARNING), live: (lastinfo, number)[..., 1]

    def stop(ids, why: str, text) -> None:
        """Stop the snakes ``ids`` (mask); ``text`` is a message or a function of the snake."""
        for i in np.flatnonzero(ids & alive):
            alive[i], status[i] = False, why
            message[i] = text(i) if callable(text) else text
        ctrl[~alive] = 0.0

    started = time.perf_counter()
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"), _interruptible(alive, stop):
        for k in range(n_ticks + 1):
            t = k * control_period
            obs = controller.observe(qpos, qvel)
            signals = controller(t, obs, mass, bias, actuator, ctrl)
            tau = signals["torques"]
            if k % record_every == 0 or k == n_ticks:
                r = k // record_every if k % record_every == 0 else rows - 1
                every = alive.all()
                for name, value in zip(_OBSERVED, obs):
                    if every:
                        out[name][:, r] = value
                    else:
                        out[name][alive, r] = value[alive]
                for name, value in signals.items():
                    if every:
                        out[name][:, r] = value
                    else:
                        out[name][alive, r] = value[alive]
            bad = alive & ~np.isfinite(tau).all(axis=1)
            if bad.any():
                stop(bad, "controller_fault", f"t = {t:.4f} s: the controller returned non-finite torques")
            if progress is not None and k % progress_every == 0:
                progress(t, duration)
            if k == n_ticks or not alive.any():
                break
            ctrl[:, motors] = np.where(alive[:, None], tau, 0.0)
            ids = None if alive.all() else np.flatnonzero(alive)
            try:
                batch.step(ids, nstep=substeps, stage=_STAGE_ACC)
            except mujoco.batch.SimulationError as exc:  # those snakes kept their previous state
                failed = np.zeros(n_sim, dtype=bool)
                failed[exc.ids] = True
                stop(failed, "diverged",
                     lambda i: f"t = {t + control_period:.4f} s: MuJoCo raised: {batch.error(int(i))}")
            finite = np.isfinite(qpos.sum(axis=1) + qvel.sum(axis=1))  # NaN and inf propagate
            if not finite[alive].all():
                stop(alive & ~finite, "diverged", f"t = {t + control_period:.4f} s: the state became "
                     "non-finite")
            warned = warning_counts.any(axis=1)
            if warned[alive].any():  # e.g. "huge value in QVEL": finite but beyond mjMAXVAL
                stop(alive & warned, "diverged", lambda i: f"t = {t + control_period:.4f} s: MuJoCo "
                     f"warned: {_warning_names(warning_counts[i])}")
    wall = time.perf_counter() - started
    if progress is not None and all(s == "completed" for s in status):
        progress(duration, duration)
    return BatchTrajectory(t=t_out, **out, status=tuple(status), message=tuple(message),
                           record_every=record_every, control_period=control_period,
                           steps=n_ticks * substeps, wall_time=wall)
