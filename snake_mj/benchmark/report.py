"""The benchmark's report (Markdown), rendered from the contents of ``benchmark.json`` and nothing else.

``render(data, figures)`` is a pure function of the data: every number in the report comes from the
cells, the targets, the diagnostics and the averaged-model constants that the benchmark computed
(``tests/test_benchmark.py`` re-renders the committed report from the committed JSON).
``python -m snake_mj.benchmark.rerender DIR DOC`` (``rerender``) recomputes the cells and targets from
``DIR/records.parquet`` and renders the report again, without repeating the runs. The laws' equations
and their sources are stated here in words, once, with the modules that implement them.
"""

from __future__ import annotations

import math

import numpy as np

from snake_mj import command

__all__ = ["COLUMNS", "render"]

#: the table columns: (metric key, statistic, header, unit scale, unit); "q" statistics print the median
#: with the quartiles
COLUMNS = (
    ("time_to_5cm", "q", "t(\\|e\\| < 5 cm)", 1.0, "s"),
    ("last_quarter_mean_abs_cross_track", "q", "mean \\|e\\|", 1000.0, "mm"),
    ("last_quarter_max_abs_cross_track", "median", "max \\|e\\|", 1000.0, "mm"),
    ("last_quarter_mean_abs_path_heading_error", "median", "\\|θ̄ − χ_p\\|", 1.0, "rad"),
    ("steady_speed", "median", "speed", 1.0, "m/s"),
    ("phi0_saturated_fraction", "max", "φ0 sat. (max)", 100.0, "%"),
    ("phi0_variation_rate", "median", "TV(φ0)/s", 1.0, "rad/s"),
    ("steady_max_abs_torque", "median", "τ peak, steady", 1.0, "N m"),
    ("transient_max_abs_torque", "median", "τ peak, transient", 1.0, "N m"),
    ("cost_of_transport", "median", "CoT", 1.0, "-"),
    ("torque_saturated_fraction", "median", "τ clamped", 100.0, "%"),
)

EQUATIONS = """\
**`lookahead-pd`** (the default): γ = γ* + Δ of arc length (Δ = 0.5 m) and θ_d = atan2(p_d(γ) − p) (the
paper's (57)–(58); the paper gives no law for γ); φ0 = −sat(k_p θ̃), k_p = 0.6, |φ0| ≤ π/4
(`controllers/guidance.py`, `controllers/heading.py`).

**`ilos-pd`**: integral LOS on the path's tangent at the closest point γ*,
θ_d = χ_p(γ*) − atan((e + σ e_int)/Δ), e_int[k+1] = e_int[k] + h Δ e/(Δ² + (e + σ e_int[k])²), from
Børhaug, Pavlov and Pettersen (CDC 2008) as written in cybergalactic/MSS `GNC/ILOSpsi.m` (read there; the
CDC paper's own text was not read), used for snake robots by Kelasidi et al. (IEEE T-RO 2017, abstract
read only); the same PD heading law (`controllers/los.py`).

**`los-pd-ff`** (a baseline): the path-tangential LOS of `cascaded-ff` below, with its low-passed θ̇_d, and the
PD law plus the offset that turns the averaged model at θ̇_d, φ0 = −sat(k_p θ̃ + c_ff θ̇_d), c_ff = 1/(|g| v̄) =
λ1/(λ2 v̄) (`controllers/pdff.py`; the cascaded law's gain on θ̇_ref).

**`alos-pd`**: adaptive LOS, θ_d = χ_p(γ*) − β̂ − atan(e/Δ), β̂[k+1] = β̂[k] + h γ Δ e/√(Δ² + e²), of Fossen
(IEEE TCST 2023) as written in cybergalactic/MSS `GNC/ALOSpsi.m`, with γ = 0.32 1/(m s) (σ/Δ² of `ilos`: the
same linearised loop), and the PD heading law.

**`course-ilos-pd`**: Lekkas and Fossen's integral LOS (IEEE TCST 22(6), 2014, as MSS `GNC/ILOSchi.m`; the
paper's text was not read), χ_d = χ_p(γ*) − atan((e + κ y_int)/Δ), y_int[k+1] = y_int[k] + h U e/√(Δ² + (e +
κ y_int)²) with U = |p'|, κ = 0.22 (the same linearised loop as `ilos` at U = 0.09 m/s); the course command
is given to the PD heading law as θ_d (the snake has no course loop).

**`cascaded`**: Liljebäck, Haugstuen and Pettersen (IEEE TCST 20(1), 2012; only the abstract could be
read). The law is taken from the third-party MATLAB implementation albertomors/snekloc `MATLAB/co_model.m`
(`casc_heading`, `ref_filter`, `dyn635`, `dyn815`; it cites the book's eqs. 6.35, 7.25, 8.15): the
averaged heading model θ̈ = −λ1 θ̇ − λ2 v_t φ̄ (this project's sign), LOS θ_ref = χ_p − atan(e/Δ) through the
third-order reference filter x''' = ω_f³(θ_d − x) − (2ζ_f + 1)ω_f² x' − (2ζ_f + 1)ω_f x'' (ω_f = 2π/4 s,
ζ_f = 1, as co_model.m; discretized exactly here), and
φ0 = −(θ̈_ref + λ1 θ̇_ref − k_θ (θ̄ − θ_ref))/(λ2 v_t), 0 for v_t ≤ v_min, |φ0| ≤ π/4. λ1, λ2 are computed from
the robot and the gait (`controllers/averaged.py`; the source calls them empirical), v_t is the CM
velocity along the heading low-passed over one gait period, and the source's gait-mean feed-forward is
off by default (see the diagnostics) (`controllers/cascaded.py`).

**`cascaded-theorem`**: the same law at Δ = 2.24 m, twice the body length 2 N l, above the averaged model's
|X/Y| (below); Δ > |X/Y| is the form the source's condition on Δ takes in terms of X and Y as this project
reads co_model.m (the paper's own statement could not be read). Its verdict is the one that tests the
theorem; `cascaded` at Δ = 0.25 m is outside that hypothesis.

**`cascaded-ff`**: the same heading law, with the path-tangential LOS θ_d = χ_p(γ*) − atan(e/Δ) of Breivik
and Fossen (IFAC CAMS 2004, CDC 2005; their chapter's curved-path equations could not be read; the
closest-point form is that of MSS `GNC/LOSchi.m`) and the path's turn fed forward, θ̇_d = r_f, the
first-order low-pass T_r ṙ_f + r_f = r of r = κ(γ*) s', s' = (p'·t)/(1 − κ e) (the Serret–Frenet rate of the
closest point; this project's formula), T_r = 1 s, discretized as r_f[k] = a r_f[k−1] + (1 − a) r[k],
a = exp(−h/T_r); the cascaded law uses it as θ̇_ref instead of its filter. The source's law only ever feeds
a filtered reference rate; r from the instantaneous CM velocity oscillates with the gait.

**`cascaded-ilos`**: the cascaded heading law with Børhaug et al.'s integral LOS (above) on the path's
tangent at the closest point, with the same low-passed feed-forward. This use of the integral law on
curved paths is this project's; Lekkas and Fossen's curved-path ILOS (IEEE TCST 22(6), 2014; MSS
`GNC/ILOSchi.m`) is a different, course-based law (`course-ilos-pd` above). **`cascaded-ilos-raw`**: the
same with T_r = 0 (the feed-forward unfiltered), to show what the filter changes.
"""


def _num(x, scale: float = 1.0) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    v = x * scale
    if v == 0:
        return "0"
    if abs(v) >= 1000:
        return f"{v:.0f}"
    return f"{v:.3g}"


def _cell(text: str) -> str:
    """Text for a Markdown table cell (its pipes escaped)."""
    return text.replace("|", "\\|")


def _part(part: dict) -> str:
    """name(k=v, ...) with numbers to 4 significant digits."""
    def v(x):
        return f"{x:.4g}" if isinstance(x, float) else str(x).lower() if isinstance(x, bool) else str(x)
    return f"{part['name']}(" + ", ".join(f"{k}={v(x)}" for k, x in part["values"].items()) + ")"


def _verdict(met, quick: bool = False) -> str:
    if quick:
        return "not judged (quick version)"
    return {True: "**met**", False: "**not met**", None: "not run"}[met]


def _stat_text(stats: dict, kind: str, scale: float) -> str:
    if kind == "q":
        med = _num(stats["median"], scale)
        if stats["median"] is None:
            return med
        return f"{med} [{_num(stats['q25'], scale)}–{_num(stats['q75'], scale)}]"
    return _num(stats[kind], scale)


def _get(data: dict, law: str, path: str, case: str = "nominal"):
    return next((c for c in data["cells"] if c["law"] == law and c["path"] == path and c["case"] == case), None)


def _med(cell, key: str, scale: float = 1.0) -> str:
    return "—" if cell is None else _num(cell["stats"][key]["median"], scale)


def _table(cells: list[dict], cases: dict, quick: bool) -> list[str]:
    head = ["case", "law", "success [%]"] + [f"{h} [{u}]" for _, _, h, _, u in COLUMNS]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lq = "last_quarter_mean_abs_cross_track"
    for case in cases:
        group = [c for c in cells if c["case"] == case]
        ok = [c["stats"][lq]["median"] for c in group if c["saturation_ok"] and c["stats"][lq]["median"] is not None]
        best = min(ok) if ok and not quick else None
        for c in group:
            marks = ("" if c["saturation_ok"] else " ‡") + (" †" if c["reached"] < 1.0 else "")
            cells_ = [case, f"`{c['law']}`{marks}", _num(100 * c["success_rate"])]
            for key, kind, _, scale, _ in COLUMNS:
                text = _stat_text(c["stats"][key], kind, scale)
                if key == lq and best is not None and c["saturation_ok"] and \
                        _num(c["stats"][lq]["median"], scale) == _num(best, scale):
                    text = f"**{text}**"
                cells_.append(text)
            out.append("| " + " | ".join(cells_) + " |")
    return out


def _discussion(data: dict) -> list[str]:
    """Per law, what the measurements say (each statement computed from the cells)."""
    am = data["averaged_model"]
    lines = []
    t = data["targets"]["cascaded"]
    lines.append(f"* **Cascaded (TCST 2012): K-exponential stability to straight paths for a positive forward "
                 f"velocity.** Tested inside the hypothesis Δ > |X/Y| = {abs(am['X'] / am['Y']):.3g} m by "
                 f"`cascaded-theorem` (Δ = 2.24 m): {t['measured']}. Verdict: {_verdict(t['met'], data['quick'])}. "
                 "The published gait-mean feed-forward is not usable on this robot: "
                 + _gait_mean(data["diagnostics"]["cascaded_gait_mean"], data["diagnostics"].get("cascaded_plain"),
                              data["diagnostics"]["gait_mean_model"])
                 + " The curved paths are outside the claim (straight paths only): "
                 + ", ".join(f"{p} {_med(_get(data, 'cascaded-theorem', p), 'last_quarter_mean_abs_cross_track', 1000)}"
                             " mm" for p in ("circle", "sine", "waypoints") if _get(data, "cascaded-theorem", p))
                 + " (median last-quarter mean |e|, nominal, Δ = 2.24 m).")
    laws = data["laws"]
    k = laws["cascaded"]["parts"]["heading"]["values"]["k_theta"] if "cascaded" in laws else None
    lam1 = am["lambda_1"]
    disc = lam1 * lam1 - 4 * k if k is not None else -1.0
    if disc > 0:
        slow = (-lam1 + math.sqrt(disc)) / 2
        for name in (n for n in ("cascaded", "cascaded-theorem") if n in laws):
            d = data["laws"][name]["parts"]["guidance"]["values"]["distance"]
            lines.append(f"* **Heading loop against guidance loop (`{name}`).** The averaged model's heading error "
                         f"roots s² + {lam1:.4g} s + {k:g} = 0: the slow one {slow:.3g} 1/s; the LOS loop's rate "
                         f"v̄/Δ = {am['speed'] / d:.3g} 1/s at Δ = {d:g} m: the heading is "
                         f"{abs(slow) / (am['speed'] / d):.3g} times faster.")
    inc = data["targets"]["incline"]
    lines.append(f"* **ILOS (Børhaug et al. 2008): no steady cross-track error under a constant side force.** On "
                 f"the straight path with the 5° incline across it: {inc['measured']}; "
                 f"{_verdict(inc['met'], data['quick'])}. On flat ground the same law keeps "
                 f"{_med(_get(data, 'ilos-pd', 'straight'), 'last_quarter_mean_abs_cross_track', 1000)} mm (median).")
    for path in ("circle", "sine"):
        raw, filt = _get(data, "cascaded-ilos-raw", path), _get(data, "cascaded-ilos", path)
        if raw and filt:
            def one(c):
                st = c["stats"]
                return (f"{_num(st['last_quarter_mean_abs_cross_track']['median'], 1000)} mm, φ0 saturated up to "
                        f"{_num(st['phi0_saturated_fraction']['max'], 100)} % of the steady state, steady torque peak "
                        f"{_num(st['steady_max_abs_torque']['median'])} N m, CoT {_num(st['cost_of_transport']['median'])}")
            lines.append(f"* **The feed-forward filtered or not, on the {path}** (`cascaded-ilos`, medians): unfiltered "
                         f"{one(raw)}; low-passed (T_r = 1 s) {one(filt)}.")
    for path in ("circle", "sine"):
        parts = []
        for law in ("cascaded", "cascaded-ff", "cascaded-ilos"):
            c = _get(data, law, path)
            if c is None:
                continue
            st = c["stats"]
            parts.append(f"`{law}` {_num(st['last_quarter_mean_abs_cross_track']['median'], 1000)} mm, heading lag "
                         f"θ̄ − θ_d {_num(st['last_quarter_mean_heading_lag']['median'])} rad, CM sideslip "
                         f"{_num(st['last_quarter_mean_sideslip']['median'])} rad, |θ̄ − χ_p| "
                         f"{_num(st['last_quarter_mean_abs_path_heading_error']['median'])} rad")
        if parts:
            lines.append(f"* **Where the residual on the {path} comes from** (medians over the starts of the last "
                         "quarter's mean heading lag, the sideslip of the CM's mean velocity against the heading, and "
                         "the mean |θ̄ − χ_p|; the course's angle from the path is (θ̄ − χ_p) + sideslip): "
                         + "; ".join(parts) + ".")
    lines.append("* **What the accuracy costs** (medians over the seeds, nominal, averaged over the paths): "
                 + _costs(data) + ".")
    lines.append("* **Per law, over all paths and cases**: " + _per_law(data) + ".")
    return lines


def _per_law(data: dict) -> str:
    """Each law's share of successful runs over all its cells, the cells where it qualifies, and the range
    of its median mean |e| over the nominal paths."""
    lq = "last_quarter_mean_abs_cross_track"
    out = []
    for law in data["laws"]:
        cs = [c for c in data["cells"] if c["law"] == law]
        if not cs:
            continue
        runs = sum(c["runs"] for c in cs)
        ok = sum(c["success_rate"] * c["runs"] for c in cs)
        nom = [c["stats"][lq]["median"] for c in cs if c["case"] == "nominal" and c["stats"][lq]["median"] is not None]
        text = (f"`{law}` succeeds in {100 * ok / runs:.0f} % of its {runs} runs, qualifies (φ0 saturated < 1 %) in "
                f"{sum(c['saturation_ok'] for c in cs)} of {len(cs)} cells")
        if nom:
            text += f", median mean |e| {_num(min(nom), 1000)}–{_num(max(nom), 1000)} mm on the nominal paths"
        out.append(text)
    return "; ".join(out)


def _costs(data: dict) -> str:
    out = []
    for law in data["laws"]:
        nom = [c for c in data["cells"] if c["law"] == law and c["case"] == "nominal"]
        lim = [c for c in data["cells"] if c["law"] == law and c["case"] == "torque"]

        def mean(cs, key, stat="median"):
            v = [c["stats"][key][stat] for c in cs if c["stats"][key][stat] is not None]
            return float(np.mean(v)) if v else None
        if not nom:
            continue
        text = (f"`{law}` CoT {_num(mean(nom, 'cost_of_transport'))}, steady torque peak "
                f"{_num(mean(nom, 'steady_max_abs_torque'))} N m, transient {_num(mean(nom, 'transient_max_abs_torque'))} N m")
        if lim:
            text += (f" (0.4 N m limit: steady speed {_num(mean(lim, 'steady_speed'))} m/s, clamped "
                     f"{_num(mean(lim, 'torque_saturated_fraction'), 100)} % of samples)")
        out.append(text)
    return "; ".join(out)


def _gait_mean(diag: dict, plain: dict | None, model: dict) -> str:
    speed = diag.get("mean_speed")
    n4, n10 = model["4"], model["10"]
    base = "" if not plain else f"; without it {_num(plain.get('mean_speed'))} m/s"
    return (f"with it the snake moves at {_num(speed)} m/s on the straight path from the paper's start (status "
            f"{diag['status']}{base}). For N = 4 the mean of the joints' serpenoid angles has "
            f"{n4['mean_amplitude']:.2f} of the gait's amplitude (δ = 40°), so removing it removes most of "
            f"the body wave; for the source's N = 10 it is {n10['mean_amplitude']:.2f} and the feed-forward "
            f"changes little: the averaged model gives {_num(n4['speed'])} → {_num(n4['speed_mean_free'])} m/s "
            f"for N = 4 and {_num(n10['speed'])} → {_num(n10['speed_mean_free'])} m/s for N = 10.")


def render(data: dict, figures: str = "benchmark") -> str:
    """The report (Markdown) of ``data`` (the contents of ``benchmark.json``); ``figures``: the directory of
    the PNGs relative to the report."""
    lines: list[str] = []
    a = lines.append
    cells = data["cells"]
    am = data["averaged_model"]
    quick = data["quick"]
    a("# The field's path-following laws on one benchmark")
    a("")
    a("<!-- Generated by `python -m snake_mj.benchmark --out docs/benchmark --doc docs/benchmark.md` from "
      "docs/benchmark/benchmark.json. Do not edit by hand: tests/test_benchmark.py re-renders it. -->")
    a("")
    if quick:
        a("**The quick version**: a few seconds per run to check the machinery. Its numbers mean nothing about "
          "the laws and no target is judged.")
        a("")
    elif data.get("reduced"):
        a(f"**A reduced run** ({data['seeds']} seeds, {data['duration']:g} s per run, against 20 seeds and 200 s "
          "of the full benchmark): the verdicts below are of this reduced run only.")
        a("")
    n_laws, n_paths, n_cases = (len({c[k] for c in cells}) for k in ("law", "path", "case"))
    a(f"{data['law_runs']} runs: {n_laws} laws × {n_paths} paths × {n_cases} cases × {data['seeds']} seeded starts, "
      f"each {data['duration']:g} s of simulated time, plus {data['runs'] - data['law_runs']} diagnostic runs, on "
      f"{data['workers']} workers (engine `{data['engine']}`) in {data['wall_time'] / 60:.1f} min of wall time. "
      "Every number below is in `benchmark.json` beside the figures (per law, path and case: the success rate "
      "and the median, quartiles and maximum of each metric over the starts), computed from the runs' records "
      "(`records.parquet`, one row per run, the metrics of `snake_mj.metrics.run_metrics`; one `.rrd` "
      "recording per run in `runs/`, not committed).")
    a("")
    a("All runs: the paper's robot (N = 4, m = 0.1 kg, l = 0.14 m, J = 0.0016 kg m², c_t = 1, c_n = 20 N s/m), "
      "serpenoid gait α = π/6, ω = 2π/5 rad/s, δ = 2π/9, joint law (29) with PFL (21) at k_p = 500, k_d = 200, "
      "RK4 at 1 ms, control at 1 kHz. Starts (`snake_mj.benchmark.suite.start`): for seed k, the offset "
      "d ~ U[0.5, 1.5] m to the left or right of p_d(0) (equally likely) along the path's normal, the heading "
      "error ~ U[−π/4, π/4] against the path's direction there, and the gait's phase ~ U[0, 2π); the snake "
      "starts straight and at rest. Every path, law and case sees the same starts, so every cell starts from "
      f"the same initial cross-track errors |e(0)| (median {_med_init(cells)} m). A run **succeeds** when |e| < 5 cm "
      f"holds from some t ≤ {data['success_time']:g} s on to its end" + _reach_text(data) + ". The controller's "
      "model is the nominal robot on flat ground except in `coulomb`, where both change:")
    a("")
    for name, title in data["cases"].items():
        a(f"* `{name}`: {title}")
    a("")
    a("Not in this benchmark: seeded sensor noise on the CM and heading the controller sees (the loop has no "
      "sensor model to draw it in); held-out tuning of each law's gains (the gains below were chosen on these "
      "paths, see Gains); a retuned PD; and the virtual holonomic "
      "constraint law of Rezapour "
      "et al. (Robotics and Biomimetics 1:3, 2014; only its abstract and introduction could be read here).")
    a("")
    a("Metrics (`snake_mj.metrics`), the steady state being the last quarter of each run (the last "
      f"{data['duration'] / 4:g} s) and the transient what comes before: t(|e| < 5 cm) is the first time after "
      "which |e| < 5 cm holds to the end; mean and max |e| are over the steady state; |θ̄ − χ_p| is the heading "
      "against the path's tangent angle at the closest point (one reference for every law); speed is the "
      "progress along the path over the steady state; φ0 sat. is the share of the steady state where the "
      "heading law's demanded φ0 exceeded its limit (the largest over the starts); TV(φ0)/s is φ0's total "
      "variation over the steady state per second; the torque peaks are of the applied torques over all "
      "joints; CoT is the actuators' absolute work over the steady state divided by M g and the distance "
      "progressed; τ clamped is the share of samples where a demanded torque exceeded the limit. Samples at "
      "100 Hz. Tables: the median over the starts, with the quartiles in brackets where given.")
    a("")
    a("## Targets")
    a("")
    a(f"A law qualifies for a target only where φ0 was saturated less than {100 * data['saturation_limit']:g} % of "
      "the steady-state time in every one of its runs.")
    a("")
    a("| target | measured | verdict |")
    a("|---|---|---|")
    for t in data["targets"].values():
        a(f"| {_cell(t['criterion'])} | {_cell(t['measured'])} | {_verdict(t['met'], quick)} |")
    a("")
    a("## The laws")
    a("")
    a("| law | heading part | guidance part | sources |")
    a("|---|---|---|---|")
    for name, law in data["laws"].items():
        a(f"| `{name}` | `{_part(law['parts']['heading'])}` | `{_part(law['parts']['guidance'])}` | "
          f"{_cell(law['sources'])} |")
    a("")
    a(EQUATIONS)
    a(f"Averaged-model constants of the paper's robot and gait (`controllers.averaged`): λ1 = "
      f"{am['lambda_1']:.4g} 1/s, λ2 = {am['lambda_2']:.4g} 1/(m rad), mean speed v̄ = {am['speed']:.4g} m/s, turn "
      f"gain −λ2/λ1 = {am['turn_gain']:.4g} 1/(m rad), c_p = {am['c_p']:.4g} N s/m², and co_model.m's X = "
      f"{am['X']:.4g} m/s, Y = {am['Y']:.4g} 1/s (|X/Y| = {abs(am['X'] / am['Y']):.3g} m).")
    a("")
    a("## Results per path")
    a("")
    a("Per case: success rate, then the medians over the starts. Bold: the smallest median mean |e| among the "
      "laws that qualify (‡: φ0 saturated 1 % of the steady state or more in some run; such a law is never bold); "
      "†: some runs did not pass the end of the path's first turn, and those runs do not succeed.")
    a("")
    for path, desc in data["paths"].items():
        rows = [c for c in cells if c["path"] == path]
        if not rows:
            continue
        a(f"### {path}")
        a("")
        a(f"{desc}.")
        a("")
        lines.extend(_table(rows, data["cases"], quick))
        a("")
        a(f"![{path}: CM trails from the first start, and |e|(t) over the starts (median, quartile band), "
          f"nominal]({figures}/{path}.png)")
        a("")
        if path == "straight" and any(c["case"] == "incline" for c in rows):
            a(f"![straight, incline: CM trails and |e|(t) over the starts]({figures}/straight-incline.png)")
            a("")
    if not quick:
        a("## What the measurements say")
        a("")
        lines.extend(_discussion(data))
        a("")
    a("## Diagnostics")
    a("")
    a("The averaged model against the plant: the gait with a constant offset φ0 (no guidance) on flat ground; "
      "measured mean turn rate and speed over t ≥ 20 s (whole gait periods) against "
      "turn_gain · v̄ · φ0 and v̄:")
    a("")
    a("| φ0 [rad] | turn rate [rad/s] | predicted | speed [m/s] | predicted |")
    a("|---|---|---|---|---|")
    for d in data["diagnostics"]["offsets"]:
        a(f"| {d['phi0']:g} | {_num(d['turn_rate'])} | {_num(d['predicted_turn_rate'])} | {_num(d['speed'])} | "
          f"{_num(d['predicted_speed'])} |")
    a("")
    sens = data["diagnostics"]["sensitivity"]
    if sens:
        lq = "last_quarter_mean_abs_cross_track"
        a("## Gains")
        a("")
        a("The sources give no gains for this robot. The defaults of `los` and `ilos` (Δ = 0.25 m, σ = 0.02 m/s) "
          "and of `cascaded` (k_θ = 60 1/s²) were chosen from 200 s runs of the laws on the sine, circle, "
          "slope, waypoint and inclined straight paths from the paper's start, as the combination, among those "
          "tried, with the smallest worst last-quarter mean |e| over those paths; T_r = 1 s of the feed-forward's "
          "low-pass was chosen from runs of `cascaded-ilos` from the paper's start as the smallest of 0.5, 1, "
          "2.5 and 5 s with φ0 never saturated in the last quarter on the sine (on the circle none saturated; "
          "`controllers/los.py` gives the numbers). That is in-sample tuning: these numbers are not a held-out "
          "evaluation. This grid (`cascaded-ilos` on the sine from the paper's start, nominal, one run each) "
          "shows the sensitivity:")
        a("")
        a("| Δ [m] | k_θ [1/s²] | status | t(\\|e\\| < 5 cm) [s] | max \\|e\\| [mm] | mean \\|e\\| [mm] | φ0 sat. [%] |")
        a("|---|---|---|---|---|---|---|")
        for r in sorted(sens, key=lambda r: (r["distance"], r["k_theta"])):
            a(f"| {r['distance']:g} | {r['k_theta']:g} | {r['status']} | {_num(r['time_to_5cm'])} | "
              f"{_num(r['last_quarter_max_abs_cross_track'], 1000)} | {_num(r[lq], 1000)} | "
              f"{_num(r.get('phi0_saturated_fraction'), 100)} |")
        a("")
    return "\n".join(lines) + "\n"


def _med_init(cells: list[dict]) -> str:
    v = [c["initial_cross_track"]["median"] for c in cells if c["initial_cross_track"]["median"] is not None]
    return _num(float(np.median(v))) if v else "—"


def _reach_text(data: dict) -> str:
    if not data.get("reach"):
        return ""
    return " and, on " + ", ".join(f"the {p}, has progressed {d:.3g} m along it (the end of its first turn)"
                                   for p, d in data["reach"].items() if d is not None)


def rerender(out, doc) -> dict:
    """Recompute the cells and the targets of the benchmark in ``out`` from its records
    (``out/records.parquet``), store them in ``out/benchmark.json`` and render the report into ``doc``
    (figures linked relative to it); returns the data. The runs are not repeated."""
    import json
    import os
    from pathlib import Path

    import pyarrow.parquet as pq

    from snake_mj.benchmark import cells as cells_mod, targets

    out, doc = Path(out), Path(doc)
    data = json.loads((out / "benchmark.json").read_text())
    records = pq.read_table(out / "records.parquet").to_pylist()
    data["cells"] = cells_mod.cells(records, data["success_time"], data.get("reach") or {})
    data["targets"] = targets.evaluate_targets(data["cells"], data["quick"])
    command.write_atomic(out / "benchmark.json", json.dumps(data, indent=1, default=float) + "\n")
    doc.parent.mkdir(parents=True, exist_ok=True)
    command.write_atomic(doc, render(data, os.path.relpath(out, doc.parent)))
    return data

