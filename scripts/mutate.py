"""Mutation testing: plant realistic one-line bugs, one at a time, and see whether the tests notice.

Each mutant replaces one exact piece of one line of the source (Python or C) by a plausible wrong one:
a sign in the friction, the PFL or the heading law, swapped gains, a shifted phase, a dropped
saturation, a doubled look-ahead, the filter (37)'s damping sign, swapped values on the way from a
Python part back to the C controller, columns swapped on the way to the recorder, ... For each, in a scratch copy of the repository (its tracked files as they are in the work
tree; the C library rebuilt there for C mutants), a fast selection of the test suite runs with a
timeout. The mutant is *killed* if the selection fails (a hang counts as killed and is reported as
such), *survived* if it passes, *stale* if its line is no longer in the source (update the list), and
*broken* if the C library does not build with it. A survivor names a bug the suite would let through.

    python scripts/mutate.py                         # every mutant, the default selection
    python scripts/mutate.py --list                  # the mutants and what each plants
    python scripts/mutate.py --only pfl-offset-sign,c-steering-sign --json out.json
    python scripts/mutate.py --select "tests/test_equations.py -x"     # another selection

The default selection is ``-m "not slow" -x`` over the whole suite with the tests stated from the
equations first (``tests/test_equations.py``, ``tests/test_guidance_geometry.py``), so that a killed
mutant usually stops within a minute. See docs/testing.md for the current kill rate. Not part of CI.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the tests stated from the equations first, so that what kills a mutant says which kind of test did
FIRST = ("tests/test_equations.py", "tests/test_guidance_geometry.py")
DEFAULT_SELECT = "-m 'not slow' -x " + " ".join(FIRST) + " <the other tests/test_*.py>"


@dataclass(frozen=True)
class Mutant:
    """Replace ``old`` (found exactly once in ``path``, within one line) by ``new``."""

    id: str
    path: str
    old: str
    new: str
    what: str

    @property
    def is_c(self) -> bool:
        return self.path.endswith((".c", ".h"))


M = Mutant
MUTANTS = [
    # --- friction (eqs. 10-16)
    M("friction-sign", "snake_mj/friction.py", "ft = vt * -p.c_t", "ft = vt * p.c_t",
      "Python friction: the tangential force pushes instead of resisting"),
    M("friction-swap-ct-cn", "snake_mj/friction.py", "fn = vn * -p.c_n", "fn = vn * -p.c_t",
      "Python friction: the normal coefficient replaced by the tangential one"),
    M("c-friction-sign", "snake_mj/_cfriction.c", "mjtNum fn = -cn * vn;", "mjtNum fn = cn * vn;",
      "C friction: the normal force pushes instead of resisting"),
    M("c-friction-swap", "snake_mj/_cfriction.c", "mjtNum ft = -ct * vt;", "mjtNum ft = -cn * vt;",
      "C friction: c_n used for the tangential direction"),
    # --- PFL (eq. 21) and the heading dynamics' terms (eq. 22b)
    M("pfl-offset-sign", "controllers/pfl.py", "offset=h[a] - G @ h_u,", "offset=h[a] + G @ h_u,",
      "Python PFL: the sign of the M_au M_uu^-1 h_u term"),
    M("pfl-schur-sign", "controllers/pfl.py", "schur=M[ix_aa] - G @ M_au.T,", "schur=M[ix_aa] + G @ M_au.T,",
      "Python PFL: the Schur complement with the wrong sign"),
    M("c-pfl-offset-sign", "snake_mj/_ccontrol.c",
      "offset[i] = hvec[(int)jv[i]] - (g[0] * hu[0]", "offset[i] = hvec[(int)jv[i]] + (g[0] * hu[0]",
      "C PFL: the sign of the M_au M_uu^-1 h_u term"),
    M("c-pfl-friction-dropped", "snake_mj/_ccontrol.c",
      "for (int i = 0; i < nv; i++) hvec[i] = d->qfrc_bias[i] - tau_f[i];",
      "for (int i = 0; i < nv; i++) hvec[i] = d->qfrc_bias[i];",
      "C PFL: h without the friction (not compensated)"),
    M("c-beta-sign", "snake_mj/_ccontrol.c", "beta[i] = (double)(i + 1) / n - g[2];",
      "beta[i] = (double)(i + 1) / n + g[2];", "C: a sign in beta (eq. 22b), which the paper's law divides by"),
    # --- gait (eq. 28) and joint law (eq. 29)
    M("gains-swapped", "controllers/gait.py",
      "return q_ref_ddot + gains.k_d * (q_ref_dot - q_dot) + gains.k_p * (q_ref - q)",
      "return q_ref_ddot + gains.k_p * (q_ref_dot - q_dot) + gains.k_d * (q_ref - q)",
      "Python joint law: k_p and k_d swapped"),
    M("phase-shifted", "controllers/gait.py", "phase = self.omega * t + np.arange(n_joints) * self.delta",
      "phase = self.omega * t + np.arange(1, n_joints + 1) * self.delta",
      "Python serpenoid: phase i delta instead of (i - 1) delta"),
    M("phase-reversed", "controllers/gait.py", "phase = self.omega * t + np.arange(n_joints) * self.delta",
      "phase = self.omega * t - np.arange(n_joints) * self.delta",
      "Python serpenoid: the wave travels the other way"),
    M("feedforward-dropped", "controllers/gait.py", "return q_ref_ddot + gains.k_d", "return gains.k_d",
      "Python joint law: no q_ref'' feed-forward"),
    M("c-gains-swapped", "snake_mj/_ccontrol.c",
      "vartheta[i] = (S_ddot[i] + phi0_ddot) + kd * ((S_dot[i] + phi0_dot) - qd[i]) + kp * (q_ref[i] - q[i]);",
      "vartheta[i] = (S_ddot[i] + phi0_ddot) + kp * ((S_dot[i] + phi0_dot) - qd[i]) + kd * (q_ref[i] - q[i]);",
      "C joint law: k_p and k_d swapped"),
    M("c-offset-rate-dropped", "snake_mj/_ccontrol.c", "kd * ((S_dot[i] + phi0_dot) - qd[i])",
      "kd * (S_dot[i] - qd[i])", "C joint law: phi0' left out of q_ref' (matters for the paper's law)"),
    M("c-phase-shifted", "snake_mj/_cparts.c", "const double phase = omega * t + i * delta;",
      "const double phase = omega * t + (i + 1) * delta;", "C serpenoid: phase i delta instead of (i - 1) delta"),
    # --- heading laws
    M("steering-sign", "controllers/heading.py",
      "return Offset(-min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=-demand)",
      "return Offset(min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=demand)",
      "Python pd law: phi0 = +sat(...), steering away from the target"),
    M("saturation-dropped", "controllers/heading.py",
      "return Offset(-min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=-demand)",
      "return Offset(-demand, phi0_demanded=-demand)", "Python pd law: no saturation"),
    M("pd-kd-sign", "controllers/heading.py",
      "demand = self.k_p * ctx.heading_error - self.k_d * ctx.heading_rate",
      "demand = self.k_p * ctx.heading_error + self.k_d * ctx.heading_rate",
      "Python pd law: the derivative term with the wrong sign"),
    M("default-bound", "controllers/heading.py", 'phi0_max: float = param(math.pi / 4, "rad"',
      'phi0_max: float = param(math.pi / 2, "rad"', "the documented default |phi0| <= pi/4 changed to pi/2"),
    M("default-gain", "controllers/heading.py", 'k_p: float = param(0.6, "rad/rad"',
      'k_p: float = param(0.5, "rad/rad"', "the documented default k_p = 0.6 changed"),
    M("heading-error-sign", "controllers/path_following.py",
      "heading_error = float(wrap_angle(theta_d - heading))",
      "heading_error = float(wrap_angle(heading - theta_d))", "Python: theta~ = theta_bar - theta_d"),
    M("c-steering-sign", "snake_mj/_cparts.c", "out[HOUT_PHI0_AT] = -fmin(fmax(demand, -p[2]), p[2]);",
      "out[HOUT_PHI0_AT] = fmin(fmax(demand, -p[2]), p[2]);", "C pd law: phi0 = +sat(...) (the C form alone)"),
    M("c-saturation-dropped", "snake_mj/_cparts.c", "out[HOUT_PHI0_AT] = -fmin(fmax(demand, -p[2]), p[2]);",
      "out[HOUT_PHI0_AT] = -demand;", "C pd law: no saturation"),
    M("c-heading-error-sign", "snake_mj/_ccontrol.c", "heading_error = snake_wrap_pi(theta_d - heading);",
      "heading_error = snake_wrap_pi(heading - theta_d);", "C: theta~ = theta_bar - theta_d"),
    M("filter-damping-sign", "controllers/heading.py",
      "A = np.array([[0.0, 1.0], [-omega_n**2, -2 * zeta * omega_n]])",
      "A = np.array([[0.0, 1.0], [-omega_n**2, 2 * zeta * omega_n]])", "filter (37): the damping's sign"),
    M("filter-output-sign", "controllers/heading.py",
      "ydd = self.omega_n**2 * (u - y) - 2 * self.zeta * self.omega_n * yd",
      "ydd = self.omega_n**2 * (u - y) + 2 * self.zeta * self.omega_n * yd",
      "filter (37): the damping's sign in the second derivative it reports"),
    M("paper-eq40-sign", "controllers/heading.py",
      "phi0_new = phi0 / (1 + eps) - eps / (1 + eps) * (f_n + sigma) / b",
      "phi0_new = phi0 / (1 + eps) + eps / (1 + eps) * (f_n + sigma) / b", "paper law: a sign in eq. (40)"),
    M("paper-sigma-kd-sign", "controllers/heading.py",
      "sigma = self.k_theta_p * ctx.heading_error + self.k_theta_d * heading_error_rate + theta_d_ddot",
      "sigma = self.k_theta_p * ctx.heading_error - self.k_theta_d * heading_error_rate + theta_d_ddot",
      "paper law: a sign in eq. (34)"),
    # --- guidance (eqs. 57-58) and paths
    M("lookahead-doubled", "controllers/guidance.py", "return path.lookahead(gamma_closest, self.distance)",
      "return path.lookahead(gamma_closest, 2 * self.distance)", "Python: the look-ahead doubled"),
    M("atan2-swapped", "controllers/guidance.py",
      "theta_d = math.atan2(target[1] - ctx.cm[1], target[0] - ctx.cm[0])",
      "theta_d = math.atan2(target[0] - ctx.cm[0], target[1] - ctx.cm[1])", "Python: atan2's arguments swapped"),
    M("rate-sign", "controllers/guidance.py", "return self.gamma0 + self.rate * t",
      "return self.gamma0 - self.rate * t", "Python: the constant-rate target runs backwards"),
    M("cross-track-sign", "controllers/paths.py",
      "e = float(np.dot(p - self.point(gamma_star), self.normal(gamma_star)))",
      "e = float(np.dot(self.point(gamma_star) - p, self.normal(gamma_star)))",
      "paths: e > 0 to the right instead of the left"),
    M("c-lookahead-doubled", "snake_mj/_cparts.c",
      "int code = snake_path_lookahead(path, in[GIN_GAMMA_CLOSEST_AT], p[0], &gamma);",
      "int code = snake_path_lookahead(path, in[GIN_GAMMA_CLOSEST_AT], 2 * p[0], &gamma);",
      "C: the look-ahead doubled"),
    M("c-slope-lookahead", "snake_mj/_cparts.c", "return g + dist / slope_speed(p);", "return g + dist;",
      "C slope: the look-ahead in units of gamma instead of metres"),
    M("c-atan2-swapped", "snake_mj/_cparts.c",
      "return guidance_out(out, atan2(target[1] - in[GIN_CM_AT + 1], target[0] - in[GIN_CM_AT]), gamma, NAN);",
      "return guidance_out(out, atan2(target[0] - in[GIN_CM_AT], target[1] - in[GIN_CM_AT + 1]), gamma, NAN);",
      "C: atan2's arguments swapped"),
    M("c-rate-sign", "snake_mj/_cparts.c", "return los_to(path, p[1] + p[0] * in[GIN_T_AT], in, out);",
      "return los_to(path, p[1] - p[0] * in[GIN_T_AT], in, out);", "C: the constant-rate target runs backwards"),
    M("c-cross-track-sign", "snake_mj/_ccontrol.c",
      "e = (cmx - point[0]) * (-tangent[1] / len) + (cmy - point[1]) * (tangent[0] / len);",
      "e = (point[0] - cmx) * (-tangent[1] / len) + (point[1] - cmy) * (tangent[0] / len);",
      "C: e > 0 to the right"),
    M("c-circle-project", "snake_mj/_cparts.c", "return ref + r * snake_wrap_pi(atan2(dy, dx) - ref / r);",
      "return ref + r * snake_wrap_pi(atan2(dx, dy) - ref / r);", "C circle: the closest point's angle swapped"),
    # --- the Python parts called back from C ("mixed")
    M("mixed-offset-rates-swapped", "snake_mj/ccontrol.py",
      "w[o[0]], w[o[1]], w[o[2]], w[o[3]] = off.phi0, off.phi0_dot, off.phi0_ddot, off.phi0_demanded",
      "w[o[0]], w[o[1]], w[o[2]], w[o[3]] = off.phi0, off.phi0_ddot, off.phi0_dot, off.phi0_demanded",
      "mixed: a Python heading law's phi0' and phi0'' swapped on the way back to C"),
    M("mixed-gait-rates-swapped", "snake_mj/ccontrol.py",
      "gait_out[:nj], gait_out[nj:2 * nj], gait_out[2 * nj:] = S, Sd, Sdd",
      "gait_out[:nj], gait_out[nj:2 * nj], gait_out[2 * nj:] = S, Sdd, Sd",
      "mixed: a Python gait's S' and S'' swapped on the way back to C"),
    M("mixed-path-point-swapped", "snake_mj/ccontrol.py", "                    x, y = part.point(inp[0])",
      "                    y, x = part.point(inp[0])", "mixed: a Python path's point with x and y swapped"),
    # --- the plant's state and the output path
    M("cm-velocity-sign", "snake_mj/plant.py",
      "cm_vel = np.array([qvel[vx] + as_ @ theta_dot, qvel[vy] - ac @ theta_dot])",
      "cm_vel = np.array([qvel[vx] - as_ @ theta_dot, qvel[vy] - ac @ theta_dot])", "Plant: a sign in the CM velocity"),
    M("record-columns-swapped", "snake_mj/recording/contract.py",
      "cols = np.concatenate([np.arange(*offsets[s.name]) for s in sigs])",
      "cols = np.concatenate([np.arange(*offsets[s.name]) for s in sigs[::-1]])",
      "recorder: the columns of an entity of two signals swapped (theta_bar drawn as theta_d, and back)"),
    M("record-arrows-swapped", "snake_mj/recording/recorder.py",
      "for j, angle in enumerate((heading, desired)):", "for j, angle in enumerate((desired, heading)):",
      "recorder: the heading and desired-heading arrows swapped"),
    M("record-link-length", "snake_mj/recording/recorder.py",
      "translations, quaternions = capsule_poses(link_positions(cm, theta, self.half_length), theta,",
      "translations, quaternions = capsule_poses(link_positions(cm, theta, 2 * self.half_length), theta,",
      "recorder: link positions drawn with twice the half-length"),
    M("summary-last-quarter", "snake_mj/metrics.py", "return t >= t[0] + 0.75 * (t[-1] - t[0])",
      "return t >= t[0] + 0.25 * (t[-1] - t[0])", "summary: the 'last quarter' from the last three quarters"),
]


# ----------------------------------------------------------------------------------------- running

def tracked_files(root: Path) -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True).stdout
    return [f for f in out.decode().split("\0") if f]


def make_scratch(root: Path) -> Path:
    """A copy of the tracked files of ``root``'s work tree, with the C library built in place."""
    scratch = Path(tempfile.mkdtemp(prefix="snake-mj-mutants-"))
    for rel in tracked_files(root):
        src, dst = root / rel, scratch / rel
        if src.is_symlink():       # snake_mj/controllers -> ../controllers: a link again, not skipped
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.symlink(os.readlink(src), dst)
        elif src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    if not build(scratch):
        raise SystemExit(f"the unmutated C library does not build in {scratch}")
    return scratch


def build(scratch: Path) -> bool:
    r = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace", "--force"], cwd=scratch,
                       capture_output=True, text=True)
    return r.returncode == 0 and any((scratch / "snake_mj").glob("_csnake*.so"))


def apply(scratch: Path, m: Mutant) -> str | None:
    """Plant m; the original text of the file, or None if ``old`` is not there exactly once."""
    f = scratch / m.path
    text = f.read_text()
    if text.count(m.old) != 1:
        return None
    f.write_text(text.replace(m.old, m.new))
    return text


def run_tests(scratch: Path, select: list[str], test_timeout: float,
              timeout: float) -> tuple[str, str, float]:
    """("passed" | "failed" | "hang", the first failure or "", seconds)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SNAKE_MJ_NATIVE")}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--timeout", str(test_timeout),
           *select]
    start = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "hang", f"the selection did not finish in {timeout:.0f} s", time.perf_counter() - start
    took = time.perf_counter() - start
    if r.returncode == 0:
        return "passed", "", took
    lines = r.stdout.splitlines()
    first = next((ln for ln in lines if ln.startswith(("FAILED", "ERROR"))), "")
    if "Failed: Timeout" in r.stdout:
        return "hang", first or "a test timed out", took
    return "failed", first or (lines[-1] if lines else f"exit code {r.returncode}"), took


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--check", action="store_true", help="check that every mutant applies, and exit")
    ap.add_argument("--only", default="", help="comma-separated mutant ids")
    ap.add_argument("--select", default=DEFAULT_SELECT, help=f"pytest arguments (default: {DEFAULT_SELECT})")
    ap.add_argument("--test-timeout", type=float, default=120.0, help="per-test timeout [s] (default 120)")
    ap.add_argument("--timeout", type=float, default=900.0, help="per-mutant timeout of the selection [s]")
    ap.add_argument("--ignore", action="append", default=[], metavar="FILE",
                    help="a test file to leave out of the default selection (repeatable), e.g. one that "
                         "fails unmutated for a reason of its own")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copy")
    args = ap.parse_args(argv)

    ids = [m.id for m in MUTANTS]
    if len(set(ids)) != len(ids):
        raise SystemExit("duplicate mutant ids")
    if args.list:
        for m in MUTANTS:
            print(f"{m.id:26s} {m.path:32s} {m.what}")
        return 0
    if args.check:
        stale = [m.id for m in MUTANTS if (ROOT / m.path).read_text().count(m.old) != 1]
        print(f"{len(MUTANTS)} mutants, {len(stale)} stale" + (": " + ", ".join(stale) if stale else ""))
        return 1 if stale else 0
    chosen = MUTANTS
    if args.only:
        wanted = args.only.split(",")
        unknown = sorted(set(wanted) - set(ids))
        if unknown:
            raise SystemExit(f"unknown mutant ids: {', '.join(unknown)}")
        chosen = [m for m in MUTANTS if m.id in wanted]
    if args.select == DEFAULT_SELECT:
        others = sorted(str(f.relative_to(ROOT)) for f in (ROOT / "tests").glob("test_*.py"))
        select = ["-m", "not slow", "-x", *FIRST, *[f for f in others if f not in FIRST + tuple(args.ignore)]]
    else:
        select = shlex.split(args.select)

    scratch = make_scratch(ROOT)
    print(f"scratch copy: {scratch}; selection: pytest {args.select}", flush=True)
    results = []
    try:
        status, first, took = run_tests(scratch, select, args.test_timeout, args.timeout)
        print(f"unmutated: {status} in {took:.0f} s {first}", flush=True)
        if status != "passed":
            raise SystemExit("the unmutated selection must pass first")
        baseline = took
        for m in chosen:
            original = apply(scratch, m)
            if original is None:
                results.append(dict(asdict(m), status="stale", detail="the line is not in the source "
                                    "exactly once", seconds=0.0))
                print(f"{m.id:26s} stale", flush=True)
                continue
            try:
                if m.is_c and not build(scratch):
                    status, first, took = "broken", "the C library does not build", 0.0
                else:
                    status, first, took = run_tests(scratch, select, args.test_timeout, args.timeout)
            finally:
                (scratch / m.path).write_text(original)
                if m.is_c and not build(scratch):
                    raise SystemExit("the unmutated C library no longer builds")
            verdict = {"failed": "killed", "hang": "killed (hang)", "passed": "survived"}.get(status, status)
            results.append(dict(asdict(m), status=verdict, detail=re.sub(r"\s+", " ", first)[:200],
                                seconds=round(took, 1)))
            print(f"{m.id:26s} {verdict:14s} {took:6.0f} s  {first[:100]}", flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)

    counted = [r for r in results if r["status"] not in ("stale", "broken")]
    killed = [r for r in counted if r["status"].startswith("killed")]
    print()
    print(f"| mutant | file | status | seconds | first failure |")
    print(f"|---|---|---|---|---|")
    for r in results:
        print(f"| {r['id']} | {r['path']} | {r['status']} | {r['seconds']} | {r['detail'][:80]} |")
    rate = len(killed) / len(counted) if counted else float("nan")
    print(f"\nkilled {len(killed)} of {len(counted)} ({100 * rate:.0f} %); "
          f"{sum(r['status'] == 'stale' for r in results)} stale, "
          f"{sum(r['status'] == 'broken' for r in results)} broken; "
          f"the unmutated selection took {baseline:.0f} s")
    survivors = [r["id"] for r in counted if r["status"] == "survived"]
    if survivors:
        print("survived: " + ", ".join(survivors))
    if args.json:
        args.json.write_text(json.dumps({"selection": args.select, "ignored": args.ignore,
                                         "baseline_seconds": round(baseline, 1),
                                         "killed": len(killed), "counted": len(counted), "results": results},
                                        indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
