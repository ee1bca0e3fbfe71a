// The C kernels of the stock parts: the same computations as their Python forms (the reference), which
// the tests hold them to. Each kernel reads its part's parameters in the order the Python dataclass
// declares them (controllers.parts.param), as snake_mj/ccontrol.py packs them.
//
//   paths     slope, straight, circle, sine          controllers/paths.py
//             waypoints                              controllers/waypoints.py
//   guidance  lookahead, rate                        controllers/guidance.py
//             los, ilos, alos, course_ilos           controllers/los.py
//   heading   zero, constant, pd                     controllers/heading.py
//             pd_ff                                  controllers/pdff.py
//             cascaded                               controllers/cascaded.py
//   gait      serpenoid                              controllers/gait.py
//   joint     pfl, pd                                controllers/joint.py
//
// A new kernel is a set of functions here and one entry in the kind's table at the end of this file; the
// Python part names it by its table name (``c_kernel = "..."``).

#include <math.h>
#include <string.h>

#include "_csnake.h"

double snake_wrap_pi(double a) {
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

static int all_finite(const double* p, int np) {
  for (int i = 0; i < np; i++) {
    if (!isfinite(p[i])) return i + 1;
  }
  return 0;
}

// =============================================================================== paths
// ------------------------------------------------------------------ slope: p_d = (g / k1, g / k2)
static int slope_check(const double* p, int np) {
  if (np != 2) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (p[0] == 0) return 1;
  if (p[1] == 0) return 2;
  return 0;
}
static double slope_speed(const double* p) { return hypot(1.0 / p[0], 1.0 / p[1]); }
static double slope_project(const double* p, int np, double x, double y, int has_hint, double hint) {
  (void)np, (void)has_hint, (void)hint;
  const double dx = 1.0 / p[0], dy = 1.0 / p[1];
  return (x * dx + y * dy) / (dx * dx + dy * dy);
}
static void slope_point(const double* p, int np, double g, double* xy) {
  (void)np;
  xy[0] = g * (1.0 / p[0]);
  xy[1] = g * (1.0 / p[1]);
}
static void slope_tangent(const double* p, int np, double g, double* t) {
  (void)np, (void)g;
  t[0] = 1.0 / p[0];
  t[1] = 1.0 / p[1];
}
static double slope_lookahead(const double* p, int np, double g, double dist) {
  (void)np;
  return g + dist / slope_speed(p);
}
static double zero_curvature(const double* p, int np, double g) {
  (void)p, (void)np, (void)g;
  return 0.0;
}
static double slope_arc_length(const double* p, int np, double a, double b) {
  (void)np;
  return (b - a) * slope_speed(p);
}

// --------------------------------------------------- straight: p_d = o + g u, u = d / |d| (g in m)
static int straight_check(const double* p, int np) {
  if (np != 4) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (p[2] == 0 && p[3] == 0) return 3;
  return 0;
}
static void straight_unit(const double* p, double* u) {
  double len = hypot(p[2], p[3]);
  u[0] = p[2] / len;
  u[1] = p[3] / len;
}
static double straight_project(const double* p, int np, double x, double y, int has_hint, double hint) {
  (void)np, (void)has_hint, (void)hint;
  double u[2];
  straight_unit(p, u);
  return (x - p[0]) * u[0] + (y - p[1]) * u[1];
}
static void straight_point(const double* p, int np, double g, double* xy) {
  (void)np;
  double u[2];
  straight_unit(p, u);
  xy[0] = p[0] + g * u[0];
  xy[1] = p[1] + g * u[1];
}
static void straight_tangent(const double* p, int np, double g, double* t) {
  (void)np, (void)g;
  straight_unit(p, t);
}
static double unit_lookahead(const double* p, int np, double g, double dist) {
  (void)p, (void)np;
  return g + dist;
}
static double unit_arc_length(const double* p, int np, double a, double b) {
  (void)p, (void)np;
  return b - a;
}

// ------------------------------------------- circle: p_d = c + r (cos(g/r), sin(g/r)), counter-clockwise
static int circle_check(const double* p, int np) {
  if (np != 3) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[2] > 0)) return 3;
  return 0;
}
// gamma* = r phi, phi the polar angle of p - c, unwrapped next to the hint (the centre: the hint, or 0)
static double circle_project(const double* p, int np, double x, double y, int has_hint, double hint) {
  (void)np;
  const double r = p[2], dx = x - p[0], dy = y - p[1];
  const double ref = has_hint ? hint : 0.0;
  if (dx == 0.0 && dy == 0.0) return ref;
  return ref + r * snake_wrap_pi(atan2(dy, dx) - ref / r);
}
static void circle_point(const double* p, int np, double g, double* xy) {
  (void)np;
  const double r = p[2], u = g / r;
  xy[0] = p[0] + r * cos(u);
  xy[1] = p[1] + r * sin(u);
}
static void circle_tangent(const double* p, int np, double g, double* t) {
  (void)np;
  const double u = g / p[2];
  t[0] = -sin(u);
  t[1] = cos(u);
}
static double circle_curvature(const double* p, int np, double g) {
  (void)np, (void)g;
  return 1.0 / p[2];
}

// ---------------------------------------------------------- sine: p_d = (g, A sin(k g)), k = 2 pi / lambda
#define SINE_SAMPLES_PER_WAVELENGTH 64
#define SINE_MAX_SAMPLES 2000000
#define SINE_DOUBLE_NORMAL_A2 4.5

static int sine_check(const double* p, int np) {
  if (np != 2) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[0] >= 0)) return 1;
  if (!(p[1] > 0)) return 2;
  return 0;
}
static double sine_k(const double* p) { return 2.0 * M_PI / p[1]; }
static void sine_point(const double* p, int np, double g, double* xy) {
  (void)np;
  xy[0] = g;
  xy[1] = p[0] * sin(sine_k(p) * g);
}
static void sine_tangent(const double* p, int np, double g, double* t) {
  (void)np;
  const double k = sine_k(p);
  t[0] = 1.0;
  t[1] = p[0] * k * cos(k * g);
}
static double sine_curvature(const double* p, int np, double g) {
  (void)np;
  const double a = p[0], k = sine_k(p);
  const double y1 = a * k * cos(k * g), y2 = -a * k * k * sin(k * g);
  return y2 / pow(1.0 + y1 * y1, 1.5);
}
static double sine_speed(const double* p, double g) {
  const double k = sine_k(p), s = p[0] * k * cos(k * g);
  return sqrt(1.0 + s * s);
}

// Carlson's symmetric elliptic integrals R_F and R_D by the duplication theorem (B. C. Carlson, "Numerical
// computation of real or complex elliptic integrals", Numer. Algorithms 10, 1995), to ~1e-16 relative.
#define CARLSON_R 1e-16
static double carlson_rf(double x, double y, double z) {
  const double x0 = x, y0 = y, a0 = (x + y + z) / 3.0;
  const double q = pow(3.0 * CARLSON_R, -1.0 / 6.0) * fmax(fabs(a0 - x), fmax(fabs(a0 - y), fabs(a0 - z)));
  double a = a0, f = 1.0;  // f = 4^-m
  while (f * q >= fabs(a)) {
    const double sx = sqrt(x), sy = sqrt(y), sz = sqrt(z);
    const double l = sx * sy + sx * sz + sy * sz;
    x = 0.25 * (x + l);
    y = 0.25 * (y + l);
    z = 0.25 * (z + l);
    a = 0.25 * (a + l);
    f *= 0.25;
  }
  const double X = (a0 - x0) * f / a, Y = (a0 - y0) * f / a, Z = -X - Y;
  const double e2 = X * Y - Z * Z, e3 = X * Y * Z;
  return (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / sqrt(a);
}

static double carlson_rd(double x, double y, double z) {
  const double x0 = x, y0 = y, a0 = (x + y + 3.0 * z) / 5.0;
  const double q = pow(0.25 * CARLSON_R, -1.0 / 6.0) * fmax(fabs(a0 - x), fmax(fabs(a0 - y), fabs(a0 - z)));
  double a = a0, f = 1.0, sum = 0.0;
  while (f * q >= fabs(a)) {
    const double sx = sqrt(x), sy = sqrt(y), sz = sqrt(z);
    const double l = sx * sy + sx * sz + sy * sz;
    sum += f / (sz * (z + l));
    x = 0.25 * (x + l);
    y = 0.25 * (y + l);
    z = 0.25 * (z + l);
    a = 0.25 * (a + l);
    f *= 0.25;
  }
  const double X = (a0 - x0) * f / a, Y = (a0 - y0) * f / a, Z = -(X + Y) / 3.0;
  const double xy = X * Y, z2 = Z * Z;
  const double e2 = xy - 6.0 * z2, e3 = (3.0 * xy - 8.0 * z2) * Z, e4 = 3.0 * (xy - z2) * z2,
               e5 = xy * z2 * Z;
  return f / (a * sqrt(a)) *
             (1.0 - 3.0 * e2 / 14.0 + e3 / 6.0 + 9.0 * e2 * e2 / 88.0 - 3.0 * e4 / 22.0 -
              9.0 * e2 * e3 / 52.0 + 3.0 * e5 / 26.0) +
         3.0 * sum;
}

// E(phi | m), the incomplete elliptic integral of the second kind, for any real phi (0 <= m < 1)
static double ellipe_inc(double phi, double m) {
  const double j = nearbyint(phi / M_PI);
  const double r = phi - j * M_PI;  // in [-pi/2, pi/2]
  const double s = sin(r), c = cos(r), dl = 1.0 - m * s * s;
  double e = s * carlson_rf(c * c, dl, 1.0) - m / 3.0 * s * s * s * carlson_rd(c * c, dl, 1.0);
  if (j != 0) {
    const double complete = carlson_rf(0.0, 1.0 - m, 1.0) - m / 3.0 * carlson_rd(0.0, 1.0 - m, 1.0);
    e += 2.0 * j * complete;
  }
  return e;
}

// s(g) = sqrt(1 + a^2) E(k g | a^2 / (1 + a^2)) / k, a = A k: the arc length from g = 0
static double sine_s(const double* p, double g) {
  const double k = sine_k(p), a2 = (p[0] * k) * (p[0] * k);
  return sqrt(1.0 + a2) / k * ellipe_inc(k * g, a2 / (1.0 + a2));
}
static double sine_arc_length(const double* p, int np, double a, double b) {
  (void)np;
  if (p[0] == 0.0) return b - a;
  return sine_s(p, b) - sine_s(p, a);
}
// gamma' with s(gamma') = s(gamma) + dist: Newton on s inside the bracket of the speed bounds
static double sine_lookahead(const double* p, int np, double gamma, double dist) {
  (void)np;
  if (dist == 0.0 || p[0] == 0.0) return gamma + dist;
  const double target = sine_s(p, gamma) + dist;
  const double speed_max = hypot(1.0, p[0] * sine_k(p));
  double lo = gamma + dist / speed_max, hi = gamma + dist;
  if (lo > hi) {
    double tmp = lo;
    lo = hi;
    hi = tmp;
  }
  double g = gamma + dist / sine_speed(p, gamma);
  g = fmin(fmax(g, lo), hi);
  for (int it = 0; it < 60; it++) {
    const double f = sine_s(p, g) - target;
    if (f > 0.0) {
      hi = fmin(hi, g);
    } else if (f < 0.0) {
      lo = fmax(lo, g);
    } else {
      return g;
    }
    double next = g - f / sine_speed(p, g);
    if (!(lo <= next && next <= hi)) next = 0.5 * (lo + hi);
    if (fabs(next - g) <= 4e-16 * fmax(1.0, fabs(g))) return next;
    g = next;
  }
  return g;
}

// the projection (Sine.project in controllers/paths.py, step by step)
static double sine_half_grad(const double* p, double g, double x, double y) {
  const double a = p[0], k = sine_k(p);
  return (g - x) + a * k * cos(k * g) * (a * sin(k * g) - y);
}
static double sine_half_hess(const double* p, double g, double x, double y) {
  (void)x;
  const double a = p[0], k = sine_k(p), c = cos(k * g), s = sin(k * g);
  return 1.0 + (a * k * c) * (a * k * c) - (a * s - y) * a * k * k * s;
}
static double sine_dist2(const double* p, double g, double x, double y) {
  const double dy = p[0] * sin(sine_k(p) * g) - y;
  return (g - x) * (g - x) + dy * dy;
}
static double sine_reach(const double* p) {
  const double a = p[0], k = sine_k(p);
  if (a == 0.0) return INFINITY;
  if ((a * k) * (a * k) >= SINE_DOUBLE_NORMAL_A2) return 0.0;
  return 1.0 / (a * k * k);
}
// a root of the distance's derivative by Newton steps from g (bisecting within [lo, hi] where a step
// leaves it, if the bracket is finite); 0 if none was found (unbracketed, non-positive curvature)
static int sine_newton(const double* p, double g, double x, double y, double lo, double hi, double* out) {
  const int bracketed = isfinite(lo) && isfinite(hi);
  for (int it = 0; it < 100; it++) {
    const double f = sine_half_grad(p, g, x, y);
    if (bracketed) {
      if (f > 0.0) {
        hi = g;
      } else if (f < 0.0) {
        lo = g;
      } else {
        *out = g;
        return 1;
      }
    }
    const double h = sine_half_hess(p, g, x, y);
    double next = h > 0.0 ? g - f / h : NAN;
    if (!(lo <= next && next <= hi)) {
      if (!bracketed) return 0;
      next = 0.5 * (lo + hi);
    }
    if (fabs(next - g) <= 4e-16 * fmax(1.0, fabs(g))) {
      *out = next;
      return 1;
    }
    g = next;
  }
  *out = g;
  return bracketed;
}

// The candidates of the projection: the smallest squared distance so far and those within 1e-12
// (relative) of it, which tie (at most SINE_TIES; more cannot be told apart anyway)
#define SINE_TIES 64
typedef struct {
  double best;
  int n;
  double g[SINE_TIES], v[SINE_TIES];
} sine_ties;

static double sine_tol(double best) { return best + 1e-12 * fmax(best, 1e-300); }

static void sine_consider(sine_ties* c, double g, double v) {
  if (v < c->best) c->best = v;
  if (!(v <= sine_tol(c->best))) return;
  int k = 0;  // drop the ones the new best leaves behind
  for (int i = 0; i < c->n; i++) {
    if (c->v[i] <= sine_tol(c->best)) {
      c->g[k] = c->g[i];
      c->v[k] = c->v[i];
      k++;
    }
  }
  c->n = k;
  if (c->n < SINE_TIES) {
    c->g[c->n] = g;
    c->v[c->n] = v;
    c->n++;
  }
}

// Of the tied candidates: the one nearest the hint, or without a hint the smallest gamma.
static double sine_tied_answer(const sine_ties* c, int has_hint, double hint) {
  const double tol = sine_tol(c->best);
  double answer = NAN;
  for (int i = 0; i < c->n; i++) {
    if (!(c->v[i] <= tol)) continue;
    if (isnan(answer) || (has_hint ? fabs(c->g[i] - hint) < fabs(answer - hint) : c->g[i] < answer)) {
      answer = c->g[i];
    }
  }
  return answer;
}

static double sine_project(const double* p, int np, double x, double y, int has_hint, double hint) {
  (void)np;
  const double a = p[0], k = sine_k(p);
  if (a == 0.0) return x;
  double r0 = fabs(a * sin(k * x) - y);
  if (r0 == 0.0) return x;
  sine_ties c = {INFINITY, 0, {0}, {0}};
  sine_consider(&c, x, sine_dist2(p, x, x, y));
  if (has_hint) {
    double g;
    if (sine_newton(p, hint, x, y, -INFINITY, INFINITY, &g)) {
      const double d2 = sine_dist2(p, g, x, y), reach = sine_reach(p) * (1.0 - 1e-9);
      if (d2 < reach * reach) return g;
      sine_consider(&c, g, d2);
      r0 = fmin(r0, sqrt(d2));
    }
  }
  const double lo = x - r0, hi = x + r0;
  const double spacing = p[1] / (SINE_SAMPLES_PER_WAVELENGTH * fmax(1.0, a * k));
  double nd = ceil((hi - lo) / spacing) + 1.0;
  long n = nd > SINE_MAX_SAMPLES ? SINE_MAX_SAMPLES : (nd < 9 ? 9 : (long)nd);
  const double step = (hi - lo) / (double)(n - 1);
  double g_prev = lo, f_prev = sine_half_grad(p, lo, x, y);
  for (long i = 1; i < n; i++) {
    const double g_i = i == n - 1 ? hi : lo + (double)i * step;  // as numpy.linspace
    const double f_i = sine_half_grad(p, g_i, x, y);
    if (f_prev <= 0.0 && f_i >= 0.0) {
      double g;
      sine_newton(p, 0.5 * (g_prev + g_i), x, y, g_prev, g_i, &g);
      sine_consider(&c, g, sine_dist2(p, g, x, y));
    }
    g_prev = g_i;
    f_prev = f_i;
  }
  return sine_tied_answer(&c, has_hint, hint);
}

// --------------------------------------- waypoints (controllers/waypoints.py): lines and arcs, gamma in m
// params: K, then K rows of 8: line [0, s0, length, x0, y0, ux, uy, 0], arc [1, s0, length, cx, cy, sign,
// phi0, R]; the rows are computed in Python (Waypoints.pieces), both forms evaluate them
#define WP_WIDTH 8
static int waypoints_check(const double* p, int np) {
  if (np < 1 + WP_WIDTH) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  const double k = p[0];
  if (!(k >= 1 && k == floor(k) && 1 + WP_WIDTH * k == np)) return 1;
  for (int i = 0; i < (int)k; i++) {
    const double* r = p + 1 + WP_WIDTH * i;
    if (!(r[0] == 0 || r[0] == 1) || !(r[2] >= 0)) return 2 + WP_WIDTH * i;
    if (r[0] == 1 && !(r[7] > 0 && (r[5] == 1 || r[5] == -1))) return 2 + WP_WIDTH * i;
  }
  return 0;
}
// the row of the last piece whose s0 <= g (the first before it)
static const double* wp_piece(const double* p, double g) {
  const int k = (int)p[0];
  for (int i = k - 1; i > 0; i--) {
    if (p[1 + WP_WIDTH * i + 1] <= g) return p + 1 + WP_WIDTH * i;
  }
  return p + 1;
}
static void wp_eval(const double* p, double g, double* xy, double* t, double* kappa) {
  const double* r = wp_piece(p, g);
  const double ds = g - r[1];
  if (r[0] == 1) {
    const double radius = r[7], phi = r[6] + r[5] * ds / radius, c = cos(phi), s = sin(phi);
    if (xy) xy[0] = r[3] + radius * c, xy[1] = r[4] + radius * s;
    if (t) t[0] = -r[5] * s, t[1] = r[5] * c;
    if (kappa) *kappa = r[5] / radius;
  } else {
    if (xy) xy[0] = r[3] + ds * r[5], xy[1] = r[4] + ds * r[6];
    if (t) t[0] = r[5], t[1] = r[6];
    if (kappa) *kappa = 0.0;
  }
}
static void waypoints_point(const double* p, int np, double g, double* xy) {
  (void)np;
  wp_eval(p, g, xy, NULL, NULL);
}
static void waypoints_tangent(const double* p, int np, double g, double* t) {
  (void)np;
  wp_eval(p, g, NULL, t, NULL);
}
static double waypoints_curvature(const double* p, int np, double g) {
  (void)np;
  double kappa;
  wp_eval(p, g, NULL, NULL, &kappa);
  return kappa;
}
// the global minimiser over the pieces, ties broken as Sine.project (Waypoints.project)
static double waypoints_project(const double* p, int np, double x, double y, int has_hint, double hint) {
  (void)np;
  const int k = (int)p[0];
  sine_ties c = {INFINITY, 0, {0}, {0}};
  for (int i = 0; i < k; i++) {
    const double* r = p + 1 + WP_WIDTH * i;
    double g, px, py;
    if (r[0] == 0) {
      double t = (x - r[3]) * r[5] + (y - r[4]) * r[6];
      if (i > 0) t = fmax(t, 0.0);
      if (i < k - 1) t = fmin(t, r[2]);
      px = r[3] + t * r[5];
      py = r[4] + t * r[6];
      g = r[1] + t;
    } else {
      const double radius = r[7];
      const double ang = (x != r[3] || y != r[4]) ? atan2(y - r[4], x - r[3]) : r[6];
      const double ds = r[5] * snake_wrap_pi(ang - r[6]) * radius;
      if (!(0.0 <= ds && ds <= r[2])) continue;
      g = r[1] + ds;
      const double phi = r[6] + r[5] * ds / radius;
      px = r[3] + radius * cos(phi);
      py = r[4] + radius * sin(phi);
    }
    sine_consider(&c, g, (x - px) * (x - px) + (y - py) * (y - py));
  }
  return sine_tied_answer(&c, has_hint, hint);
}

// ========================================================================= path dispatch
static const snake_path_kernel* path_kernel(const snake_path* path) { return &SNAKE_PATHS[path->kernel]; }

int snake_path_project(const snake_path* path, double x, double y, int has_hint, double hint, double* g) {
  if (path->kernel == SNAKE_HOOK) {
    double in[4] = {x, y, (double)has_hint, hint}, out[2] = {NAN, NAN};
    int code = path->hook(PATH_OP_PROJECT, in, out);
    *g = out[0];
    return code;
  }
  *g = path_kernel(path)->project(path->p, path->np, x, y, has_hint, hint);
  return 0;
}

int snake_path_point(const snake_path* path, double g, double* xy) {
  if (path->kernel == SNAKE_HOOK) {
    double in[4] = {g, 0, 0, 0};
    return path->hook(PATH_OP_POINT, in, xy);
  }
  path_kernel(path)->point(path->p, path->np, g, xy);
  return 0;
}

int snake_path_tangent(const snake_path* path, double g, double* t) {
  if (path->kernel == SNAKE_HOOK) {
    double in[4] = {g, 0, 0, 0};
    return path->hook(PATH_OP_TANGENT, in, t);
  }
  path_kernel(path)->tangent(path->p, path->np, g, t);
  return 0;
}

int snake_path_lookahead(const snake_path* path, double g, double dist, double* out) {
  if (path->kernel == SNAKE_HOOK) {
    double in[4] = {g, dist, 0, 0}, res[2] = {NAN, NAN};
    int code = path->hook(PATH_OP_LOOKAHEAD, in, res);
    *out = res[0];
    return code;
  }
  *out = path_kernel(path)->lookahead(path->p, path->np, g, dist);
  return 0;
}

int snake_path_curvature(const snake_path* path, double g, double* kappa) {
  if (path->kernel == SNAKE_HOOK) {
    double in[4] = {g, 0, 0, 0}, res[2] = {NAN, NAN};
    int code = path->hook(PATH_OP_CURVATURE, in, res);
    *kappa = res[0];
    return code;
  }
  *kappa = path_kernel(path)->curvature(path->p, path->np, g);
  return 0;
}

// =============================================================================== guidance
static int no_memory(const double* p, int np) {
  (void)p, (void)np;
  return 0;
}
static void no_init(const double* p, int np, double* mem) { (void)p, (void)np, (void)mem; }

// GUIDANCE_OUT: theta_d, gamma, theta_d' (NaN: none), theta_d'' (not given by the stock laws: NaN)
static int guidance_out(double* out, double theta_d, double gamma, double theta_d_dot) {
  out[GOUT_THETA_D_AT] = theta_d;
  out[GOUT_GAMMA_AT] = gamma;
  out[GOUT_THETA_D_DOT_AT] = theta_d_dot;
  out[GOUT_THETA_D_DDOT_AT] = NAN;
  return 0;
}

// line of sight to p_d(gamma) (eqs. 57-58)
static int los_to(const snake_path* path, double gamma, const double* in, double* out) {
  double target[2];
  int code = snake_path_point(path, gamma, target);
  if (code) return code;
  return guidance_out(out, atan2(target[1] - in[GIN_CM_AT + 1], target[0] - in[GIN_CM_AT]), gamma, NAN);
}

// lookahead: gamma = gamma* + Delta of arc length; params (distance)
static int lookahead_check(const double* p, int np) {
  if (np != 1) return 1;
  return isfinite(p[0]) && p[0] > 0 ? 0 : 1;
}
static int lookahead_eval(const double* p, int np, double* mem, const snake_path* path, const double* in,
                          double* out) {
  (void)np, (void)mem;
  double gamma;
  int code = snake_path_lookahead(path, in[GIN_GAMMA_CLOSEST_AT], p[0], &gamma);
  return code ? code : los_to(path, gamma, in, out);
}

// rate: gamma = gamma0 + rate t; params (rate, gamma0)
static int rate_check(const double* p, int np) { return np != 2 ? 1 : all_finite(p, np); }
static int rate_eval(const double* p, int np, double* mem, const snake_path* path, const double* in,
                     double* out) {
  (void)np, (void)mem;
  return los_to(path, p[1] + p[0] * in[GIN_T_AT], in, out);
}

// path-tangential LOS (controllers/los.py): chi_p at gamma*, and theta_d' = kappa s' with
// s' = (p' . t) / (1 - kappa e) (0 where 1 - kappa e <= 0)
static int tangent_feedforward(const snake_path* path, const double* in, double* chi_p, double* rate) {
  const double g = in[GIN_GAMMA_CLOSEST_AT];
  double t[2], kappa;
  int code = snake_path_tangent(path, g, t);
  if (!code) code = snake_path_curvature(path, g, &kappa);
  if (code) return code;
  const double norm = hypot(t[0], t[1]);
  *chi_p = atan2(t[1], t[0]);
  const double along = (in[GIN_CM_VELOCITY_AT] * t[0] + in[GIN_CM_VELOCITY_AT + 1] * t[1]) / norm;
  const double scale = 1.0 - kappa * in[GIN_CROSS_TRACK_AT];
  *rate = scale > 0.0 ? kappa * along / scale : 0.0;
  return 0;
}

// the first-order low-pass T_r r_f' + r_f = r of the fed-forward rate (controllers/los.py filtered_rate):
// r_f[k] = a r_f[k-1] + (1 - a) r[k], a = exp(-h / T_r) (0 for T_r = 0), r_f[0] = r[0];
// mem[0] = r_f, mem[1] = started
static double filtered_rate(double* mem, double rate, double time_constant, double period) {
  if (mem[1] == 0.0) {
    mem[0] = rate;
    mem[1] = 1.0;
  } else {
    const double a = time_constant > 0.0 ? exp(-period / time_constant) : 0.0;
    mem[0] = a * mem[0] + (1.0 - a) * rate;
  }
  return mem[0];
}

// los: theta_d = chi_p - atan(e / Delta); params (distance, feedforward, rate_time_constant);
// mem (r_f, started)
static int los_check(const double* p, int np) {
  if (np != 3) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[0] > 0)) return 1;
  if (!(p[1] == 0 || p[1] == 1)) return 2;
  return p[2] >= 0 ? 0 : 3;
}
static int los_memory(const double* p, int np) {
  (void)p, (void)np;
  return 2;
}
static int los_eval(const double* p, int np, double* mem, const snake_path* path, const double* in,
                    double* out) {
  (void)np;
  double chi_p, rate;
  int code = tangent_feedforward(path, in, &chi_p, &rate);
  if (code) return code;
  rate = filtered_rate(mem, rate, p[2], in[GIN_CONTROL_PERIOD_AT]);
  return guidance_out(out, chi_p - atan(in[GIN_CROSS_TRACK_AT] / p[0]), in[GIN_GAMMA_CLOSEST_AT],
                      p[1] != 0 ? rate : NAN);
}

// ilos: theta_d = chi_p - atan((e + sigma e_int) / Delta),
// e_int += h Delta e / (Delta^2 + (e + sigma e_int)^2); params (distance, sigma, feedforward,
// rate_time_constant); mem (e_int, r_f, started)
static int ilos_check(const double* p, int np) {
  if (np != 4) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[0] > 0)) return 1;
  if (!(p[1] > 0)) return 2;
  if (!(p[2] == 0 || p[2] == 1)) return 3;
  return p[3] >= 0 ? 0 : 4;
}
static int ilos_memory(const double* p, int np) {
  (void)p, (void)np;
  return 3;
}
static int ilos_eval(const double* p, int np, double* mem, const snake_path* path, const double* in,
                     double* out) {
  (void)np;
  double chi_p, rate;
  int code = tangent_feedforward(path, in, &chi_p, &rate);
  if (code) return code;
  rate = filtered_rate(mem + 1, rate, p[3], in[GIN_CONTROL_PERIOD_AT]);
  const double e = in[GIN_CROSS_TRACK_AT], delta = p[0];
  const double z = e + p[1] * mem[0];
  mem[0] += in[GIN_CONTROL_PERIOD_AT] * delta * e / (delta * delta + z * z);
  return guidance_out(out, chi_p - atan(z / delta), in[GIN_GAMMA_CLOSEST_AT], p[2] != 0 ? rate : NAN);
}

// alos: theta_d = chi_p - beta_hat - atan(e / Delta), beta_hat += h gamma Delta e / sqrt(Delta^2 + e^2);
// params (distance, gamma, feedforward, rate_time_constant); mem (beta_hat, r_f, started)
static int alos_check(const double* p, int np) { return ilos_check(p, np); }
static int alos_eval(const double* p, int np, double* mem, const snake_path* path, const double* in,
                     double* out) {
  (void)np;
  double chi_p, rate;
  int code = tangent_feedforward(path, in, &chi_p, &rate);
  if (code) return code;
  rate = filtered_rate(mem + 1, rate, p[3], in[GIN_CONTROL_PERIOD_AT]);
  const double e = in[GIN_CROSS_TRACK_AT], delta = p[0];
  const double theta_d = chi_p - mem[0] - atan(e / delta);
  mem[0] += in[GIN_CONTROL_PERIOD_AT] * p[1] * delta * e / sqrt(delta * delta + e * e);
  return guidance_out(out, theta_d, in[GIN_GAMMA_CLOSEST_AT], p[2] != 0 ? rate : NAN);
}

// course_ilos: theta_d = chi_p - atan((e + kappa y_int) / Delta),
// y_int += h |p'| e / sqrt(Delta^2 + (e + kappa y_int)^2); params (distance, kappa, feedforward,
// rate_time_constant); mem (y_int, r_f, started)
static int course_ilos_eval(const double* p, int np, double* mem, const snake_path* path, const double* in,
                            double* out) {
  (void)np;
  double chi_p, rate;
  int code = tangent_feedforward(path, in, &chi_p, &rate);
  if (code) return code;
  rate = filtered_rate(mem + 1, rate, p[3], in[GIN_CONTROL_PERIOD_AT]);
  const double e = in[GIN_CROSS_TRACK_AT], delta = p[0];
  const double z = e + p[1] * mem[0];
  const double speed = hypot(in[GIN_CM_VELOCITY_AT], in[GIN_CM_VELOCITY_AT + 1]);
  mem[0] += in[GIN_CONTROL_PERIOD_AT] * speed * e / sqrt(delta * delta + z * z);
  return guidance_out(out, chi_p - atan(z / delta), in[GIN_GAMMA_CLOSEST_AT], p[2] != 0 ? rate : NAN);
}

// =============================================================================== heading laws
static int zero_check(const double* p, int np) {
  (void)p;
  return np != 0;
}
static int zero_eval(const double* p, int np, double* mem, const double* in, const int* off, int nj,
                     double* out) {
  (void)p, (void)np, (void)mem, (void)in, (void)off, (void)nj;
  out[HOUT_PHI0_AT] = 0.0;
  out[HOUT_PHI0_DOT_AT] = 0.0;
  out[HOUT_PHI0_DDOT_AT] = 0.0;
  out[HOUT_PHI0_DEMANDED_AT] = NAN;
  return 0;
}

// constant: phi0 = p[0]
static int constant_check(const double* p, int np) { return np != 1 ? 1 : all_finite(p, np); }
static int constant_eval(const double* p, int np, double* mem, const double* in, const int* off, int nj,
                         double* out) {
  (void)np, (void)mem, (void)in, (void)off, (void)nj;
  out[HOUT_PHI0_AT] = p[0];
  out[HOUT_PHI0_DOT_AT] = 0.0;
  out[HOUT_PHI0_DDOT_AT] = 0.0;
  out[HOUT_PHI0_DEMANDED_AT] = NAN;
  return 0;
}

// pd: phi0 = -sat(k_p theta~ - k_d theta_bar'); params (k_p, k_d, phi0_max)
static int pd_check(const double* p, int np) {
  if (np != 3) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[0] > 0)) return 1;
  if (!(p[1] >= 0)) return 2;
  if (!(p[2] > 0)) return 3;
  return 0;
}
static int pd_eval(const double* p, int np, double* mem, const double* in, const int* off, int nj,
                   double* out) {
  (void)np, (void)mem, (void)off, (void)nj;
  const double demand = p[0] * in[HIN_HEADING_ERROR_AT] - p[1] * in[HIN_HEADING_RATE_AT];
  out[HOUT_PHI0_AT] = -fmin(fmax(demand, -p[2]), p[2]);
  out[HOUT_PHI0_DOT_AT] = 0.0;
  out[HOUT_PHI0_DDOT_AT] = 0.0;
  out[HOUT_PHI0_DEMANDED_AT] = -demand;
  return 0;
}

// pd_ff (controllers/pdff.py): phi0 = -sat(k_p theta~ - k_d theta_bar' + c_ff theta_d') (theta_d' NaN: 0);
// params (k_p, k_d, phi0_max, c_ff)
static int pd_ff_check(const double* p, int np) {
  if (np != 4) return 1;
  int bad = pd_check(p, 3);
  if (bad) return bad;
  if (!isfinite(p[3])) return 4;
  return p[3] > 0 ? 0 : 4;
}
static int pd_ff_eval(const double* p, int np, double* mem, const double* in, const int* off, int nj,
                      double* out) {
  (void)np, (void)mem, (void)off, (void)nj;
  const double rate = isfinite(in[HIN_THETA_D_DOT_AT]) ? in[HIN_THETA_D_DOT_AT] : 0.0;
  const double demand = p[0] * in[HIN_HEADING_ERROR_AT] - p[1] * in[HIN_HEADING_RATE_AT] + p[3] * rate;
  out[HOUT_PHI0_AT] = -fmin(fmax(demand, -p[2]), p[2]);
  out[HOUT_PHI0_DOT_AT] = 0.0;
  out[HOUT_PHI0_DDOT_AT] = 0.0;
  out[HOUT_PHI0_DEMANDED_AT] = -demand;
  return 0;
}

// cascaded (controllers/cascaded.py, cascaded_step): params (k_theta, v_min, a, phi0_max, cancel, lambda_1,
// lambda_2, Phi (9), Gamma (3)); mem (x, x', x'' of the filter, unwrapped theta_d, its flag, low-passed
// v_t, its flag)
static int cascaded_check(const double* p, int np) {
  if (np != 19) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[0] > 0)) return 1;
  if (!(p[1] > 0)) return 2;
  if (!(p[2] >= 0 && p[2] <= 1)) return 3;
  if (!(p[3] > 0)) return 4;
  if (!(p[4] == 0 || p[4] == 1)) return 5;
  if (!(p[5] > 0)) return 6;
  if (!(p[6] > 0)) return 7;
  return 0;
}
static int cascaded_memory(const double* p, int np) {
  (void)p, (void)np;
  return 7;
}
static int cascaded_eval(const double* p, int np, double* mem, const double* in, const int* off, int nj,
                         double* out) {
  (void)np;
  const double k_theta = p[0], v_min = p[1], a = p[2], phi0_max = p[3], lam1 = p[5], lam2 = p[6];
  const double* phi = p + 7;
  const double* gam = p + 16;
  const double theta_d = in[HIN_THETA_D_AT], heading = in[HIN_HEADING_AT];
  double demand = NAN, phi0 = 0.0, phi0_dot = 0.0, phi0_ddot = 0.0;
  if (isfinite(theta_d)) {  // without guidance (no path): no feedback, the memory untouched
    if (mem[4] == 0.0) {
      mem[3] = theta_d;
      mem[4] = 1.0;
      mem[0] = theta_d;
      mem[1] = 0.0;
      mem[2] = 0.0;
    } else {
      mem[3] += snake_wrap_pi(theta_d - mem[3]);
    }
    const double v_t = in[HIN_CM_VELOCITY_AT] * cos(heading) + in[HIN_CM_VELOCITY_AT + 1] * sin(heading);
    if (mem[6] == 0.0) {
      mem[5] = v_t;
      mem[6] = 1.0;
    } else {
      mem[5] = a * mem[5] + (1.0 - a) * v_t;
    }
    const double x0 = mem[0], x1 = mem[1], x2 = mem[2];
    double ref, ref_dot, ref_ddot;
    if (isfinite(in[HIN_THETA_D_DOT_AT])) {
      ref = mem[3];
      ref_dot = in[HIN_THETA_D_DOT_AT];
      ref_ddot = isfinite(in[HIN_THETA_D_DDOT_AT]) ? in[HIN_THETA_D_DDOT_AT] : 0.0;
    } else {
      ref = x0;
      ref_dot = x1;
      ref_ddot = x2;
    }
    const double u = mem[3];
    mem[0] = phi[0] * x0 + phi[1] * x1 + phi[2] * x2 + gam[0] * u;
    mem[1] = phi[3] * x0 + phi[4] * x1 + phi[5] * x2 + gam[1] * u;
    mem[2] = phi[6] * x0 + phi[7] * x1 + phi[8] * x2 + gam[2] * u;
    const double v = mem[5];
    demand = v > v_min ? -(ref_ddot + lam1 * ref_dot - k_theta * snake_wrap_pi(heading - ref)) / (lam2 * v)
                       : 0.0;
    phi0 = fmin(fmax(demand, -phi0_max), phi0_max);
  }
  if (p[4] != 0) {
    const double* S = in + off[HIN_S];
    const double* S_dot = in + off[HIN_S_DOT];
    const double* S_ddot = in + off[HIN_S_DDOT];
    double m0 = 0.0, m1 = 0.0, m2 = 0.0;
    for (int i = 0; i < nj; i++) {
      m0 += S[i];
      m1 += S_dot[i];
      m2 += S_ddot[i];
    }
    phi0 -= m0 / nj;
    phi0_dot -= m1 / nj;
    phi0_ddot -= m2 / nj;
  }
  out[HOUT_PHI0_AT] = phi0;
  out[HOUT_PHI0_DOT_AT] = phi0_dot;
  out[HOUT_PHI0_DDOT_AT] = phi0_ddot;
  out[HOUT_PHI0_DEMANDED_AT] = demand;
  return 0;
}

// =============================================================================== gaits
// serpenoid: S_i = alpha sin(omega t + (i - 1) delta + phase); params (alpha, omega, delta, phase)
static int serpenoid_check(const double* p, int np) {
  if (np != 4) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  return p[0] >= 0 ? 0 : 1;
}
static void serpenoid_eval(const double* p, int np, double t, int nj, double* s, double* s_dot,
                           double* s_ddot) {
  (void)np;
  const double alpha = p[0], omega = p[1], delta = p[2];
  for (int i = 0; i < nj; i++) {
    const double phase = omega * t + i * delta + p[3];
    const double sn = sin(phase), cs = cos(phase);
    s[i] = alpha * sn;
    s_dot[i] = alpha * omega * cs;
    s_ddot[i] = -alpha * omega * omega * sn;
  }
}

// =============================================================================== joint laws
// pfl: vartheta = q_ref'' + k_d (q_ref' - q') + k_p (q_ref - q) (eq. 29), tau = Schur vartheta + offset
// (eq. 21); no parameters of its own (the gains are the controller's)
static int pfl_joint_check(const double* p, int np) {
  (void)p;
  return np == 0 ? 0 : 1;
}
static void pfl_joint_eval(const double* p, int np, int nj, const double* q_ref, const double* q_ref_dot,
                           const double* q_ref_ddot, const double* q, const double* q_dot, double kp, double kd,
                           const double* schur, const double* offset, double* vartheta, double* tau) {
  (void)p;
  (void)np;
  for (int i = 0; i < nj; i++) {
    vartheta[i] = q_ref_ddot[i] + kd * (q_ref_dot[i] - q_dot[i]) + kp * (q_ref[i] - q[i]);
  }
  for (int i = 0; i < nj; i++) {
    double acc = 0;
    for (int j = 0; j < nj; j++) acc += schur[i * nj + j] * vartheta[j];
    tau[i] = acc + offset[i];
  }
}

// pd: tau = sat(k_p (q_ref - q) + k_d (q_ref' - q')), |tau| <= limit (0: none); params (k_p, k_d, limit)
static int pd_joint_check(const double* p, int np) {
  if (np != 3) return 1;
  int bad = all_finite(p, np);
  if (bad) return bad;
  if (!(p[0] > 0)) return 1;
  if (!(p[1] >= 0)) return 2;
  return p[2] >= 0 ? 0 : 3;
}
static void pd_joint_eval(const double* p, int np, int nj, const double* q_ref, const double* q_ref_dot,
                          const double* q_ref_ddot, const double* q, const double* q_dot, double kp, double kd,
                          const double* schur, const double* offset, double* work, double* tau) {
  (void)np;
  (void)q_ref_ddot;
  (void)kp;
  (void)kd;
  (void)schur;
  (void)offset;
  (void)work;
  const double k_p = p[0], k_d = p[1], limit = p[2];
  for (int i = 0; i < nj; i++) {
    double f = k_p * (q_ref[i] - q[i]) + k_d * (q_ref_dot[i] - q_dot[i]);
    if (limit > 0) f = fmin(fmax(f, -limit), limit);  // np.clip(f, -limit, limit)
    tau[i] = f;
  }
}

// =============================================================================== tables
const snake_joint_kernel SNAKE_JOINTS[] = {
    {"pfl", pfl_joint_check, pfl_joint_eval},
    {"pd", pd_joint_check, pd_joint_eval},
};
const int SNAKE_NJOINTS = sizeof(SNAKE_JOINTS) / sizeof(SNAKE_JOINTS[0]);

const snake_path_kernel SNAKE_PATHS[] = {
    {"slope", slope_check, slope_project, slope_point, slope_tangent, slope_lookahead, zero_curvature,
     slope_arc_length},
    {"straight", straight_check, straight_project, straight_point, straight_tangent, unit_lookahead,
     zero_curvature, unit_arc_length},
    {"circle", circle_check, circle_project, circle_point, circle_tangent, unit_lookahead, circle_curvature,
     unit_arc_length},
    {"sine", sine_check, sine_project, sine_point, sine_tangent, sine_lookahead, sine_curvature,
     sine_arc_length},
    {"waypoints", waypoints_check, waypoints_project, waypoints_point, waypoints_tangent, unit_lookahead,
     waypoints_curvature, unit_arc_length},
};
const int SNAKE_NPATHS = sizeof(SNAKE_PATHS) / sizeof(SNAKE_PATHS[0]);

const snake_guidance_kernel SNAKE_GUIDANCES[] = {
    {"lookahead", lookahead_check, no_memory, no_init, lookahead_eval},
    {"rate", rate_check, no_memory, no_init, rate_eval},
    {"los", los_check, los_memory, no_init, los_eval},
    {"ilos", ilos_check, ilos_memory, no_init, ilos_eval},
    {"alos", alos_check, ilos_memory, no_init, alos_eval},
    {"course_ilos", ilos_check, ilos_memory, no_init, course_ilos_eval},
};
const int SNAKE_NGUIDANCES = sizeof(SNAKE_GUIDANCES) / sizeof(SNAKE_GUIDANCES[0]);

const snake_heading_kernel SNAKE_HEADINGS[] = {
    {"zero", zero_check, no_memory, no_init, zero_eval},
    {"constant", constant_check, no_memory, no_init, constant_eval},
    {"pd", pd_check, no_memory, no_init, pd_eval},
    {"pd_ff", pd_ff_check, no_memory, no_init, pd_ff_eval},
    {"cascaded", cascaded_check, cascaded_memory, no_init, cascaded_eval},
};
const int SNAKE_NHEADINGS = sizeof(SNAKE_HEADINGS) / sizeof(SNAKE_HEADINGS[0]);

const snake_gait_kernel SNAKE_GAITS[] = {
    {"serpenoid", serpenoid_check, serpenoid_eval},
};
const int SNAKE_NGAITS = sizeof(SNAKE_GAITS) / sizeof(SNAKE_GAITS[0]);

// The index of the kernel of kind ("path", "guidance", "heading", "gait") named name, or -1.
SNAKE_EXPORT int snake_kernel_id(const char* kind, const char* name) {
  if (!kind || !name) return -1;
  if (strcmp(kind, "path") == 0) {
    for (int i = 0; i < SNAKE_NPATHS; i++) if (strcmp(SNAKE_PATHS[i].name, name) == 0) return i;
  } else if (strcmp(kind, "guidance") == 0) {
    for (int i = 0; i < SNAKE_NGUIDANCES; i++) if (strcmp(SNAKE_GUIDANCES[i].name, name) == 0) return i;
  } else if (strcmp(kind, "heading") == 0) {
    for (int i = 0; i < SNAKE_NHEADINGS; i++) if (strcmp(SNAKE_HEADINGS[i].name, name) == 0) return i;
  } else if (strcmp(kind, "gait") == 0) {
    for (int i = 0; i < SNAKE_NGAITS; i++) if (strcmp(SNAKE_GAITS[i].name, name) == 0) return i;
  } else if (strcmp(kind, "joint") == 0) {
    for (int i = 0; i < SNAKE_NJOINTS; i++) if (strcmp(SNAKE_JOINTS[i].name, name) == 0) return i;
  }
  return -1;
}

// For tests: one path operation of kernel id (PATH_OP_*), as the stack calls it: in[0..3] -> out[0..1].
SNAKE_EXPORT int snake_path_eval(int id, const double* p, int np, int op, const double* in, double* out) {
  if (id < 0 || id >= SNAKE_NPATHS || np < 0 || (np > 0 && !p) || !in || !out) return -1;
  const snake_path_kernel* k = &SNAKE_PATHS[id];
  if (k->check(p, np) != 0) return -2;
  switch (op) {
    case PATH_OP_PROJECT: out[0] = k->project(p, np, in[0], in[1], in[2] != 0, in[3]); return 0;
    case PATH_OP_POINT: k->point(p, np, in[0], out); return 0;
    case PATH_OP_LOOKAHEAD: out[0] = k->lookahead(p, np, in[0], in[1]); return 0;
    case PATH_OP_TANGENT: k->tangent(p, np, in[0], out); return 0;
    case PATH_OP_CURVATURE: out[0] = k->curvature(p, np, in[0]); return 0;
    case PATH_OP_ARC_LENGTH: out[0] = k->arc_length(p, np, in[0], in[1]); return 0;
    default: return -1;
  }
}
