"""The MJCF model of an N-link planar snake, built from parameters with ``mujoco.MjSpec``.

Mapping between the paper's robot (Sec. 2) and MuJoCo (see ``shared/CONVENTIONS.md``):

* The root body is the head, link N, with three 1-DoF joints ``root_x``, ``root_y`` (slides) and
  ``root_yaw`` (hinge about z). Every body's frame sits at the *front end* of its link with its x axis
  along the link (rear end to front end), so link i's capsule runs from (-2l, 0, 0) to (0, 0, 0) and its
  CM is at (-l, 0, 0).
* Link i (i = N-1 ... 1) hangs off the rear end of link i+1 by the hinge ``joint_i``, whose angle is
  exactly the paper's q_i = theta_i - theta_{i+1} (eq. 1).
* Hence nq = nv = N + 2 and qpos = [x_head, y_head, theta_N, q_{N-1}, ..., q_1], where (x_head, y_head) is
  the front end of the head. Code never slices qpos by position: indices come from names (``SnakeIndex``).
* Each joint i has a torque motor ``motor_i`` (gear 1): ctrl = tau_i, positive tau_i drives q_i
  positive. Unlimited, unless ``SnakeParams.torque_limit`` > 0: then its force range is
  [-torque_limit, torque_limit] and MuJoCo applies the demanded torque clamped to it
  (``applied_torques``).
* Contacts are off (without obstacles): the model is planar by construction and the ground acts only through the friction
  model (``snake_mj.friction``). Gravity is off on flat ground; on an incline (``SnakeParams.incline``)
  it is tilted (``SnakeParams.gravity_vector``), so that each link feels m g sin(incline) downhill in the
  plane (the z component moves no degree of freedom), and Coulomb friction uses the normal force
  m g cos(incline) (``SnakeParams.normal_force``). Masses and inertias are explicit: the paper's J is used as
  stated (it is not the rod value m (2l)^2 / 12); only Izz enters planar motion, the other two principal
  moments are set equal to it so that the triangle inequality holds.
* Optional ``friction_actuators``: two ``velocity`` actuators per link on the site ``cm_i`` at the link CM
  (``drag_t_i`` along the link, kv = c_t; ``drag_n_i`` normal to it, kv = c_n; ctrl fixed at 0) make MuJoCo
  produce exactly f_t = -c_t v_t, f_n = -c_n v_n (eq. 13) at every integrator stage. This is the fast path;
  the reference path writes the same forces into ``xfrc_applied`` (``snake_mj.friction``).
* Obstacles (``obstacles=``, ``snake_mj.obstacles``): static capsules ``obstacle_<id>`` of the world body
  (pegs vertical through the plane, walls in it), and contacts on, between links and obstacles only
  (link geoms contype 1 and conaffinity 0, or 1 with ``self_collision``; obstacles contype 0,
  conaffinity 1), with the layout's ``Contact`` parameters on both geoms. MuJoCo's sleeping is enabled
  (``Obstacles.sleep``) with the snake's tree set never to sleep: MuJoCo then skips the static geoms'
  poses at every integrator stage (with 492 pegs a run took 1.0 s instead of 1.9 s, the trajectory bit
  for bit the same, tested). Without obstacles (``None`` or ``Obstacles()``) the spec is exactly the one
  built without the argument.
* The custom numeric ``snake_friction`` (``FRICTION_NUMERIC``) carries the friction law (eqs. 10-16) for
  the native C callback (``snake_mj.native``), which reads its parameters from the model it is called
  with: ``[format, N, first_body, c_t, c_n, m g mu_t, m g mu_n, v_s]`` (``friction_numeric``). The link
  bodies are the N consecutive body ids ``first_body .. first_body + N - 1``; this builder adds link N,
  N-1, ..., 1 as bodies 1, 2, ..., N (head first), so ``first_body = 1``. It is left out of models built
  with ``friction_actuators=True``: their velocity actuators already model the friction, and the callback
  would apply it twice.
* ``nuserdata = USERDATA`` (models with the numeric): ``data.userdata`` is where the simulation loop arms
  the native controller to run inside ``mj_step`` (its first ``CONTROL_USERDATA`` entries,
  ``snake_mj.ccontrol``) and where one data opts into the process-global friction callback (entry
  ``FRICTION_USERDATA``, ``snake_mj.native.native_friction``, ``snake_mj.friction.stage_friction``);
  layout in ``snake_mj/_csnake.h``. MuJoCo never touches it; it is zero outside ``snake_mj.simulate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from snake_mj import mjlog
from snake_mj.params import ParameterError, SnakeParams, check_positive

__all__ = ["CONTROL_USERDATA", "FRICTION_NUMERIC", "FRICTION_NUMERIC_FORMAT", "FRICTION_USERDATA", "INTEGRATORS",
           "SnakeIndex", "USERDATA", "add_obstacles", "build_spec", "build_model", "obstacle_name", "friction_numeric", "link_name", "joint_name",
           "motor_name"]

mjlog.no_log_file()  # the loop reports MuJoCo's warnings; no MUJOCO_LOG.TXT in the user's directory

#: Integrators accepted by name (MuJoCo's enum names without the prefix, lower case).
INTEGRATORS = {
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}

ROOT_JOINTS = ("root_x", "root_y", "root_yaw")

#: Name of the custom numeric holding the friction law for the native callback (see module docstring).
FRICTION_NUMERIC = "snake_friction"
#: Layout version of that numeric; snake_mj/_cfriction.c accepts exactly this one.
FRICTION_NUMERIC_FORMAT = 1
#: data.userdata entries the native controller uses (SNAKE_CONTROL_USERDATA of snake_mj/_csnake.h)
CONTROL_USERDATA = 5
#: the data.userdata entry that opts a data into the friction callback (U_FRICTION of snake_mj/_csnake.h)
FRICTION_USERDATA = 5
#: data.userdata entries a snake model reserves (SNAKE_USERDATA of snake_mj/_csnake.h)
USERDATA = 6


def link_name(i: int) -> str:
    """Body of link i (1 = tail, N = head)."""
    return f"link_{i}"


def joint_name(i: int) -> str:
    """Hinge whose angle is q_i (eq. 1)."""
    return f"joint_{i}"


def motor_name(i: int) -> str:
    """Torque actuator on joint i."""
    return f"motor_{i}"


def friction_numeric(params: SnakeParams, first_body: int = 1) -> list[float]:
    """Data of the ``snake_friction`` numeric: [format, N, first_body, c_t, c_n, m g mu_t, m g mu_n, v_s].

    m g is the normal force ``params.normal_force`` (m g cos(incline)); m g mu is computed as
    ``snake_mj.friction.LinkFriction`` does ((m g) mu), so both paths use the same numbers to the last bit.
    """
    mg = params.normal_force
    return [float(FRICTION_NUMERIC_FORMAT), float(params.n_links), float(first_body), params.c_t,
            params.c_n, mg * params.mu_t, mg * params.mu_n, params.coulomb_smoothing]


def _integrator(name: str) -> mujoco.mjtIntegrator:
    try:
        return INTEGRATORS[str(name).lower()]
    except KeyError:
        raise ParameterError("integrator", name, f"one of {', '.join(INTEGRATORS)}") from None


def build_spec(params: SnakeParams = SnakeParams(), *, timestep: float = 1e-3, integrator: str = "rk4",
               friction_actuators: bool = False, obstacles=None) -> mujoco.MjSpec:
    """The MjSpec of the snake described by ``params``.

    Args:
        params: the robot.
        timestep: physics timestep [s].
        integrator: one of ``INTEGRATORS``.
        friction_actuators: add the velocity actuators that model viscous friction (eq. 13) inside MuJoCo
            (and leave out the ``snake_friction`` numeric of the C callback, which would double it).
        obstacles: an ``snake_mj.obstacles.Obstacles`` layout, or None (none).
    """
    if not isinstance(params, SnakeParams):
        raise TypeError(f"params must be SnakeParams, got {type(params).__name__}")
    timestep = check_positive("timestep", timestep)
    n, l, r = params.n_links, params.link_half_length, params.link_radius

    spec = mujoco.MjSpec()
    spec.modelname = f"snake{n}"
    spec.compiler.degree = False
    spec.option.timestep = timestep
    spec.option.integrator = _integrator(integrator)
    spec.option.gravity = list(params.gravity_vector())
    spec.option.disableflags = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

    parent = spec.worldbody
    for i in range(n, 0, -1):  # head first: link N is the root
        body = parent.add_body(name=link_name(i), pos=[0.0, 0.0, 0.0] if i == n else [-2 * l, 0.0, 0.0])
        body.explicitinertial = True
        body.mass = params.link_mass
        body.ipos = [-l, 0.0, 0.0]
        body.inertia = [params.link_inertia] * 3
        if i == n:
            body.add_joint(name="root_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
            body.add_joint(name="root_y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0])
            body.add_joint(name="root_yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        else:
            body.add_joint(name=joint_name(i), type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        body.add_geom(name=f"capsule_{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[-2 * l, 0.0, 0.0, 0.0, 0.0, 0.0], size=[r, 0.0, 0.0],
                      rgba=[0.2, 0.6, 0.3, 1.0] if i < n else [0.8, 0.4, 0.1, 1.0])
        body.add_site(name=f"cm_{i}", pos=[-l, 0.0, 0.0])
        parent = body
    if obstacles:
        add_obstacles(spec, obstacles, n)

    for i in range(1, n):
        motor = spec.add_actuator(name=motor_name(i), target=joint_name(i),
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0])
        if params.torque_limit > 0:
            motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            motor.forcerange = [-params.torque_limit, params.torque_limit]
    if friction_actuators:
        for i in range(1, n + 1):
            for suffix, axis, kv in (("t", [1, 0, 0], params.c_t), ("n", [0, 1, 0], params.c_n)):
                act = spec.add_actuator(name=f"drag_{suffix}_{i}", target=f"cm_{i}",
                                        trntype=mujoco.mjtTrn.mjTRN_SITE, gear=axis + [0, 0, 0])
                # velocity actuator: force = kv (ctrl - velocity) with ctrl = 0
                act.set_to_velocity(kv=kv)
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    else:
        # links were added head first as the first bodies of the model: link_N is body 1
        spec.add_numeric(name=FRICTION_NUMERIC, data=friction_numeric(params, first_body=1))
        # where the simulation loop arms the native controller inside mj_step (snake_mj/_csnake.h)
        spec.nuserdata = USERDATA
    return spec


def obstacle_name(k: int) -> str:
    """Geom of obstacle k (1-based, the order of ``snake_mj.obstacles``)."""
    return f"obstacle_{k}"


def add_obstacles(spec: mujoco.MjSpec, obstacles, n_links: int) -> None:
    """Turn contacts on and add the static capsules of ``obstacles`` to the world body of ``spec``
    (see the module docstring)."""
    from snake_mj.obstacles import Obstacles

    if not isinstance(obstacles, Obstacles):
        raise TypeError(f"obstacles must be snake_mj.obstacles.Obstacles, got {type(obstacles).__name__}")
    c = obstacles.contact
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    if obstacles.sleep:
        # the static obstacles' poses are then computed once, not at every stage; the snake never sleeps
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        spec.body(link_name(n_links)).sleep = mujoco.mjtSleepPolicy.mjSLEEP_NEVER
    condim = c.effective_condim
    friction = [c.mu, 0.0, 0.0]

    def contact(geom, contype, conaffinity):
        geom.contype, geom.conaffinity, geom.condim = contype, conaffinity, condim
        geom.friction = friction
        geom.solref, geom.solimp = list(c.solref), list(c.solimp)

    for i in range(1, n_links + 1):
        contact(spec.geom(f"capsule_{i}"), 1, 1 if obstacles.self_collision else 0)
    h = obstacles.peg_height
    for k, (x0, y0, x1, y1, r) in enumerate(obstacles.capsules.tolist(), start=1):
        peg = k <= obstacles.n_pegs
        fromto = [x0, y0, -h, x1, y1, h] if peg else [x0, y0, 0.0, x1, y1, 0.0]
        geom = spec.worldbody.add_geom(name=obstacle_name(k), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                       fromto=fromto, size=[r, 0.0, 0.0], rgba=[0.45, 0.45, 0.5, 1.0])
        contact(geom, 0, 1)
        geom.margin = c.margin


def build_model(params: SnakeParams = SnakeParams(), **kwargs) -> mujoco.MjModel:
    """Compile ``build_spec(params, **kwargs)``."""
    return build_spec(params, **kwargs).compile()


@dataclass(frozen=True)
class SnakeIndex:
    """Addresses into MuJoCo arrays, resolved by name, in the paper's numbering.

    Attributes:
        n_links: N.
        bodies: body ids of links 1..N, shape (N,).
        root_qpos: qpos addresses of (root_x, root_y, root_yaw).
        root_dof: dof addresses of (root_x, root_y, root_yaw) -- the unactuated dofs "u".
        joint_qpos: qpos addresses of q_1..q_{N-1} (paper order).
        joint_dof: dof addresses of q_1..q_{N-1} -- the actuated dofs "a".
        motors: actuator ids of motor_1..motor_{N-1}.
    """

    n_links: int
    bodies: np.ndarray
    root_qpos: np.ndarray
    root_dof: np.ndarray
    joint_qpos: np.ndarray
    joint_dof: np.ndarray
    motors: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SnakeIndex:
        n = sum(1 for b in range(model.nbody) if model.body(b).name.startswith("link_"))
        if n < 2:
            raise ValueError("model has no snake: expected bodies link_1 .. link_N, N >= 2")

        def ids(names, kind):
            try:
                return np.array([getattr(model, kind)(name).id for name in names], dtype=int)
            except KeyError as exc:
                raise ValueError(f"model lacks {kind} {exc}") from None

        joints = ids([joint_name(i) for i in range(1, n)], "joint")
        roots = ids(ROOT_JOINTS, "joint")
        idx = cls(
            n_links=n,
            bodies=ids([link_name(i) for i in range(1, n + 1)], "body"),
            root_qpos=model.jnt_qposadr[roots].copy(),
            root_dof=model.jnt_dofadr[roots].copy(),
            joint_qpos=model.jnt_qposadr[joints].copy(),
            joint_dof=model.jnt_dofadr[joints].copy(),
            motors=ids([motor_name(i) for i in range(1, n)], "actuator"),
        )
        for arr in (idx.bodies, idx.root_qpos, idx.root_dof, idx.joint_qpos, idx.joint_dof, idx.motors):
            arr.setflags(write=False)
        return idx

    def heading_weights(self, nv: int) -> np.ndarray:
        """w with theta_bar = w . qpos = theta_N + (1/N) sum_z z q_z (eq. 7), also theta_bar' = w . qvel."""
        n = self.n_links
        w = np.zeros(nv)
        w[self.root_dof[2]] = 1.0
        w[self.joint_dof] = np.arange(1, n) / n
        return w
