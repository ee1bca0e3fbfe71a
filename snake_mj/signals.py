"""The signals of a control step, declared once, and the other flat layouts the C stack shares.

``SIGNALS`` lists what is known at every control instant t_k: the state in the paper's coordinates and
the controller's internal signals, each with its unit, width and equation. A run's samples are one table
with these columns in this order (``Layout.offsets``); everything else derives from it:

* ``snake_mj.Trajectory`` exposes each signal as an attribute (``traj.cm``, ``traj.theta_d``, ...);
* the C controller writes one row of that table per evaluation (the record); its signal ids come from
  the header ``snake_mj/_cgen.h`` that ``python -m snake_mj.signals`` generates from this module
  (setup.py regenerates it before compiling; a test holds the committed copy to it);
* ``snake_mj.batch`` keeps one such table per snake;
* the recorder sends the signals that have an ``entity`` to that Rerun entity, one series per column
  (``docs/recording.md``), and ``snake_mj.rrd`` reads them back by the same declaration.

Adding a signal is one ``Signal`` here plus the code that produces it (the Python controller's
``ControlInfo`` and the C stack's record).

Widths: "1" one number, "2" a planar vector, "J" one per joint (N - 1), "N" one per link, "JJ" a
(N-1) x (N-1) matrix (row-major). This module is pure Python (no numpy, no MuJoCo) so that setup.py
can run it before anything is installed.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass

__all__ = ["CONTACT_SIGNALS", "GAIT_IN", "GAIT_OUT", "GUIDANCE_IN", "GUIDANCE_OUT", "HEADING_IN", "HEADING_OUT", "LAYOUTS",
           "Layout", "PATH_OPS", "ROBOT", "SIGNALS", "Signal", "header"]

_WIDTH_CODES = {"1": 0, "2": 1, "J": 2, "N": 3, "JJ": 4}


@dataclass(frozen=True)
class Signal:
    """One named entry of a layout.

    Attributes:
        name: attribute and column name (``traj.<name>``).
        width: "1", "2", "J" (N - 1), "N" or "JJ".
        unit: SI unit ("-" if none).
        doc: what it is, in one line.
        eq: the paper's equation that defines it, if any.
        entity: the Rerun entity its series go to (None: not sent as a series).
        series: the label of each series; "{i}" is replaced by the joint or link number (1-based).
    """

    name: str
    width: str
    unit: str
    doc: str
    eq: str = ""
    entity: str | None = None
    series: tuple[str, ...] = ()

    def size(self, n_links: int) -> int:
        j = n_links - 1
        return {"1": 1, "2": 2, "J": j, "N": n_links, "JJ": j * j}[self.width]

    def labels(self, n_links: int) -> list[str]:
        """The series labels for N = ``n_links`` (one per column)."""
        if self.width in ("J", "N"):
            (pattern,) = self.series
            return [pattern.format(i=i) for i in range(1, self.size(n_links) + 1)]
        return list(self.series)


class Layout:
    """An ordered list of ``Signal``s laid out in a flat array of doubles; ``prefix`` names the C enum."""

    def __init__(self, name: str, prefix: str, signals: tuple[Signal, ...], doc: str):
        names = [s.name for s in signals]
        if len(set(names)) != len(names):
            raise ValueError(f"layout {name}: duplicate names")
        for s in signals:
            if s.width not in _WIDTH_CODES:
                raise ValueError(f"layout {name}: {s.name} has width {s.width!r}")
        self.name, self.prefix, self.signals, self.doc = name, prefix, tuple(signals), doc
        self._by_name = {s.name: s for s in signals}

    def __iter__(self):
        return iter(self.signals)

    def __len__(self) -> int:
        return len(self.signals)

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Signal:
        return self._by_name[name]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals)

    def offsets(self, n_links: int) -> dict[str, tuple[int, int]]:
        """name -> (start, stop) of its columns for N = ``n_links``."""
        out, c = {}, 0
        for s in self.signals:
            w = s.size(n_links)
            out[s.name] = (c, c + w)
            c += w
        return out

    def size(self, n_links: int) -> int:
        return sum(s.size(n_links) for s in self.signals)


# ------------------------------------------------------------------------------------------ signals
SIGNALS = Layout("signals", "SIG", (
    Signal("t", "1", "s", "time of the control instant t_k"),
    Signal("cm", "2", "m", "centre of mass p = (p_x, p_y)", "eq. (5)", "signals/cm", ("p_x", "p_y")),
    Signal("heading", "1", "rad", "heading theta_bar, the mean link angle", "eq. (2)", "signals/heading",
           ("θ̄",)),
    Signal("joint_angles", "J", "rad", "joint angles q_i = theta_i - theta_{i+1}", "eq. (1)",
           "signals/joints/q", ("q_{i}",)),
    Signal("link_angles", "N", "rad", "absolute link angles theta_i", "eqs. (1), (7)"),
    Signal("cm_velocity", "2", "m/s", "CM velocity p'", "eq. (5)"),
    Signal("heading_rate", "1", "rad/s", "theta_bar'", "eq. (2)"),
    Signal("joint_rates", "J", "rad/s", "joint rates q_i'", "eq. (1)"),
    Signal("torques", "J", "N m", "joint torques tau, applied on [t_k, t_k+1)", "eq. (21)",
           "signals/torque", ("τ_{i}",)),
    Signal("q_ref", "J", "rad", "joint reference q_ref,i = S_i + phi0", "eq. (28)", "signals/joints/q_ref",
           ("q_ref_{i}",)),
    Signal("phi0", "1", "rad", "joint offset phi0", "eq. (28)", "signals/phi0", ("φ0",)),
    Signal("theta_d", "1", "rad", "desired heading theta_d", "eq. (57)", "signals/heading", ("θ_d",)),
    Signal("heading_error", "1", "rad", "heading error wrap(theta_d - theta_bar)", "",
           "signals/heading_error", ("θ̃",)),
    Signal("cross_track", "1", "m", "signed distance from the CM to the path, > 0 to the left", "",
           "signals/cross_track", ("e",)),
    Signal("gamma", "1", "-", "path variable of the guidance's target point", "eq. (56)"),
    Signal("gamma_closest", "1", "-", "path variable of the CM's closest path point"),
    Signal("sum_beta", "1", "-", "sum of the beta_i of the heading dynamics", "eq. (22b)", "signals/sum_beta",
           ("Σβ",)),
    Signal("phi0_demanded", "1", "rad", "the heading law's offset before saturation or clipping"),
    Signal("applied_torques", "J", "N m", "the joint torques the actuators apply on [t_k, t_k+1): the "
           "demanded ones clamped to the torque limit (equal to them without one)"),
    # contacts with obstacles (snake_mj.contacts): those of the last completed physics step, i.e. at the
    # end of [t_k - T, t_k) (its last integrator stage); zero without obstacles and at t = 0
    Signal("contact_count", "1", "-", "active contacts between the links and the obstacles",
           "", "signals/contacts/count", ("contacts",)),
    Signal("contact_normal", "N", "N", "per link: the sum of its contacts' normal forces (>= 0)", "",
           "signals/contacts/normal", ("f_n,{i}",)),
    Signal("contact_tangential", "N", "N", "per link: the sum of the magnitudes of its contacts' friction "
           "(tangential) forces"),
    Signal("contact_force_x", "N", "N", "per link: x of the total contact force on it, world axes"),
    Signal("contact_force_y", "N", "N", "per link: y of the total contact force on it, world axes"),
    Signal("contact_point_x", "N", "m", "per link: x of its strongest contact's point (0: none)"),
    Signal("contact_point_y", "N", "m", "per link: y of its strongest contact's point (0: none)"),
    Signal("contact_obstacle", "N", "-", "per link: id of the obstacle of its strongest contact "
           "(snake_mj.obstacles numbering, 1-based; 0: no contact)"),
), "the record of one control instant: one row of a run's sample table")

#: the contact signals, at the end of the record, in this order (snake_mj.contacts fills them)
CONTACT_SIGNALS = ("contact_count", "contact_normal", "contact_tangential", "contact_force_x",
                   "contact_force_y", "contact_point_x", "contact_point_y", "contact_obstacle")

#: the signals that describe the state (the rest come from the controller)
STATE_SIGNALS = ("t", "cm", "heading", "joint_angles", "link_angles", "cm_velocity", "heading_rate",
                 "joint_rates")

# ------------------------------------------------------- what the C stack hands a part in Python
HEADING_IN = Layout("heading_in", "HIN", (
    Signal("t", "1", "s", ""), Signal("control_period", "1", "s", ""),
    Signal("theta_d", "1", "rad", ""), Signal("theta_d_dot", "1", "rad/s", ""),
    Signal("theta_d_ddot", "1", "rad/s^2", ""), Signal("heading", "1", "rad", ""),
    Signal("heading_rate", "1", "rad/s", ""), Signal("heading_error", "1", "rad", ""),
    Signal("cross_track", "1", "m", ""), Signal("gamma_closest", "1", "-", ""),
    Signal("cm", "2", "m", ""), Signal("cm_velocity", "2", "m/s", ""),
    Signal("f_n", "1", "rad/s^2", "", "eq. (22b)"),
    Signal("q", "J", "rad", ""), Signal("q_dot", "J", "rad/s", ""),
    Signal("S", "J", "rad", ""), Signal("S_dot", "J", "rad/s", ""), Signal("S_ddot", "J", "rad/s^2", ""),
    Signal("beta", "J", "-", "", "eq. (22b)"),
    Signal("schur", "JJ", "kg m^2", "", "eq. (21)"), Signal("offset", "J", "N m", "", "eq. (21)"),
), "the inputs of a heading law (controllers.heading.HeadingContext)")

HEADING_OUT = Layout("heading_out", "HOUT", (
    Signal("phi0", "1", "rad", ""), Signal("phi0_dot", "1", "rad/s", ""),
    Signal("phi0_ddot", "1", "rad/s^2", ""), Signal("phi0_demanded", "1", "rad", ""),
), "what a heading law returns (controllers.heading.Offset)")

GUIDANCE_IN = Layout("guidance_in", "GIN", (
    Signal("t", "1", "s", ""), Signal("control_period", "1", "s", ""),
    Signal("cm", "2", "m", ""), Signal("cm_velocity", "2", "m/s", ""),
    Signal("heading", "1", "rad", ""), Signal("heading_rate", "1", "rad/s", ""),
    Signal("gamma_closest", "1", "-", ""), Signal("cross_track", "1", "m", ""),
), "the inputs of a guidance law (controllers.guidance.GuidanceContext)")

GUIDANCE_OUT = Layout("guidance_out", "GOUT", (
    Signal("theta_d", "1", "rad", ""), Signal("gamma", "1", "-", ""),
    Signal("theta_d_dot", "1", "rad/s", ""), Signal("theta_d_ddot", "1", "rad/s^2", ""),
), "what a guidance law returns (controllers.guidance.GuidanceOut)")

GAIT_IN = Layout("gait_in", "AIN", (Signal("t", "1", "s", ""),), "the input of a gait")
GAIT_OUT = Layout("gait_out", "AOUT", (
    Signal("S", "J", "rad", ""), Signal("S_dot", "J", "rad/s", ""), Signal("S_ddot", "J", "rad/s^2", ""),
), "what a gait returns: S, S', S''")

ROBOT = Layout("robot", "ROB", (
    Signal("n_links", "1", "-", ""), Signal("link_mass", "1", "kg", ""),
    Signal("link_half_length", "1", "m", ""), Signal("link_inertia", "1", "kg m^2", ""),
    Signal("c_t", "1", "N s/m", ""), Signal("c_n", "1", "N s/m", ""), Signal("mu_t", "1", "-", ""),
    Signal("mu_n", "1", "-", ""), Signal("gravity", "1", "m/s^2", ""),
    Signal("coulomb_smoothing", "1", "m/s", ""), Signal("incline", "1", "rad", ""),
    Signal("incline_direction", "1", "rad", ""),
), "the controller's model of the robot (snake_mj.params.SnakeParams)")

#: operations of a path implemented in Python, called from the C stack: in[0..3] -> out[0..1]
PATH_OPS = ("project",     # (x, y, has_hint, hint) -> gamma*
            "point",       # (gamma) -> (x, y)
            "lookahead",   # (gamma, distance) -> gamma'
            "tangent",     # (gamma) -> (dx/dgamma, dy/dgamma)
            "curvature",   # (gamma) -> kappa
            "arc_length")  # (gamma_start, gamma_end) -> s

LAYOUTS = (SIGNALS, HEADING_IN, HEADING_OUT, GUIDANCE_IN, GUIDANCE_OUT, GAIT_IN, GAIT_OUT, ROBOT)


def header() -> str:
    """The C header ``snake_mj/_cgen.h``: one enum of ids and one table of width codes per layout."""
    lines = ["// Generated by `python -m snake_mj.signals` from snake_mj/signals.py: do not edit.",
             "// Each layout: an enum of entry ids and the width code of each entry (W1 one number, W2 a",
             "// planar vector, WJ one per joint, WN one per link, WJJ a joint x joint matrix); the",
             "// offsets for N links are the running sums (snake_layout_offsets in _ccontrol.c);",
             "// <PREFIX>_<NAME>_AT is the offset of each entry up to the first one of variable width.",
             "#ifndef SNAKE_MJ_CGEN_H_", "#define SNAKE_MJ_CGEN_H_", "",
             "enum { W1 = 0, W2 = 1, WJ = 2, WN = 3, WJJ = 4 };", ""]
    for layout in LAYOUTS:
        lines.append(f"// {layout.name}: {layout.doc}")
        ids = ", ".join(f"{layout.prefix}_{s.name.upper()}" for s in layout)
        lines.append(f"enum {{ {ids}, {layout.prefix}_COUNT }};")
        codes = ", ".join(f"W{s.width}" for s in layout)
        lines.append(f"static const int {layout.prefix}_WIDTHS[{layout.prefix}_COUNT] = {{{codes}}};")
        at = 0
        for s in layout:  # the entries whose offset does not depend on N
            lines.append(f"#define {layout.prefix}_{s.name.upper()}_AT {at}")
            if s.width not in ("1", "2"):
                break
            at += int(s.width)
        lines.append("")
    ops = ", ".join(f"PATH_OP_{op.upper()}" for op in PATH_OPS)
    lines += [f"enum {{ {ops}, PATH_OP_COUNT }};", ""]
    digest = hashlib.sha256("\n".join(lines).encode()).hexdigest()[:16]
    lines += [f'#define SNAKE_LAYOUTS_HASH "{digest}"', "", "#endif  // SNAKE_MJ_CGEN_H_", ""]
    return "\n".join(lines)


def layouts_hash() -> str:
    """The hash the generated header carries (the native library reports the one it was built with)."""
    for line in header().splitlines():
        if line.startswith("#define SNAKE_LAYOUTS_HASH"):
            return line.split('"')[1]
    raise AssertionError("unreachable")


if __name__ == "__main__":  # python -m snake_mj.signals [OUT]: write the header
    text = header()
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w", encoding="utf-8") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
