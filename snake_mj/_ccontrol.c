// The path-following controller of controllers/path_following.py, one control instant, in C.
//
// snake_control() evaluates, from the MuJoCo state in d, exactly what PathFollowingController (or
// GaitController) computes in Python, for the parts that have a C form (controllers/native.py decides):
//
//   state    theta = tail sums of q + theta_N, cm, cm', theta_bar, theta_bar'      (eqs. 1-7)
//   guidance gamma* = closest point (line or circle), e = (p - p_d(gamma*)) . n,
//            gamma = gamma* + Delta / |dp_d/dgamma| (look-ahead) or gamma0 + rate t,
//            theta_d = atan2(p_d(gamma) - p)                                     (eqs. 57-58)
//   heading  theta~ = wrap(theta_d - theta_bar);
//            phi0 = -sat(k_p theta~ - k_d theta_bar') (saturated PD) or a constant
//   gait     S_i = alpha sin(omega t + (i-1) delta), S', S''                      (eq. 28)
//   joint    vartheta = q_ref'' + k_d (q_ref' - q') + k_p (q_ref - q)             (eq. 29)
//   PFL      M from mj_fullM, h = qfrc_bias - tau_f, tau_f = sum_b J_b^T F_b the link friction mapped
//            to the dofs by mj_applyFT (MuJoCo's own map of xfrc_applied), and
//            tau = (M_aa - M_au M_uu^-1 M_ua) vartheta + h_a - M_au M_uu^-1 h_u    (eq. 21)
//
// It writes the torques into d->ctrl at the motors' ids (what the Python loop does with the Python
// controller's return value) and a record of the internal signals into out. It never steps. Two entries:
//
// * snake_control(h, t): called by the loop between steps. It runs MuJoCo's position and velocity stages
//   on d and writes the friction (as snake_mj.Plant.dynamics does for the Python controller), then
//   evaluates.
// * snake_control_in_step(m, d): called by the friction callback inside every forward pass; it evaluates
//   only when the loop has armed it (d->userdata, see _csnake.h), i.e. in the first forward pass of the
//   step that follows control instant k, where MuJoCo has just computed the position and velocity
//   stages and the friction at exactly the state of t_k. The torques then act on the whole step as a
//   zero-order hold, as with snake_control, and the forward pass MuJoCo makes anyway is not repeated.
//
// MuJoCo functions are reached through pointers handed over once by snake_control_bind (from the
// libmujoco the Python bindings loaded), so the library still has no link-time dependency on MuJoCo.
// The configuration is a flat array of doubles written by controllers/native.py; snake_control_check
// validates it against the model once, so the evaluation itself trusts it.

#include <math.h>
#include <stdint.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "_csnake.h"

#ifndef M_PI  // not in strict C or MSVC's math.h
#define M_PI 3.14159265358979323846
#endif

// layout of the configuration (format 1); keep in sync with controllers/native.py
enum {
  K_FORMAT = 0,
  K_NLINKS,        // N
  K_ROOT_QX, K_ROOT_QY, K_ROOT_QYAW,   // qpos addresses of the root's x, y, yaw
  K_ROOT_VX, K_ROOT_VY, K_ROOT_VYAW,   // dof addresses of the same
  K_ALPHA, K_OMEGA, K_DELTA,           // serpenoid gait [rad, rad/s, rad]
  K_KP, K_KD,                          // joint law gains [1/s^2, 1/s]
  K_HEADING,       // HEADING_CONSTANT or HEADING_PD
  K_PHI0,          // the constant offset [rad] (HEADING_CONSTANT)
  K_HKP, K_HKD, K_PHI0_MAX,            // saturated PD [rad/rad, s, rad]
  K_PHI0_DEMANDED_DEFINED,             // 1: record phi0_demanded (PD), 0: NaN
  K_GUIDANCE,      // GUIDANCE_NONE or GUIDANCE_LOS
  K_GAMMA_LAW,     // GAMMA_LOOKAHEAD or GAMMA_RATE
  K_LOOKAHEAD,     // Delta [m]
  K_RATE, K_GAMMA0,
  K_PATH,          // PATH_LINE or PATH_CIRCLE
  K_PATH0, K_PATH1, K_PATH2, K_PATH3,  // line: origin x, y, direction x, y; circle: centre x, y, radius
  K_HEADER
  // then: joint qpos addresses (N-1), joint dof addresses (N-1), motor actuator ids (N-1),
  //       head offset coefficients a_j (N)
};

enum { HEADING_CONSTANT = 0, HEADING_PD = 1 };
enum { GUIDANCE_NONE = 0, GUIDANCE_LOS = 1 };
enum { GAMMA_LOOKAHEAD = 0, GAMMA_RATE = 1 };
enum { PATH_LINE = 1, PATH_CIRCLE = 2 };

// record written to out (keep in sync with controllers/native.py)
enum {
  O_PHI0 = 0, O_THETA_D, O_HEADING_ERROR, O_CROSS_TRACK, O_GAMMA, O_PHI0_DEMANDED,
  O_HEADING, O_HEADING_RATE, O_CM_X, O_CM_Y, O_CMV_X, O_CMV_Y,
  O_HEADER
  // then: tau (N-1), q_ref (N-1), q (N-1), q' (N-1), theta (N)
};

// memory (mutable state of the guidance): [hint_valid, hint]
enum { M_HINT_VALID = 0, M_HINT, M_SIZE };

static struct {
  void (*fwd_position)(const mjModel*, mjData*);
  void (*fwd_velocity)(const mjModel*, mjData*);
  void (*full_m)(const mjModel*, const mjData*, mjtNum*);
  void (*apply_ft)(const mjModel*, mjData*, const mjtNum*, const mjtNum*, const mjtNum*, int, mjtNum*);
} mj;

SNAKE_EXPORT int snake_control_format(void) { return 1; }
SNAKE_EXPORT int snake_control_header(void) { return K_HEADER; }
SNAKE_EXPORT int snake_control_record_header(void) { return O_HEADER; }
SNAKE_EXPORT int snake_control_memory(void) { return M_SIZE; }

SNAKE_EXPORT int snake_control_userdata(void) { return SNAKE_USERDATA; }
SNAKE_EXPORT double snake_control_userdata_magic(void) { return SNAKE_USERDATA_MAGIC; }

// Hand over mj_fwdPosition, mj_fwdVelocity, mj_fullM and mj_applyFT; 0 on success.
SNAKE_EXPORT int snake_control_bind(void* fwd_position, void* fwd_velocity, void* full_m, void* apply_ft) {
  if (!fwd_position || !fwd_velocity || !full_m || !apply_ft) {
    return 1;
  }
  mj.fwd_position = (void (*)(const mjModel*, mjData*))fwd_position;
  mj.fwd_velocity = (void (*)(const mjModel*, mjData*))fwd_velocity;
  mj.full_m = (void (*)(const mjModel*, const mjData*, mjtNum*))full_m;
  mj.apply_ft = (void (*)(const mjModel*, mjData*, const mjtNum*, const mjtNum*, const mjtNum*, int,
                          mjtNum*))apply_ft;
  return 0;
}

// Work space snake_control needs, in doubles, for N links (nv = N + 2 for this model).
SNAKE_EXPORT int snake_control_work_size(int nv, int n) { return nv * nv + 2 * nv + 8 * n; }

// Record size in doubles for N links.
SNAKE_EXPORT int snake_control_record_size(int n) { return O_HEADER + 4 * (n - 1) + n; }

static int is_index(double x, long long bound) {
  return x >= 0 && x < (double)bound && x == floor(x);
}

// 0 if cfg (ncfg doubles) is a valid format-1 configuration for model m, else the offending entry + 1.
SNAKE_EXPORT int snake_control_check(const mjModel* m, const double* cfg, int ncfg) {
  if (ncfg < K_HEADER || cfg[K_FORMAT] != 1) return K_FORMAT + 1;
  double nd = cfg[K_NLINKS];
  if (!(nd >= 2 && nd <= 100000 && nd == floor(nd))) return K_NLINKS + 1;
  int n = (int)nd;
  if (ncfg != K_HEADER + 3 * (n - 1) + n) return K_NLINKS + 1;
  if (m->nv != n + 2) return K_NLINKS + 1;
  for (int k = K_ROOT_QX; k <= K_ROOT_QYAW; k++) {
    if (!is_index(cfg[k], m->nq)) return k + 1;
  }
  for (int k = K_ROOT_VX; k <= K_ROOT_VYAW; k++) {
    if (!is_index(cfg[k], m->nv)) return k + 1;
  }
  for (int k = K_ALPHA; k < K_HEADER; k++) {
    if (!isfinite(cfg[k])) return k + 1;
  }
  if (cfg[K_HEADING] != HEADING_CONSTANT && cfg[K_HEADING] != HEADING_PD) return K_HEADING + 1;
  if (cfg[K_GUIDANCE] != GUIDANCE_NONE && cfg[K_GUIDANCE] != GUIDANCE_LOS) return K_GUIDANCE + 1;
  if (cfg[K_GUIDANCE] == GUIDANCE_LOS) {
    if (cfg[K_GAMMA_LAW] != GAMMA_LOOKAHEAD && cfg[K_GAMMA_LAW] != GAMMA_RATE) return K_GAMMA_LAW + 1;
    if (cfg[K_PATH] == PATH_LINE) {
      if (cfg[K_PATH2] == 0 && cfg[K_PATH3] == 0) return K_PATH2 + 1;
    } else if (cfg[K_PATH] == PATH_CIRCLE) {
      if (!(cfg[K_PATH2] > 0)) return K_PATH2 + 1;
    } else {
      return K_PATH + 1;
    }
  }
  const double* arr = cfg + K_HEADER;
  for (int i = 0; i < n - 1; i++) {
    if (!is_index(arr[i], m->nq)) return K_HEADER + i + 1;
    if (!is_index(arr[n - 1 + i], m->nv)) return K_HEADER + n - 1 + i + 1;
    if (!is_index(arr[2 * (n - 1) + i], m->nu)) return K_HEADER + 2 * (n - 1) + i + 1;
  }
  for (int j = 0; j < n; j++) {
    if (!isfinite(arr[3 * (n - 1) + j])) return K_HEADER + 3 * (n - 1) + j + 1;
  }
  return 0;
}

// (a + pi) mod 2 pi - pi with the floor convention of Python's and numpy's %: in [-pi, pi)
static double wrap_pi(double a) {
  const double two_pi = 2.0 * M_PI;
  double x = a + M_PI;
  double r = fmod(x, two_pi);
  if (r != 0) {
    if (r < 0) r += two_pi;
  } else {
    r = 0.0;
  }
  return r - M_PI;
}

// gamma* of the closest point and the cross-track error e (snake_mj.paths: project, cross_track)
static void closest(const double* cfg, double* mem, double px, double py, double* gamma_star, double* e) {
  const double a = cfg[K_PATH0], b = cfg[K_PATH1], c = cfg[K_PATH2], d = cfg[K_PATH3];
  double g, pointx, pointy, nx, ny;
  if (cfg[K_PATH] == PATH_LINE) {  // p_d = o + gamma d, gamma* = (p - o).d / d.d
    g = ((px - a) * c + (py - b) * d) / (c * c + d * d);
    pointx = a + g * c;
    pointy = b + g * d;
    double len = hypot(c, d);
    nx = -d / len;
    ny = c / len;
  } else {  // circle: gamma* = r phi unwrapped next to the hint
    const double r = c;
    double dx = px - a, dy = py - b;
    double ref = mem[M_HINT_VALID] != 0 ? mem[M_HINT] : 0.0;
    if (dx == 0.0 && dy == 0.0) {
      g = ref;
    } else {
      g = ref + r * wrap_pi(atan2(dy, dx) - ref / r);
    }
    double u = g / r, cu = cos(u), su = sin(u);
    pointx = a + r * cu;
    pointy = b + r * su;
    nx = -cu;  // left normal of the counter-clockwise tangent (-sin, cos)
    ny = -su;
  }
  *gamma_star = g;
  *e = (px - pointx) * nx + (py - pointy) * ny;
  mem[M_HINT_VALID] = 1;
  mem[M_HINT] = g;
}

static void path_point(const double* cfg, double g, double* x, double* y) {
  const double a = cfg[K_PATH0], b = cfg[K_PATH1], c = cfg[K_PATH2], d = cfg[K_PATH3];
  if (cfg[K_PATH] == PATH_LINE) {
    *x = a + g * c;
    *y = b + g * d;
  } else {
    double u = g / c;
    *x = a + c * cos(u);
    *y = b + c * sin(u);
  }
}

static double path_speed(const double* cfg) {
  return cfg[K_PATH] == PATH_LINE ? hypot(cfg[K_PATH2], cfg[K_PATH3]) : 1.0;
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

// The controller at time t; MuJoCo's position and velocity stages and the friction must be current.
static int evaluate(const snake_control_t* h, double t) {
  const mjModel* m = h->m;
  mjData* d = h->d;
  const double* cfg = h->cfg;
  double* out = h->out;
  const int n = (int)cfg[K_NLINKS], nj = n - 1, nv = m->nv;
  const double* jq = cfg + K_HEADER;
  const double* jv = jq + nj;
  const double* motor = jv + nj;
  const double* a = motor + nj;
  double* tau = out + O_HEADER;
  double* q_ref = tau + nj;
  double* q = q_ref + nj;
  double* qd = q + nj;
  double* theta = qd + nj;

  // state in the paper's coordinates (snake_mj.Plant.state_arrays)
  const int rqx = (int)cfg[K_ROOT_QX], rqy = (int)cfg[K_ROOT_QY], rqt = (int)cfg[K_ROOT_QYAW];
  const int rvx = (int)cfg[K_ROOT_VX], rvy = (int)cfg[K_ROOT_VY], rvt = (int)cfg[K_ROOT_VYAW];
  double* work = h->work;
  double* mass = work;                  // nv x nv
  double* theta_dot = mass + nv * nv;   // N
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
  const double heading = th / n, heading_rate = thd / n;
  out[O_CM_X] = cmx;
  out[O_CM_Y] = cmy;
  out[O_CMV_X] = d->qvel[rvx] + asd;
  out[O_CMV_Y] = d->qvel[rvy] - acd;
  out[O_HEADING] = heading;
  out[O_HEADING_RATE] = heading_rate;

  // guidance (eqs. 57-58)
  double theta_d = NAN, heading_error = NAN, e = NAN, gamma = NAN;
  if (cfg[K_GUIDANCE] == GUIDANCE_LOS) {
    double gamma_star;
    closest(cfg, h->mem, cmx, cmy, &gamma_star, &e);
    gamma = cfg[K_GAMMA_LAW] == GAMMA_LOOKAHEAD ? gamma_star + cfg[K_LOOKAHEAD] / path_speed(cfg)
                                                : cfg[K_GAMMA0] + cfg[K_RATE] * t;
    double tx, ty;
    path_point(cfg, gamma, &tx, &ty);
    theta_d = atan2(ty - cmy, tx - cmx);
    heading_error = wrap_pi(theta_d - heading);
  }
  out[O_THETA_D] = theta_d;
  out[O_HEADING_ERROR] = heading_error;
  out[O_CROSS_TRACK] = e;
  out[O_GAMMA] = gamma;

  // heading law: the offset phi0 (phi0' = phi0'' = 0)
  double phi0 = cfg[K_PHI0], demanded = NAN;
  if (cfg[K_HEADING] == HEADING_PD) {
    double demand = cfg[K_HKP] * heading_error - cfg[K_HKD] * heading_rate;
    double lim = cfg[K_PHI0_MAX];
    phi0 = -fmin(fmax(demand, -lim), lim);
    demanded = -demand;
  }
  out[O_PHI0] = phi0;
  out[O_PHI0_DEMANDED] = cfg[K_PHI0_DEMANDED_DEFINED] != 0 ? demanded : NAN;

  // gait (eq. 28) and joint law (eq. 29): vartheta into theta_dot's successor in work
  double* vartheta = theta_dot + n;
  const double alpha = cfg[K_ALPHA], omega = cfg[K_OMEGA], delta = cfg[K_DELTA];
  const double kp = cfg[K_KP], kd = cfg[K_KD];
  for (int i = 0; i < nj; i++) {
    double phase = omega * t + i * delta;
    double s = sin(phase), c = cos(phase);
    double S = alpha * s, S_dot = alpha * omega * c, S_ddot = -alpha * omega * omega * s;
    q_ref[i] = S + phi0;
    vartheta[i] = S_ddot + kd * (S_dot - qd[i]) + kp * (q_ref[i] - q[i]);
  }

  // dynamics (snake_mj.Plant.dynamics): M, qfrc_bias, and tau_f as MuJoCo maps the link friction
  mj.full_m(m, d, mass);
  double* hvec = vartheta + n;  // h = qfrc_bias - tau_f (nv)
  double* tau_f = hvec + nv;    // sum_b J_b^T F_b (nv)
  memset(tau_f, 0, sizeof(double) * nv);
  const mjtNum* fp = snake_friction_params(m);
  if (fp) {
    const int nb = (int)fp[1], first = (int)fp[2];  // the numeric's N and first link body
    for (int b = first; b < first + nb; b++) {
      const mjtNum* f = d->xfrc_applied + 6 * b;
      mj.apply_ft(m, d, f, f + 3, d->xipos + 3 * b, b, tau_f);
    }
  }
  for (int i = 0; i < nv; i++) hvec[i] = d->qfrc_bias[i] - tau_f[i];

  // PFL (eq. 21)
  const int u[3] = {rvx, rvy, rvt};
  double muu[9], minv[9];
  for (int r = 0; r < 3; r++) {
    for (int c = 0; c < 3; c++) muu[3 * r + c] = mass[u[r] * nv + u[c]];
  }
  if (!inv_spd3(muu, minv)) return SNAKE_SINGULAR;
  double hu[3] = {hvec[u[0]], hvec[u[1]], hvec[u[2]]};
  for (int i = 0; i < nj; i++) {
    const double* row = mass + (int)jv[i] * nv;
    double g[3];  // row i of G = M_au M_uu^-1
    for (int c = 0; c < 3; c++) {
      g[c] = row[u[0]] * minv[c] + row[u[1]] * minv[3 + c] + row[u[2]] * minv[6 + c];
    }
    double acc = 0;
    for (int j = 0; j < nj; j++) {
      const double* row_j = mass + (int)jv[j] * nv;
      double schur = row[(int)jv[j]] - (g[0] * row_j[u[0]] + g[1] * row_j[u[1]] + g[2] * row_j[u[2]]);
      acc += schur * vartheta[j];
    }
    double offset = hvec[(int)jv[i]] - (g[0] * hu[0] + g[1] * hu[1] + g[2] * hu[2]);
    tau[i] = acc + offset;
  }
  for (int i = 0; i < nj; i++) {
    if (!isfinite(tau[i])) return SNAKE_TORQUE_NONFINITE;
  }
  for (int i = 0; i < nj; i++) d->ctrl[(int)motor[i]] = tau[i];
  return SNAKE_OK;
}

SNAKE_EXPORT int snake_control(const snake_control_t* h, double t) {
  if (!mj.full_m) return SNAKE_UNBOUND;
  int code = check_state(h->m, h->d);
  if (code != SNAKE_OK) return code;
  mj.fwd_position(h->m, h->d);
  mj.fwd_velocity(h->m, h->d);
  snake_friction_write(h->m, h->d);
  return evaluate(h, t);
}

void snake_control_in_step(const mjModel* m, mjData* d) {
  if (m->nuserdata < SNAKE_USERDATA) return;
  mjtNum* ud = d->userdata;
  if (ud[U_MAGIC] != SNAKE_USERDATA_MAGIC || !(ud[U_TICK] >= 0)) return;
  const snake_control_t* h = (const snake_control_t*)(uintptr_t)ud[U_HANDLE];
  double t = ud[U_TICK] * ud[U_PERIOD];
  ud[U_TICK] = -1;  // once: the later stages of the step keep the torques (zero-order hold)
  if (!mj.full_m) {
    ud[U_CODE] = SNAKE_UNBOUND;
  } else if (h == NULL || h->m != m || h->d != d) {
    ud[U_CODE] = SNAKE_MISMATCH;
  } else {
    int code = check_state(m, d);
    ud[U_CODE] = code != SNAKE_OK ? code : evaluate(h, t);
  }
}
