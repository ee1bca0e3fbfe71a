// The controller stack of controllers/path_following.py, one control instant, in C.
//
// snake_control evaluates, from the MuJoCo state in d, exactly what PathFollowingController computes in
// Python, in the same order, with each part's C kernel (_cparts.c) or, for a part that has none, a call
// back into its Python implementation (the hooks of snake_control_t):
//
//   state     theta = tail sums of q + theta_N, cm, cm', theta_bar, theta_bar'        (eqs. 1-7)
//   dynamics  M from mj_fullM, h = qfrc_bias - tau_f, tau_f = sum_b J_b^T F_b (MuJoCo's point Jacobian,
//             from cdof) of the plant's friction (xfrc_applied) or, with a nominal model, the controller's own;
//             PFL terms: Schur complement, offset (eq. 21), beta and f_N (eq. 22b)
//   guidance  gamma* (the path's projection, hinted by the previous one), e, then the guidance part
//             -> theta_d; theta~ = wrap(theta_d - theta_bar)                                (eqs. 57-58)
//   gait      the gait part -> S, S', S''                                                     (eq. 28)
//   heading   the heading part -> phi0, phi0', phi0''
//   joint     the joint part -> tau; the paper's (pfl): vartheta = q_ref'' + k_d (q_ref' - q')
//             + k_p (q_ref - q) (eq. 29), tau = Schur vartheta + offset (eq. 21)
//
// It writes the torques into d->ctrl at the motors' ids and one row of the run's sample table (the
// signals of snake_mj/signals.py) into out. It never steps. Two entries:
//
// * snake_control(h, t): called by the loop between steps. It runs MuJoCo's position and velocity stages
//   on d and writes the friction (as snake_mj.Plant.dynamics does for the Python controller), then
//   evaluates.
// * snake_control_in_step(m, d): the stage hook registered with the friction callback; it evaluates only
//   when the loop has armed it (d->userdata, see _csnake.h), i.e. in the first forward pass of the step
//   that follows control instant k, where MuJoCo has just computed the position and velocity stages and
//   the friction at exactly the state of t_k. The torques then act on the whole step as a zero-order
//   hold, and the forward pass MuJoCo makes anyway is not repeated.
//
// The userdata names a controller by a slot number, not an address: snake_control_attach registers a
// handle under a slot, and the hook evaluates only handles found there for this very model (and data),
// so a stale or forged userdata is refused (SNAKE_MISMATCH), never dereferenced.
//
// MuJoCo functions are reached through pointers handed over once by snake_control_bind (from the
// libmujoco the Python bindings loaded), so the library still has no link-time dependency on MuJoCo.
// The configuration is a flat array of doubles written by snake_mj/ccontrol.py; snake_control_check
// validates it against the model once, so the evaluation itself trusts it.

#include <math.h>
#include <stdint.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "_csnake.h"

#define SNAKE_CONTROL_FORMAT 3
// N <= SNAKE_MAX_LINKS keeps every size and offset the evaluation computes in int ((N + 2)^2 doubles of
// the mass matrix ~ 1e8); the sizes themselves are computed in 64 bits and refused (-1) beyond it.
#define SNAKE_MAX_LINKS 10000
// the largest configuration snake_control_check reads (entries are indexed in int)
#define SNAKE_MAX_CONFIG (1LL << 30)

// layout of the configuration (format 3); keep in sync with snake_mj/ccontrol.py (_HEADER)
enum {
  K_FORMAT = 0,
  K_NLINKS,                            // N
  K_ROOT_QX, K_ROOT_QY, K_ROOT_QYAW,   // qpos addresses of the root's x, y, yaw
  K_ROOT_VX, K_ROOT_VY, K_ROOT_VYAW,   // dof addresses of the same
  K_KP, K_KD,                          // joint law gains [1/s^2, 1/s]
  K_CONTROL_PERIOD,                    // [s]
  K_PATH, K_PATH_AT, K_PATH_N,         // kernel (or SNAKE_NONE, SNAKE_HOOK), parameters at, count
  K_GUIDANCE, K_GUIDANCE_AT, K_GUIDANCE_N, K_GUIDANCE_MEM,   // ... and memory at (in mem)
  K_HEADING, K_HEADING_AT, K_HEADING_N, K_HEADING_MEM,
  K_GAIT, K_GAIT_AT, K_GAIT_N,
  K_NOMINAL_FRICTION,                  // 1: the PFL uses the controller's robot model's friction
  K_ROBOT_AT,                          // the controller's robot model (ROBOT layout of _cgen.h)
  K_ARRAYS_AT,                         // joint qpos (N-1), joint dofs (N-1), motors (N-1), a_j (N)
  K_MEM_SIZE,                          // doubles of mem
  K_SIZE,                              // doubles of the whole configuration
  K_JOINT, K_JOINT_AT, K_JOINT_N,      // the joint law's kernel (always one), parameters at, count
  K_HEADER
};

// mem: [hint valid, hint, then the parts' memories]
enum { M_HINT_VALID = 0, M_HINT, M_STACK };

static struct {
  void (*fwd_position)(const mjModel*, mjData*);
  void (*fwd_velocity)(const mjModel*, mjData*);
  void (*full_m)(const mjModel*, const mjData*, mjtNum*);
} mj;

static snake_control_t* slots[SNAKE_MAX_SLOTS];

SNAKE_EXPORT int snake_control_format(void) { return SNAKE_CONTROL_FORMAT; }
SNAKE_EXPORT int snake_control_header(void) { return K_HEADER; }
SNAKE_EXPORT int snake_control_userdata(void) { return SNAKE_CONTROL_USERDATA; }
SNAKE_EXPORT double snake_control_userdata_magic(void) { return SNAKE_USERDATA_MAGIC; }
SNAKE_EXPORT int snake_control_max_slots(void) { return SNAKE_MAX_SLOTS; }
SNAKE_EXPORT const char* snake_layouts_hash(void) { return SNAKE_LAYOUTS_HASH; }

void snake_control_in_step(const mjModel* m, mjData* d);

// Hand over mj_fwdPosition, mj_fwdVelocity and mj_fullM, and register the in-step evaluation as the
// friction callback's stage hook; 0 on success.
SNAKE_EXPORT int snake_control_bind(void* fwd_position, void* fwd_velocity, void* full_m) {
  if (!fwd_position || !fwd_velocity || !full_m) {
    return 1;
  }
  mj.fwd_position = (void (*)(const mjModel*, mjData*))fwd_position;
  mj.fwd_velocity = (void (*)(const mjModel*, mjData*))fwd_velocity;
  mj.full_m = (void (*)(const mjModel*, const mjData*, mjtNum*))full_m;
  snake_set_stage_hook(snake_control_in_step);
  return 0;
}

// Put handle h in slot (0 <= slot < SNAKE_MAX_SLOTS; NULL frees it); 0 on success. Slots are handed out
// by snake_mj/ccontrol.py under a lock.
SNAKE_EXPORT int snake_control_attach(int slot, snake_control_t* h) {
  if (slot < 0 || slot >= SNAKE_MAX_SLOTS) return 1;
  slots[slot] = h;
  return 0;
}

long long snake_layout_offsets(const int* widths, int count, int n, int* off) {
  long long at = 0, j = n - 1;
  if (n < 2) return -1;
  for (int i = 0; i < count; i++) {
    if (at > INT32_MAX) return -1;  // the offsets are ints
    off[i] = (int)at;
    switch (widths[i]) {
      case W1: at += 1; break;
      case W2: at += 2; break;
      case WJ: at += j; break;
      case WN: at += n; break;
      case WJJ: at += j * j; break;
      default: return -1;
    }
  }
  return at;
}

// Doubles of the record (one row of SIGNALS) for n links, or -1 if n is out of range.
SNAKE_EXPORT long long snake_control_record_size(int n) {
  int off[SIG_COUNT];
  if (n < 2 || n > SNAKE_MAX_LINKS) return -1;
  return snake_layout_offsets(SIG_WIDTHS, SIG_COUNT, n, off);
}

// Doubles of work space for nv dofs and n links, or -1 if out of range (computed without overflow).
SNAKE_EXPORT long long snake_control_work_size(int nv, int n) {
  int off[HIN_COUNT];
  if (n < 2 || n > SNAKE_MAX_LINKS || nv != n + 2) return -1;
  const long long v = nv, j = n - 1;
  const long long hin = snake_layout_offsets(HIN_WIDTHS, HIN_COUNT, n, off);
  if (hin < 0) return -1;
  // M, theta', vartheta, h, tau_f, friction forces (2N), G (3 (N-1)), the hooks' in/out buffers
  return v * v + n + j + 2 * v + 2 * (long long)n + 3 * j + hin + HOUT_COUNT + GIN_COUNT + 2 +
         GOUT_COUNT + 1 + 3 * j + 16;
}

static int is_index(double x, long long bound) {
  return x >= 0 && x < (double)bound && x == floor(x);
}
static int is_int_in(double x, double lo, double hi) { return x >= lo && x <= hi && x == floor(x); }

// 0 if cfg (ncfg doubles) is a valid format-2 configuration for model m, else the offending entry + 1
// (entries past the header count from K_HEADER).
SNAKE_EXPORT int snake_control_check(const mjModel* m, const double* cfg, long long ncfg) {
  if (!m || !cfg || ncfg < K_HEADER || cfg[K_FORMAT] != SNAKE_CONTROL_FORMAT) return K_FORMAT + 1;
  if (ncfg > SNAKE_MAX_CONFIG) return K_SIZE + 1;
  if (cfg[K_SIZE] != (double)ncfg) return K_SIZE + 1;
  const double nd = cfg[K_NLINKS];
  if (!is_int_in(nd, 2, SNAKE_MAX_LINKS)) return K_NLINKS + 1;
  const int n = (int)nd, nj = n - 1;
  if (m->nv != n + 2) return K_NLINKS + 1;
  for (int k = K_ROOT_QX; k <= K_ROOT_QYAW; k++) if (!is_index(cfg[k], m->nq)) return k + 1;
  for (int k = K_ROOT_VX; k <= K_ROOT_VYAW; k++) if (!is_index(cfg[k], m->nv)) return k + 1;
  for (int k = K_KP; k <= K_CONTROL_PERIOD; k++) if (!isfinite(cfg[k])) return k + 1;
  if (!(cfg[K_CONTROL_PERIOD] > 0)) return K_CONTROL_PERIOD + 1;
  if (!is_int_in(cfg[K_MEM_SIZE], M_STACK, 1e9)) return K_MEM_SIZE + 1;
  const long long mem = (long long)cfg[K_MEM_SIZE];
  // every block lies inside the configuration
  struct { int kernel, at, count, nkernels; } parts[4] = {
      {K_PATH, K_PATH_AT, K_PATH_N, SNAKE_NPATHS},
      {K_GUIDANCE, K_GUIDANCE_AT, K_GUIDANCE_N, SNAKE_NGUIDANCES},
      {K_HEADING, K_HEADING_AT, K_HEADING_N, SNAKE_NHEADINGS},
      {K_GAIT, K_GAIT_AT, K_GAIT_N, SNAKE_NGAITS}};
  for (int i = 0; i < 4; i++) {
    const double kern = cfg[parts[i].kernel];
    if (!is_int_in(kern, SNAKE_HOOK, parts[i].nkernels - 1)) return parts[i].kernel + 1;
    if (!is_int_in(cfg[parts[i].at], K_HEADER, (double)ncfg)) return parts[i].at + 1;
    if (!is_int_in(cfg[parts[i].count], 0, (double)ncfg - cfg[parts[i].at])) return parts[i].count + 1;
    const double* p = cfg + (long long)cfg[parts[i].at];
    const int np = (int)cfg[parts[i].count];
    int bad = 0;
    if (kern >= 0) {
      const int id = (int)kern;
      bad = i == 0 ? SNAKE_PATHS[id].check(p, np)
                   : i == 1 ? SNAKE_GUIDANCES[id].check(p, np)
                            : i == 2 ? SNAKE_HEADINGS[id].check(p, np) : SNAKE_GAITS[id].check(p, np);
    }
    if (bad) return (int)cfg[parts[i].at] + bad;
  }
  if (!is_int_in(cfg[K_JOINT], 0, SNAKE_NJOINTS - 1)) return K_JOINT + 1;
  if (!is_int_in(cfg[K_JOINT_AT], K_HEADER, (double)ncfg)) return K_JOINT_AT + 1;
  if (!is_int_in(cfg[K_JOINT_N], 0, (double)ncfg - cfg[K_JOINT_AT])) return K_JOINT_N + 1;
  {
    const int bad = SNAKE_JOINTS[(int)cfg[K_JOINT]].check(cfg + (long long)cfg[K_JOINT_AT], (int)cfg[K_JOINT_N]);
    if (bad) return (int)cfg[K_JOINT_AT] + bad;
  }
  if (cfg[K_GAIT] == SNAKE_NONE || cfg[K_HEADING] == SNAKE_NONE) return K_GAIT + 1;
  if ((cfg[K_PATH] == SNAKE_NONE) != (cfg[K_GUIDANCE] == SNAKE_NONE)) return K_GUIDANCE + 1;
  // memories
  const struct { int kernel, at, count, mem; } stateful[2] = {
      {K_GUIDANCE, K_GUIDANCE_AT, K_GUIDANCE_N, K_GUIDANCE_MEM},
      {K_HEADING, K_HEADING_AT, K_HEADING_N, K_HEADING_MEM}};
  for (int i = 0; i < 2; i++) {
    const int kern = (int)cfg[stateful[i].kernel];
    if (!is_int_in(cfg[stateful[i].mem], M_STACK, (double)mem)) return stateful[i].mem + 1;
    if (kern >= 0) {
      const double* p = cfg + (long long)cfg[stateful[i].at];
      const int np = (int)cfg[stateful[i].count];
      const int need = i == 0 ? SNAKE_GUIDANCES[kern].memory(p, np) : SNAKE_HEADINGS[kern].memory(p, np);
      if (cfg[stateful[i].mem] + need > (double)mem) return stateful[i].mem + 1;
    }
  }
  if (!(cfg[K_NOMINAL_FRICTION] == 0 || cfg[K_NOMINAL_FRICTION] == 1)) return K_NOMINAL_FRICTION + 1;
  if (!is_int_in(cfg[K_ROBOT_AT], K_HEADER, (double)ncfg - ROB_COUNT)) return K_ROBOT_AT + 1;
  const double* robot = cfg + (long long)cfg[K_ROBOT_AT];
  for (int k = 0; k < ROB_COUNT; k++) if (!isfinite(robot[k])) return (int)cfg[K_ROBOT_AT] + k + 1;
  if (robot[ROB_N_LINKS_AT] != nd || !(robot[ROB_COULOMB_SMOOTHING_AT] > 0)) return (int)cfg[K_ROBOT_AT] + 1;
  if (!is_int_in(cfg[K_ARRAYS_AT], K_HEADER, (double)ncfg - (3.0 * nj + n))) return K_ARRAYS_AT + 1;
  const int at = (int)cfg[K_ARRAYS_AT];
  const double* arr = cfg + at;
  for (int i = 0; i < nj; i++) {
    if (!is_index(arr[i], m->nq)) return at + i + 1;
    if (!is_index(arr[nj + i], m->nv)) return at + nj + i + 1;
    if (!is_index(arr[2 * nj + i], m->nu)) return at + 2 * nj + i + 1;
  }
  for (int j = 0; j < n; j++) if (!isfinite(arr[3 * nj + j])) return at + 3 * nj + j + 1;
  return 0;
}

// Initial memory: no hint, and each stateful kernel's own initial state.
SNAKE_EXPORT void snake_control_reset(const double* cfg, double* mem) {
  if (!cfg || !mem) return;
  memset(mem, 0, sizeof(double) * (size_t)cfg[K_MEM_SIZE]);
  if (cfg[K_GUIDANCE] >= 0) {
    const int id = (int)cfg[K_GUIDANCE];
    SNAKE_GUIDANCES[id].init(cfg + (long long)cfg[K_GUIDANCE_AT], (int)cfg[K_GUIDANCE_N],
                             mem + (long long)cfg[K_GUIDANCE_MEM]);
  }
  if (cfg[K_HEADING] >= 0) {
    const int id = (int)cfg[K_HEADING];
    SNAKE_HEADINGS[id].init(cfg + (long long)cfg[K_HEADING_AT], (int)cfg[K_HEADING_N],
                            mem + (long long)cfg[K_HEADING_MEM]);
  }
}

// Memory a kernel needs (for the configuration): kind 1 guidance, 2 heading; -1 for an unknown kernel.
// (-1 too for parameters the kernel refuses: its memory function may read them.)
SNAKE_EXPORT int snake_kernel_memory(int kind, int id, const double* p, int np) {
  if (np < 0 || (np > 0 && !p)) return -1;
  if (kind == 1 && id >= 0 && id < SNAKE_NGUIDANCES) {
    return SNAKE_GUIDANCES[id].check(p, np) ? -1 : SNAKE_GUIDANCES[id].memory(p, np);
  }
  if (kind == 2 && id >= 0 && id < SNAKE_NHEADINGS) {
    return SNAKE_HEADINGS[id].check(p, np) ? -1 : SNAKE_HEADINGS[id].memory(p, np);
  }
  return -1;
}

// Inverse of the symmetric 3x3 matrix s (row-major) by cofactors; 0 unless positive determinant.
static int inv_spd3(const double* s, double* inv) {
  double a = s[0], b = s[1], c = s[2], d = s[4], e = s[5], f = s[8];
  double A = d * f - e * e, B = c * e - b * f, C = b * e - c * d;
  double det = a * A + b * B + c * C;
  if (!(det > 0.0)) return 0;
  double D = a * f - c * c, E = b * c - a * e, F = a * d - b * b;
  inv[0] = A / det; inv[1] = B / det; inv[2] = C / det;
  inv[3] = B / det; inv[4] = D / det; inv[5] = E / det;
  inv[6] = C / det; inv[7] = E / det; inv[8] = F / det;
  return 1;
}

// MuJoCo's instability warnings or a non-finite state: the code, else SNAKE_OK.
static int check_state(const mjModel* m, const mjData* d) {
  if (d->warning[mjWARN_BADQPOS].number || d->warning[mjWARN_BADQVEL].number ||
      d->warning[mjWARN_BADQACC].number || d->warning[mjWARN_BADCTRL].number) {
    return SNAKE_WARNED;
  }
  for (int i = 0; i < m->nq; i++) {
    if (!isfinite(d->qpos[i])) return SNAKE_STATE_NONFINITE;
  }
  for (int i = 0; i < m->nv; i++) {
    if (!isfinite(d->qvel[i])) return SNAKE_STATE_NONFINITE;
  }
  return SNAKE_OK;
}

// tau += J(p)^T f: the generalized force of the world force f (no torque) at the world point p of body
// b, as mj_applyFT computes it, from MuJoCo's Jacobian of the point (mj_jac: column i, for each dof i on
// the path from b to the world, is lin_i + ang_i x (p - c) with (ang_i, lin_i) = cdof_i and c the subtree
// CM of b's root), written as f . lin_i + ang_i . ((p - c) x f). Needs the position stage (cdof,
// subtree_com). About a quarter of mj_applyFT's cost, which builds the whole 3 x nv Jacobians first.
static void add_point_force(const mjModel* m, const mjData* d, int b, const double* f, const double* p,
                            double* tau) {
  while (b > 0 && m->body_dofnum[b] == 0) b = m->body_parentid[b];  // the first body with dofs
  if (b <= 0) return;
  const mjtNum* c = d->subtree_com + 3 * m->body_rootid[b];
  const double r[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
  const double rf[3] = {r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]};
  for (int i = m->body_dofadr[b] + m->body_dofnum[b] - 1; i >= 0; i = m->dof_parentid[i]) {
    const mjtNum* cd = d->cdof + 6 * i;
    tau[i] += cd[0] * rf[0] + cd[1] * rf[1] + cd[2] * rf[2] + cd[3] * f[0] + cd[4] * f[1] + cd[5] * f[2];
  }
}

// The controller at time t; MuJoCo's position and velocity stages and the friction must be current.
static int evaluate(const snake_control_t* h, mjData* d, double t) {
  const mjModel* m = h->m;
  const double* cfg = h->cfg;
  double* out = h->out;
  double* mem = h->mem;
  const int n = (int)cfg[K_NLINKS], nj = n - 1, nv = m->nv;
  const double* jq = cfg + (long long)cfg[K_ARRAYS_AT];
  const double* jv = jq + nj;
  const double* motor = jv + nj;
  const double* a = motor + nj;
  // the layouts' offsets depend on N only: kept per thread from the last call (a batch's threads each
  // evaluate snakes of one N)
  static _Thread_local int layout_n = 0, sig[SIG_COUNT], hin_off[HIN_COUNT];
  if (layout_n != n) {
    snake_layout_offsets(SIG_WIDTHS, SIG_COUNT, n, sig);
    snake_layout_offsets(HIN_WIDTHS, HIN_COUNT, n, hin_off);
    layout_n = n;
  }
  double* tau = out + sig[SIG_TORQUES];
  double* q_ref = out + sig[SIG_Q_REF];
  double* q = out + sig[SIG_JOINT_ANGLES];
  double* qd = out + sig[SIG_JOINT_RATES];
  double* theta = out + sig[SIG_LINK_ANGLES];

  // work
  double* mass = h->work;                // nv x nv
  double* theta_dot = mass + nv * nv;    // N
  double* vartheta = theta_dot + n;      // N-1
  double* hvec = vartheta + nj;          // h = qfrc_bias - tau_f (nv)
  double* tau_f = hvec + nv;             // sum_b J_b^T F_b (nv)
  double* forces = tau_f + nv;           // friction forces of the links (2N)
  double* G = forces + 2 * n;            // M_au M_uu^-1 (N-1 x 3)
  double* hin = G + 3 * nj;              // HEADING_IN
  double* hout = hin + hin_off[HIN_COUNT - 1] + nj;  // after "offset" (width J), HEADING_OUT
  double* gin = hout + HOUT_COUNT;       // GUIDANCE_IN
  double* gout = gin + GIN_COUNT + 2;    // GUIDANCE_OUT
  double* ain = gout + GOUT_COUNT;       // GAIT_IN (1), then GAIT_OUT: S, S', S'' in hin

  // state in the paper's coordinates (snake_mj.Plant.state_arrays)
  const int rqx = (int)cfg[K_ROOT_QX], rqy = (int)cfg[K_ROOT_QY], rqt = (int)cfg[K_ROOT_QYAW];
  const int rvx = (int)cfg[K_ROOT_VX], rvy = (int)cfg[K_ROOT_VY], rvt = (int)cfg[K_ROOT_VYAW];
  for (int i = 0; i < nj; i++) {
    q[i] = d->qpos[(int)jq[i]];
    qd[i] = d->qvel[(int)jv[i]];
  }
  double sum = d->qpos[rqt], sum_dot = d->qvel[rvt];
  theta[n - 1] = sum;
  theta_dot[n - 1] = sum_dot;
  for (int i = nj - 1; i >= 0; i--) {  // theta_i = theta_N + sum_{t >= i} q_t
    sum += q[i];
    sum_dot += qd[i];
    theta[i] = sum;
    theta_dot[i] = sum_dot;
  }
  double acs = 0, ass = 0, acd = 0, asd = 0, th = 0, thd = 0;
  for (int j = 0; j < n; j++) {
    double c = cos(theta[j]), s = sin(theta[j]);
    acs += a[j] * c;
    ass += a[j] * s;
    acd += a[j] * c * theta_dot[j];
    asd += a[j] * s * theta_dot[j];
    th += theta[j];
    thd += theta_dot[j];
  }
  const double cmx = d->qpos[rqx] - acs, cmy = d->qpos[rqy] - ass;
  const double cmvx = d->qvel[rvx] + asd, cmvy = d->qvel[rvy] - acd;
  const double heading = th / n, heading_rate = thd / n;
  out[sig[SIG_T]] = t;
  out[sig[SIG_CM]] = cmx;
  out[sig[SIG_CM] + 1] = cmy;
  out[sig[SIG_CM_VELOCITY]] = cmvx;
  out[sig[SIG_CM_VELOCITY] + 1] = cmvy;
  out[sig[SIG_HEADING]] = heading;
  out[sig[SIG_HEADING_RATE]] = heading_rate;

  // dynamics (snake_mj.Plant.dynamics): M, qfrc_bias, and tau_f as MuJoCo maps the link friction
  mj.full_m(m, d, mass);
  memset(tau_f, 0, sizeof(double) * nv);
  const mjtNum* fp = snake_friction_params(m);
  if (fp) {
    const int nb = (int)fp[1], first = (int)fp[2];  // the numeric's N and first link body
    if (cfg[K_NOMINAL_FRICTION] != 0) {  // the controller's model of the friction (normal force m g cos i)
      const double* r = cfg + (long long)cfg[K_ROBOT_AT];
      const double mg = r[ROB_LINK_MASS_AT] * r[ROB_GRAVITY_AT] * cos(r[ROB_INCLINE_AT]);
      snake_link_forces(m, d, first, nb, r[ROB_C_T_AT], r[ROB_C_N_AT], mg * r[ROB_MU_T_AT],
                        mg * r[ROB_MU_N_AT], r[ROB_COULOMB_SMOOTHING_AT], forces);
    } else {  // the plant's, as the callback wrote it
      for (int k = 0; k < nb; k++) {
        forces[2 * k] = d->xfrc_applied[6 * (first + k)];
        forces[2 * k + 1] = d->xfrc_applied[6 * (first + k) + 1];
      }
    }
    for (int k = 0; k < nb; k++) {
      const double f[3] = {forces[2 * k], forces[2 * k + 1], 0.0};
      add_point_force(m, d, first + k, f, d->xipos + 3 * (first + k), tau_f);
    }
  }
  for (int i = 0; i < nv; i++) hvec[i] = d->qfrc_bias[i] - tau_f[i];
  if (cfg[K_NOMINAL_FRICTION] != 0 && fp) {
    // the controller's model of the ground: qfrc_bias holds the plant's gravity; a model with another
    // gravity (flat, where the plant is inclined) gets sum_b J_b^T m_b (g_plant - g_model) added
    // (snake_mj.Plant.gravity_difference); the friction forces' buffer is free again and holds it
    const double* r = cfg + (long long)cfg[K_ROBOT_AT];
    double gm[3] = {0.0, 0.0, 0.0};
    if (r[ROB_INCLINE_AT] != 0.0) {  // SnakeParams.gravity_vector
      const double g = r[ROB_GRAVITY_AT], inc = r[ROB_INCLINE_AT], dir = r[ROB_INCLINE_DIRECTION_AT];
      gm[0] = g * sin(inc) * cos(dir);
      gm[1] = g * sin(inc) * sin(dir);
      gm[2] = -g * cos(inc);
    }
    const double dg[3] = {m->opt.gravity[0] - gm[0], m->opt.gravity[1] - gm[1], m->opt.gravity[2] - gm[2]};
    if (dg[0] != 0.0 || dg[1] != 0.0 || dg[2] != 0.0) {
      const int nb = (int)fp[1], first = (int)fp[2];
      double* grav = forces;  // nv <= 2N doubles
      memset(grav, 0, sizeof(double) * nv);
      for (int k = 0; k < nb; k++) {
        const int b = first + k;
        const double f[3] = {m->body_mass[b] * dg[0], m->body_mass[b] * dg[1], m->body_mass[b] * dg[2]};
        add_point_force(m, d, b, f, d->xipos + 3 * b, grav);
      }
      for (int i = 0; i < nv; i++) hvec[i] += grav[i];
    }
  }

  // PFL terms (eqs. 21-22): G = M_au M_uu^-1, Schur = M_aa - G M_ua, offset = h_a - G h_u,
  // beta = w_a - G w_u, f_N = -w_u^T M_uu^-1 h_u with w the heading weights (eq. 7): w_u = (0, 0, 1),
  // w_a,i = i / N
  const int u[3] = {rvx, rvy, rvt};
  double muu[9], minv[9];
  for (int r = 0; r < 3; r++) {
    for (int c = 0; c < 3; c++) muu[3 * r + c] = mass[u[r] * nv + u[c]];
  }
  if (!inv_spd3(muu, minv)) return SNAKE_SINGULAR;
  const double hu[3] = {hvec[u[0]], hvec[u[1]], hvec[u[2]]};
  double* schur = hin + hin_off[HIN_SCHUR];
  double* offset = hin + hin_off[HIN_OFFSET];
  double* beta = hin + hin_off[HIN_BETA];
  double sum_beta = 0;
  for (int i = 0; i < nj; i++) {
    const double* row = mass + (int)jv[i] * nv;
    double* g = G + 3 * i;
    for (int c = 0; c < 3; c++) {
      g[c] = row[u[0]] * minv[c] + row[u[1]] * minv[3 + c] + row[u[2]] * minv[6 + c];
    }
    for (int j = 0; j < nj; j++) {
      const double* row_j = mass + (int)jv[j] * nv;
      schur[i * nj + j] = row[(int)jv[j]] - (g[0] * row_j[u[0]] + g[1] * row_j[u[1]] + g[2] * row_j[u[2]]);
    }
    offset[i] = hvec[(int)jv[i]] - (g[0] * hu[0] + g[1] * hu[1] + g[2] * hu[2]);
    beta[i] = (double)(i + 1) / n - g[2];
    sum_beta += beta[i];
  }
  const double f_n = -(minv[6] * hu[0] + minv[7] * hu[1] + minv[8] * hu[2]);

  // guidance (eqs. 57-58)
  double theta_d = NAN, heading_error = NAN, e = NAN, gamma = NAN, gamma_star = NAN;
  double theta_d_dot = NAN, theta_d_ddot = NAN;
  if (cfg[K_PATH] != SNAKE_NONE) {
    const snake_path path = {(int)cfg[K_PATH], cfg + (long long)cfg[K_PATH_AT], (int)cfg[K_PATH_N],
                             h->path_hook};
    int code = snake_path_project(&path, cmx, cmy, mem[M_HINT_VALID] != 0, mem[M_HINT], &gamma_star);
    if (code) return SNAKE_HOOK_FAILED;
    double point[2], tangent[2];
    if (snake_path_point(&path, gamma_star, point) || snake_path_tangent(&path, gamma_star, tangent)) {
      return SNAKE_HOOK_FAILED;
    }
    // e = (p - p_d(gamma*)) . n, n the left unit normal (-t_y, t_x) / |t|
    const double len = hypot(tangent[0], tangent[1]);
    e = (cmx - point[0]) * (-tangent[1] / len) + (cmy - point[1]) * (tangent[0] / len);
    mem[M_HINT_VALID] = 1;
    mem[M_HINT] = gamma_star;
    gin[GIN_T_AT] = t;
    gin[GIN_CONTROL_PERIOD_AT] = cfg[K_CONTROL_PERIOD];
    gin[GIN_CM_AT] = cmx;
    gin[GIN_CM_AT + 1] = cmy;
    gin[GIN_CM_VELOCITY_AT] = cmvx;
    gin[GIN_CM_VELOCITY_AT + 1] = cmvy;
    gin[GIN_HEADING_AT] = heading;
    gin[GIN_HEADING_RATE_AT] = heading_rate;
    gin[GIN_GAMMA_CLOSEST_AT] = gamma_star;
    gin[GIN_CROSS_TRACK_AT] = e;
    if (cfg[K_GUIDANCE] == SNAKE_HOOK) {
      code = h->guidance_hook(gin, gout);
    } else {
      const int id = (int)cfg[K_GUIDANCE];
      code = SNAKE_GUIDANCES[id].eval(cfg + (long long)cfg[K_GUIDANCE_AT], (int)cfg[K_GUIDANCE_N],
                                      mem + (long long)cfg[K_GUIDANCE_MEM], &path, gin, gout);
    }
    if (code) return SNAKE_HOOK_FAILED;
    theta_d = gout[GOUT_THETA_D_AT];
    gamma = gout[GOUT_GAMMA_AT];
    theta_d_dot = gout[GOUT_THETA_D_DOT_AT];
    theta_d_ddot = gout[GOUT_THETA_D_DDOT_AT];
    heading_error = snake_wrap_pi(theta_d - heading);
  }

  // gait (eq. 28 without the offset): S, S', S'' into the heading law's inputs
  double* S = hin + hin_off[HIN_S];
  double* S_dot = hin + hin_off[HIN_S_DOT];
  double* S_ddot = hin + hin_off[HIN_S_DDOT];
  if (cfg[K_GAIT] == SNAKE_HOOK) {
    ain[0] = t;
    // the hook writes S, S', S'' one after the other, as hin holds them
    if (h->gait_hook(ain, S)) return SNAKE_HOOK_FAILED;
  } else {
    SNAKE_GAITS[(int)cfg[K_GAIT]].eval(cfg + (long long)cfg[K_GAIT_AT], (int)cfg[K_GAIT_N], t, nj, S, S_dot,
                                      S_ddot);
  }

  // heading law: the offset phi0 and its derivatives
  hin[HIN_T_AT] = t;
  hin[HIN_CONTROL_PERIOD_AT] = cfg[K_CONTROL_PERIOD];
  hin[HIN_THETA_D_AT] = theta_d;
  hin[HIN_THETA_D_DOT_AT] = theta_d_dot;
  hin[HIN_THETA_D_DDOT_AT] = theta_d_ddot;
  hin[HIN_HEADING_AT] = heading;
  hin[HIN_HEADING_RATE_AT] = heading_rate;
  hin[HIN_HEADING_ERROR_AT] = heading_error;
  hin[HIN_CROSS_TRACK_AT] = e;
  hin[HIN_GAMMA_CLOSEST_AT] = gamma_star;
  hin[HIN_CM_AT] = cmx;
  hin[HIN_CM_AT + 1] = cmy;
  hin[HIN_CM_VELOCITY_AT] = cmvx;
  hin[HIN_CM_VELOCITY_AT + 1] = cmvy;
  hin[HIN_F_N_AT] = f_n;
  memcpy(hin + hin_off[HIN_Q], q, sizeof(double) * nj);
  memcpy(hin + hin_off[HIN_Q_DOT], qd, sizeof(double) * nj);
  int code;
  if (cfg[K_HEADING] == SNAKE_HOOK) {
    code = h->heading_hook(hin, hout);
  } else {
    const int id = (int)cfg[K_HEADING];
    code = SNAKE_HEADINGS[id].eval(cfg + (long long)cfg[K_HEADING_AT], (int)cfg[K_HEADING_N],
                                   mem + (long long)cfg[K_HEADING_MEM], hin, hin_off, nj, hout);
  }
  if (code) return SNAKE_HOOK_FAILED;
  const double phi0 = hout[HOUT_PHI0_AT], phi0_dot = hout[HOUT_PHI0_DOT_AT];
  const double phi0_ddot = hout[HOUT_PHI0_DDOT_AT];

  // the joint reference (eq. 28) and the joint law (by default eq. 29 with PFL, eq. 21); theta' and the
  // friction forces' buffer are free again and hold q_ref' and q_ref''
  double* q_ref_dot = theta_dot;
  double* q_ref_ddot = forces;
  for (int i = 0; i < nj; i++) {
    q_ref[i] = S[i] + phi0;
    q_ref_dot[i] = S_dot[i] + phi0_dot;
    q_ref_ddot[i] = S_ddot[i] + phi0_ddot;
  }
  SNAKE_JOINTS[(int)cfg[K_JOINT]].eval(cfg + (long long)cfg[K_JOINT_AT], (int)cfg[K_JOINT_N], nj, q_ref,
                                       q_ref_dot, q_ref_ddot, q, qd, cfg[K_KP], cfg[K_KD], schur, offset,
                                       vartheta, tau);
  // the contact signals are the loop's (snake_mj.contacts, from the last completed step): zero here
  memset(out + sig[SIG_CONTACT_COUNT], 0, sizeof(double) * (size_t)(1 + 7 * n));
  out[sig[SIG_PHI0]] = phi0;
  out[sig[SIG_THETA_D]] = theta_d;
  out[sig[SIG_HEADING_ERROR]] = heading_error;
  out[sig[SIG_CROSS_TRACK]] = e;
  out[sig[SIG_GAMMA]] = gamma;
  out[sig[SIG_GAMMA_CLOSEST]] = gamma_star;
  out[sig[SIG_SUM_BETA]] = sum_beta;
  out[sig[SIG_PHI0_DEMANDED]] = hout[HOUT_PHI0_DEMANDED_AT];
  // what the actuators apply: the demand clamped to the motors' ranges (MuJoCo's ctrl and force range)
  double* applied = out + sig[SIG_APPLIED_TORQUES];
  for (int i = 0; i < nj; i++) {
    const int u = (int)motor[i];
    double f = tau[i];
    if (m->actuator_ctrllimited[u]) {
      f = fmin(fmax(f, m->actuator_ctrlrange[2 * u]), m->actuator_ctrlrange[2 * u + 1]);
    }
    if (m->actuator_forcelimited[u]) {
      f = fmin(fmax(f, m->actuator_forcerange[2 * u]), m->actuator_forcerange[2 * u + 1]);
    }
    applied[i] = f;
  }
  for (int i = 0; i < nj; i++) {
    if (!isfinite(tau[i])) return SNAKE_TORQUE_NONFINITE;
  }
  for (int i = 0; i < nj; i++) d->ctrl[(int)motor[i]] = tau[i];
  return SNAKE_OK;
}

// 0 unless handle h can be evaluated on model m and data d: its buffers are there, it is for this model
// (and data, unless it serves any data of the model), and every part its configuration calls back in
// Python has its hook (a configuration alone cannot tell; a NULL hook would be called).
static int handle_mismatch(const snake_control_t* h, const mjModel* m, const mjData* d) {
  if (!h || !h->m || !h->cfg || !h->mem || !h->out || !h->work || !d) return 1;
  if (h->m != m || (h->d != NULL && h->d != d)) return 1;
  const double* cfg = h->cfg;
  if (cfg[K_PATH] == SNAKE_HOOK && !h->path_hook) return 1;
  if (cfg[K_GUIDANCE] == SNAKE_HOOK && !h->guidance_hook) return 1;
  if (cfg[K_HEADING] == SNAKE_HOOK && !h->heading_hook) return 1;
  if (cfg[K_GAIT] == SNAKE_HOOK && !h->gait_hook) return 1;
  return 0;
}

SNAKE_EXPORT int snake_control(const snake_control_t* h, double t) {
  if (!mj.full_m) return SNAKE_UNBOUND;
  if (!h || handle_mismatch(h, h->m, h->d)) return SNAKE_MISMATCH;
  int code = check_state(h->m, h->d);
  if (code != SNAKE_OK) return code;
  mj.fwd_position(h->m, h->d);
  mj.fwd_velocity(h->m, h->d);
  snake_friction_write(h->m, h->d);
  return evaluate(h, h->d, t);
}

void snake_control_in_step(const mjModel* m, mjData* d) {
  if (m->nuserdata < SNAKE_USERDATA) return;
  mjtNum* ud = d->userdata;
  if (ud[U_MAGIC] != SNAKE_USERDATA_MAGIC || !(ud[U_TICK] >= 0)) return;
  const double t = ud[U_TICK] * ud[U_PERIOD];
  const double slot = ud[U_SLOT];
  ud[U_TICK] = -1;  // once: the later stages of the step keep the torques (zero-order hold)
  const snake_control_t* h = is_int_in(slot, 0, SNAKE_MAX_SLOTS - 1) ? slots[(int)slot] : NULL;
  if (!mj.full_m) {
    ud[U_CODE] = SNAKE_UNBOUND;
  } else if (handle_mismatch(h, m, d)) {
    ud[U_CODE] = SNAKE_MISMATCH;
  } else {
    int code = check_state(m, d);
    ud[U_CODE] = code != SNAKE_OK ? code : evaluate(h, d, t);
  }
}
