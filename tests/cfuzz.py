"""A fuzz of the native library's entry points (issue 10, point 7), run as a subprocess by
``tests/test_reliability_cfuzz.py`` so that a crash is a failed test, not a dead test run.

    python -m tests.cfuzz SEED ROUNDS [LIBRARY]

LIBRARY: a build of the library to drive instead of the one ``snake_mj.native`` finds (the slow test
passes one built with AddressSanitizer and UndefinedBehaviorSanitizer). Every call must return one of
its documented values; the script prints one line of counts and exits 0, or raises.

What it drives, with random sizes and configurations:

* ``snake_control_record_size``, ``snake_control_work_size``: any n and nv, including the int range's
  ends: -1, or the size the layouts give (64-bit arithmetic, no overflow).
* ``snake_control_check``: the configuration of a real controller (random N, paths, laws, gaits) with
  random entries replaced (NaN, infinities, huge, negative, off-by-one indices, fractions), truncated or
  extended; a configuration it accepts is then evaluated (``snake_control``) with buffers of the sizes
  that configuration declares, at a random state: the return code must be one of ``CODES``.
* the in-step hook: random userdata (magic, slot, tick, period, the friction opt-in) on a data stepped
  under the callback: refused (code 6) unless it names the attached controller of that very data.
* ``snake_kernel_id``, ``snake_kernel_memory``, ``snake_path_eval``, ``snake_friction_check`` with
  random kinds, ids, operations, parameter counts, NULL pointers and malformed friction numerics.
"""

from __future__ import annotations

import ctypes
import math
import sys

import mujoco
import numpy as np

NASTY = [math.nan, math.inf, -math.inf, -1.0, 0.0, 0.5, 1e300, -1e300, 2.0**31, 2.0**31 - 1, 2.0**63, 1e9,
         -2.0, -3.0, 5e-324, 65535.0, 65536.0, 1e5, 1e4 + 1]


def _lib(path: str | None):
    from snake_mj import native

    if path:
        from pathlib import Path

        native._candidates = lambda: [Path(path)]
        native._load.cache_clear()
    if not native.available():
        raise SystemExit(f"native library unavailable: {native.why_unavailable()}")
    return native, native._library()


def _controller(rng):
    from snake_mj.controllers import (ConstantRate, GaitController, JointGains, Lookahead, PathFollowingController,
                             SaturatedHeadingPD, Serpenoid, ZeroOffset)
    from snake_mj.controllers.heading import ConstantOffset
    from snake_mj.controllers.paths import Circle, Sine, Slope, Straight

    paths = [lambda: Slope(kappa_1=rng.uniform(-3, 3), kappa_2=rng.uniform(-3, 3)),
             lambda: Straight(origin=tuple(rng.normal(size=2)), direction=(1.0, rng.uniform(-2, 2))),
             lambda: Circle(center=tuple(rng.normal(size=2)), radius=rng.uniform(0.5, 5)),
             lambda: Sine(amplitude=rng.uniform(0.1, 2), wavelength=rng.uniform(1, 6))]
    heads = [lambda: SaturatedHeadingPD(k_p=rng.uniform(0.1, 3), k_d=rng.uniform(0, 1),
                                        phi0_max=rng.uniform(0.05, 1)),
             ZeroOffset, lambda: ConstantOffset(phi0=rng.uniform(-0.3, 0.3))]
    guid = [lambda: Lookahead(rng.uniform(0.1, 3)), lambda: ConstantRate(rng.uniform(-1, 1), rng.uniform(-2, 2))]
    gait = Serpenoid(alpha=rng.uniform(0, 0.8), omega=rng.uniform(0.1, 3), delta=rng.uniform(0, 1))
    if rng.random() < 0.15:
        return GaitController(gait=gait, phi0=rng.uniform(-0.2, 0.2))
    return PathFollowingController(paths[rng.integers(4)](), heads[rng.integers(3)](), gait=gait,
                                   joint_gains=JointGains(rng.uniform(1, 500), rng.uniform(0, 200)),
                                   guidance=guid[rng.integers(2)]())


def _mutate(cfg: np.ndarray, rng) -> np.ndarray:
    out = cfg.copy()
    for _ in range(int(rng.integers(1, 4))):
        i = int(rng.integers(out.size))
        r = rng.random()
        if r < 0.4:
            out[i] = NASTY[rng.integers(len(NASTY))]
        elif r < 0.7:
            out[i] = out[i] + rng.choice([-1.0, 1.0, -0.5, 7.0, out.size])
        else:
            out[i] = float(rng.integers(-5, out.size + 5))
    r = rng.random()
    if r < 0.1:
        out = out[:int(rng.integers(0, out.size))]
    elif r < 0.2:
        out = np.concatenate([out, rng.normal(size=int(rng.integers(1, 20)))])
    return np.ascontiguousarray(out)


def fuzz(seed: int, rounds: int, library: str | None = None) -> dict:
    from snake_mj import ccontrol as cc, signals
    from snake_mj.model import CONTROL_USERDATA, FRICTION_NUMERIC, build_model, friction_numeric
    from snake_mj.params import SnakeParams
    from snake_mj.plant import Plant
    from tests.conftest import random_state

    native, lib = _lib(library)
    rng = np.random.default_rng(seed)
    counts = dict.fromkeys(("sizes", "checked", "accepted", "evaluated", "userdata", "kernels", "numerics"), 0)

    # -- sizes ------------------------------------------------------------------------------------------
    ints = [-2**31, -1, 0, 1, 2, 3, 200, 10000, 10001, 46341, 100000, 2**31 - 1]
    for _ in range(rounds * 20):
        n = int(rng.choice(ints)) if rng.random() < 0.3 else int(rng.integers(-10, 20000))
        nv = n + 2 if rng.random() < 0.7 else int(rng.choice(ints))
        rec, work = lib.snake_control_record_size(n), lib.snake_control_work_size(nv, n)
        if 2 <= n <= 10000:
            assert rec == signals.SIGNALS.size(n), (n, rec)
        else:
            assert rec == -1, (n, rec)
        if 2 <= n <= 10000 and nv == n + 2:
            assert work >= nv * nv + 10 * n, (n, nv, work)
        else:
            assert work == -1, (n, nv, work)
        counts["sizes"] += 1

    # -- configurations ---------------------------------------------------------------------------------
    for r in range(rounds):
        n = int(rng.integers(2, 13))
        params = SnakeParams(n_links=n)
        plant = Plant(params, build_model(params))
        plant.set_state(random_state(rng, n, scale=0.3))
        try:
            fast = cc.compile_controller(_controller(rng), plant)
        except cc.NoCForm:
            continue
        fast.reset(1e-3)
        m = plant.model
        for _ in range(20):
            cfg = _mutate(fast.config, rng)
            code = lib.snake_control_check(ctypes.c_void_p(m._address), cfg.ctypes.data, cfg.size)
            counts["checked"] += 1
            assert 0 <= code <= max(cfg.size, 1) + 64, code
            if code:
                continue
            counts["accepted"] += 1
            if cfg[cc._HEADER.index("mem_size")] > 1e6:    # accepted (up to 1e9), too big to allocate here
                continue
            mem = np.zeros(int(cfg[cc._HEADER.index("mem_size")]))
            record = np.full(lib.snake_control_record_size(n), np.nan)
            work = np.zeros(lib.snake_control_work_size(m.nv, n))
            lib.snake_control_reset(cfg.ctypes.data, mem.ctypes.data)
            h = cc._Handle(m._address, plant.data._address, cfg.ctypes.data, mem.ctypes.data,
                           record.ctypes.data, work.ctypes.data)
            for hook in ("heading_hook", "guidance_hook", "gait_hook", "path_hook"):
                setattr(h, hook, getattr(fast._handle, hook))
            plant.set_state(random_state(rng, n, scale=rng.choice([0.0, 0.3, 1e3])))
            got = lib.snake_control(ctypes.addressof(h), float(rng.uniform(0, 100)))
            assert got in cc.CODES, got
            counts["evaluated"] += 1

        # -- the in-step hook with random userdata -------------------------------------------------------
        other = mujoco.MjData(m)
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # as snake_mj.sim: no silent reset
        with native.native_friction(plant.data), fast.in_step(1e-3) as ud:
            slot = float(ud[1])
            for _ in range(10):
                target = plant.data if rng.random() < 0.3 else other
                values = [float(lib.snake_control_userdata_magic()), slot, 1e-3, float(rng.integers(0, 100)), 0.0,
                          native.friction_mode()]
                for i in rng.choice(len(values), size=int(rng.integers(0, 3)), replace=False):
                    values[i] = NASTY[rng.integers(len(NASTY))] if rng.random() < 0.7 else float(rng.integers(-3, 70000))
                target.userdata[:len(values)] = values
                mujoco.mj_step(m, target)
                armed = (values[0] == lib.snake_control_userdata_magic() and values[3] >= 0 and
                         values[5] == native.friction_mode())
                if armed:
                    assert target.userdata[cc.TICK] == -1.0
                    code = int(target.userdata[cc.CODE])
                    assert code in cc.CODES, code
                    if target is other:
                        assert code == 6, (values, code)     # never another data's controller
                counts["userdata"] += 1
            ud[cc.TICK] = -1.0
        other.userdata[:] = 0.0
        fast.detach()

    # -- kernels, paths, friction numerics --------------------------------------------------------------
    for _ in range(rounds * 20):
        kind = rng.choice([b"path", b"guidance", b"heading", b"gait", b"", b"\xff\xfe", None])
        name = rng.choice([b"slope", b"sine", b"pd", b"lookahead", b"serpenoid", b"x" * 300, None])
        kid = lib.snake_kernel_id(kind, name)
        assert kid >= -1
        np_ = int(rng.integers(0, 8))
        p = np.ascontiguousarray(rng.choice(NASTY + list(rng.normal(size=5)), size=max(np_, 1)))
        mem = lib.snake_kernel_memory(int(rng.integers(-1, 4)), int(rng.integers(-2, 5)),
                                      p.ctypes.data if rng.random() < 0.9 else None, np_)
        assert mem >= -1
        inp = np.ascontiguousarray(rng.choice(NASTY + list(rng.normal(size=4)), size=4))
        out = np.zeros(2)
        code = lib.snake_path_eval(int(rng.integers(-2, 6)), p.ctypes.data if rng.random() < 0.9 else None, np_,
                                   int(rng.integers(-1, 8)), inp.ctypes.data if rng.random() < 0.9 else None,
                                   out.ctypes.data if rng.random() < 0.9 else None)
        assert code in (0, -1, -2), code
        counts["kernels"] += 1
    assert lib.snake_control_check(None, None, 40) != 0
    assert lib.snake_control(None, 0.0) in cc.CODES and lib.snake_control(None, 0.0) != 0
    assert lib.snake_friction_check(None) != 0
    for _ in range(rounds):
        n = int(rng.integers(1, 6))
        spec = mujoco.MjSpec()
        body = spec.worldbody
        for i in range(n):
            body = body.add_body(name=f"link_{n - i}")
            body.add_geom(size=[0.1, 0, 0])
            body.add_joint(type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        data = friction_numeric(SnakeParams(n_links=max(n, 2)))
        data = [NASTY[rng.integers(len(NASTY))] if rng.random() < 0.3 else x for x in data]
        if rng.random() < 0.2:
            data = data[:int(rng.integers(1, len(data)))]
        spec.add_numeric(name=FRICTION_NUMERIC, data=data)
        spec.nuserdata = int(rng.choice([0, CONTROL_USERDATA, 6, 7]))
        m = spec.compile()
        status = lib.snake_friction_check(ctypes.c_void_p(m._address))
        assert 0 <= status <= 5
        d = mujoco.MjData(m)
        d.qvel[:] = rng.normal(size=m.nv)
        if m.nuserdata >= 6:
            d.userdata[5] = native.friction_mode()
        lib.snake_friction_cb(ctypes.c_void_p(m._address), ctypes.c_void_p(d._address))
        if status != 0:
            assert not d.xfrc_applied.any()
        counts["numerics"] += 1
    return counts


if __name__ == "__main__":
    seed, rounds = int(sys.argv[1]), int(sys.argv[2])
    print(fuzz(seed, rounds, sys.argv[3] if len(sys.argv) > 3 else None), flush=True)
