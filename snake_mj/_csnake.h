// Shared declarations of the native library snake_mj/_csnake: the friction callback (_cfriction.c) and
// the controller (_ccontrol.c). Built by setup.py, loaded with ctypes by snake_mj/native.py.
#ifndef SNAKE_MJ_CSNAKE_H_
#define SNAKE_MJ_CSNAKE_H_

#include <mujoco/mujoco.h>

#if defined(_WIN32)
#define SNAKE_EXPORT __declspec(dllexport)
#else
#define SNAKE_EXPORT __attribute__((visibility("default")))
#endif

// The control callback (see _cfriction.c): the friction, then the controller if armed.
SNAKE_EXPORT void snake_friction_cb(const mjModel* m, mjData* d);

// The link friction of model m at d's current stage written into d->xfrc_applied (see _cfriction.c).
void snake_friction_write(const mjModel* m, mjData* d);

// The friction numeric of m (format 1, see _cfriction.c), or NULL if m gets no friction.
const mjtNum* snake_friction_params(const mjModel* m);

// Inside a forward pass (after the velocity stage, with the friction written): evaluate the controller
// if the simulation loop armed it in d->userdata (see _ccontrol.c); otherwise do nothing.
void snake_control_in_step(const mjModel* m, mjData* d);

// What snake_control needs, handed over as one pointer (mirrored by controllers/native.py).
typedef struct {
  const mjModel* m;
  mjData* d;
  const double* cfg;  // configuration, validated by snake_control_check
  double* mem;        // the guidance's state (snake_control_memory() doubles)
  double* out;        // the record of the last evaluation (snake_control_record_size(N) doubles)
  double* work;       // scratch (snake_control_work_size(nv, N) doubles)
} snake_control_t;

// Return codes of snake_control
enum {
  SNAKE_OK = 0,
  SNAKE_STATE_NONFINITE = 1,   // qpos or qvel holds NaN or Inf
  SNAKE_WARNED = 2,            // MuJoCo raised BADQPOS, BADQVEL, BADQACC or BADCTRL
  SNAKE_SINGULAR = 3,          // M_uu is not positive definite
  SNAKE_TORQUE_NONFINITE = 4,  // the torques are not finite
  SNAKE_UNBOUND = 5,           // snake_control_bind was not called
  SNAKE_MISMATCH = 6,          // d->userdata names a controller of another model or data
};

// d->userdata of a model built by snake_mj.model.build_spec (nuserdata >= SNAKE_USERDATA), which arms the
// controller inside mj_step: the loop writes U_TICK = k before the step; the callback then evaluates
// the controller at t = k U_PERIOD in the step's first forward pass, writes U_CODE and sets U_TICK = -1.
enum {
  U_MAGIC = 0,   // SNAKE_USERDATA_MAGIC while attached, else anything
  U_HANDLE,      // address of the snake_control_t (an integer below 2^53)
  U_PERIOD,      // control period [s]
  U_TICK,        // >= 0: armed for control instant k; -1: not armed
  U_CODE,        // return code of the last armed evaluation
  SNAKE_USERDATA
};
#define SNAKE_USERDATA_MAGIC 5145001.0

#endif  // SNAKE_MJ_CSNAKE_H_
