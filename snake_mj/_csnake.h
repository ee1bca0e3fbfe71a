// Shared declarations of the native library snake_mj/_csnake: the friction callback (_cfriction.c),
// the parts' C kernels (_cparts.c) and the controller stack (_ccontrol.c). Built by setup.py, loaded with
// ctypes by snake_mj/native.py; the controller is configured by snake_mj/ccontrol.py.
#ifndef SNAKE_MJ_CSNAKE_H_
#define SNAKE_MJ_CSNAKE_H_

#include <mujoco/mujoco.h>

#include "_cgen.h"

#if defined(_WIN32)
#define SNAKE_EXPORT __declspec(dllexport)
#else
#define SNAKE_EXPORT __attribute__((visibility("default")))
#endif

#ifndef M_PI  // not in strict C or MSVC's math.h
#define M_PI 3.14159265358979323846
#endif

// ------------------------------------------------------------------------------------ friction
// The control callback (see _cfriction.c). It acts only on data that opted in (d->userdata[U_FRICTION],
// below): the C friction, then the registered stage hook; or the registered Python friction.
SNAKE_EXPORT void snake_friction_cb(const mjModel* m, mjData* d);

// The friction of one data's Python implementation (snake_mj.friction.stage_friction), called by the
// callback for data whose U_FRICTION is SNAKE_FRICTION_PYTHON; NULL: none.
typedef void (*snake_python_friction)(const mjModel* m, mjData* d);
SNAKE_EXPORT void snake_set_python_friction(snake_python_friction fn);

// A function the friction callback calls after writing the friction, at every stage (the controller
// registers its in-step evaluation here); NULL: none.
typedef void (*snake_stage_hook)(const mjModel* m, mjData* d);
SNAKE_EXPORT void snake_set_stage_hook(snake_stage_hook hook);

// The link friction of model m at d's current stage written into d->xfrc_applied (whatever the data's
// U_FRICTION: one direct evaluation, snake_mj.native.writer).
SNAKE_EXPORT void snake_friction_write(const mjModel* m, mjData* d);

// The friction numeric of m (format 1, see _cfriction.c), or NULL if m gets no friction.
const mjtNum* snake_friction_params(const mjModel* m);

// World friction forces (eqs. 10-15) of the n link bodies first .. first+n-1 at d's current stage with
// the given coefficients, into f (n x 2).
void snake_link_forces(const mjModel* m, const mjData* d, int first, int n, double ct, double cn,
                       double mgmu_t, double mgmu_n, double vs, double* f);

// ------------------------------------------------------------------------------- part kernels
// A part implemented in Python, called back by the C stack (ctypes): 0 on success, anything else is
// the code of a failure whose exception Python keeps. in/out are laid out as in _cgen.h (HEADING_IN ...).
typedef int (*snake_hook_fn)(const double* in, double* out);
// A path implemented in Python: op is a PATH_OP_* of _cgen.h; in[0..3] -> out[0..1].
typedef int (*snake_path_hook_fn)(int op, const double* in, double* out);

// A path as the stack sees it: a C kernel (kernel >= 0) with its parameters, or a Python hook.
typedef struct {
  int kernel;               // index into the path kernels, or SNAKE_HOOK
  const double* p;          // parameters (the part's, in declaration order)
  int np;
  snake_path_hook_fn hook;  // when kernel == SNAKE_HOOK
} snake_path;

enum { SNAKE_NONE = -1, SNAKE_HOOK = -2 };

// path geometry (controllers/paths.py): each returns 0, or a nonzero code (a hook failed)
int snake_path_project(const snake_path* path, double x, double y, int has_hint, double hint, double* g);
int snake_path_point(const snake_path* path, double g, double* xy);
int snake_path_tangent(const snake_path* path, double g, double* t);
int snake_path_lookahead(const snake_path* path, double g, double dist, double* out);
int snake_path_curvature(const snake_path* path, double g, double* kappa);

// Kernel tables (_cparts.c). check returns 0 if the np parameters are valid, else 1 + the index of the
// offending one; memory is the number of doubles of state a guidance or heading kernel keeps.
typedef struct {
  const char* name;
  int (*check)(const double* p, int np);
  double (*project)(const double* p, int np, double x, double y, int has_hint, double hint);
  void (*point)(const double* p, int np, double g, double* xy);
  void (*tangent)(const double* p, int np, double g, double* t);
  double (*lookahead)(const double* p, int np, double g, double dist);
  double (*curvature)(const double* p, int np, double g);
  double (*arc_length)(const double* p, int np, double a, double b);
} snake_path_kernel;

typedef struct {
  const char* name;
  int (*check)(const double* p, int np);
  int (*memory)(const double* p, int np);
  void (*init)(const double* p, int np, double* mem);
  // in: GUIDANCE_IN, out: GUIDANCE_OUT
  int (*eval)(const double* p, int np, double* mem, const snake_path* path, const double* in, double* out);
} snake_guidance_kernel;

typedef struct {
  const char* name;
  int (*check)(const double* p, int np);
  int (*memory)(const double* p, int np);
  void (*init)(const double* p, int np, double* mem);
  // in: HEADING_IN with its offsets for nj joints (off), out: HEADING_OUT
  int (*eval)(const double* p, int np, double* mem, const double* in, const int* off, int nj, double* out);
} snake_heading_kernel;

typedef struct {
  const char* name;
  int (*check)(const double* p, int np);
  // S, S', S'' (nj each) at time t
  void (*eval)(const double* p, int np, double t, int nj, double* s, double* s_dot, double* s_ddot);
} snake_gait_kernel;

// A joint law (controllers/joint.py): the torques tau (nj) from the reference, the state, the
// configuration's joint gains (eq. 29) and the PFL terms (eq. 21); work holds nj doubles of scratch.
typedef struct {
  const char* name;
  int (*check)(const double* p, int np);
  void (*eval)(const double* p, int np, int nj, const double* q_ref, const double* q_ref_dot,
               const double* q_ref_ddot, const double* q, const double* q_dot, double kp, double kd,
               const double* schur, const double* offset, double* work, double* tau);
} snake_joint_kernel;

extern const snake_joint_kernel SNAKE_JOINTS[];
extern const int SNAKE_NJOINTS;
extern const snake_path_kernel SNAKE_PATHS[];
extern const int SNAKE_NPATHS;
extern const snake_guidance_kernel SNAKE_GUIDANCES[];
extern const int SNAKE_NGUIDANCES;
extern const snake_heading_kernel SNAKE_HEADINGS[];
extern const int SNAKE_NHEADINGS;
extern const snake_gait_kernel SNAKE_GAITS[];
extern const int SNAKE_NGAITS;

// (a + pi) mod 2 pi - pi with the floor convention of Python's and numpy's %: in [-pi, pi)
double snake_wrap_pi(double a);

// Offsets of a layout of _cgen.h (its width codes) for n links into off[count]; returns the size.
long long snake_layout_offsets(const int* widths, int count, int n, int* off);

// ------------------------------------------------------------------------------- the controller
// What snake_control needs, handed over as one pointer (mirrored by snake_mj/ccontrol.py).
typedef struct {
  const mjModel* m;
  mjData* d;                     // NULL: any MjData of m (a batch's)
  const double* cfg;             // configuration, validated by snake_control_check
  double* mem;                   // the stack's and its parts' state (cfg[K_MEM_SIZE] doubles)
  double* out;                   // the record of the last evaluation (SIGNALS, one row)
  double* work;                  // scratch (snake_control_work_size(nv, N) doubles)
  snake_hook_fn heading_hook;    // the parts implemented in Python (NULL where the part has a kernel)
  snake_hook_fn guidance_hook;
  snake_hook_fn gait_hook;
  snake_path_hook_fn path_hook;
} snake_control_t;

// Return codes of snake_control
enum {
  SNAKE_OK = 0,
  SNAKE_STATE_NONFINITE = 1,   // qpos or qvel holds NaN or Inf
  SNAKE_WARNED = 2,            // MuJoCo raised BADQPOS, BADQVEL, BADQACC or BADCTRL
  SNAKE_SINGULAR = 3,          // M_uu is not positive definite
  SNAKE_TORQUE_NONFINITE = 4,  // the torques are not finite
  SNAKE_UNBOUND = 5,           // snake_control_bind was not called
  SNAKE_MISMATCH = 6,          // no usable handle: d->userdata names no attached controller, or one of
                               // another model or data, or a part it calls back has no hook
  SNAKE_HOOK_FAILED = 7,       // a part implemented in Python raised (Python keeps the exception)
};

// d->userdata of a model built by snake_mj.model.build_spec (nuserdata >= SNAKE_USERDATA). The first
// SNAKE_CONTROL_USERDATA entries arm the controller inside mj_step: the loop writes U_TICK = k before the
// step; the stage hook then evaluates the controller attached at U_SLOT at t = k U_PERIOD in the step's
// first forward pass, writes U_CODE and sets U_TICK = -1. U_FRICTION opts this one data into the
// process-global friction callback, so that a run in one thread never gets the friction another
// thread's run installed (MuJoCo zeroes userdata: a data never opted in gets nothing).
enum {
  U_MAGIC = 0,   // SNAKE_USERDATA_MAGIC while attached, else anything
  U_SLOT,        // slot of the controller (snake_control_attach)
  U_PERIOD,      // control period [s]
  U_TICK,        // >= 0: armed for control instant k; -1: not armed
  U_CODE,        // return code of the last armed evaluation
  U_FRICTION,    // SNAKE_FRICTION_NATIVE or SNAKE_FRICTION_PYTHON: which friction acts; else none
  SNAKE_USERDATA
};
#define SNAKE_CONTROL_USERDATA U_FRICTION
#define SNAKE_USERDATA_MAGIC 5145001.0
#define SNAKE_FRICTION_NATIVE 7351001.0
#define SNAKE_FRICTION_PYTHON 7351002.0
#define SNAKE_MAX_SLOTS 65536

#endif  // SNAKE_MJ_CSNAKE_H_
