"""The console tables of a bench run (the JSON has every number; these show the best of the rounds)."""

from __future__ import annotations


def table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n{title}")
    if not rows:
        print("  (none)")
        return
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  " + "  ".join(str(h).ljust(w) for h, w in zip(header, widths)))
    for r in rows:
        print("  " + "  ".join(str(c).ljust(w) for c, w in zip(r, widths)))


def f(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def bare(rows: dict) -> None:
    table("bare stepping, RK4 at 1 ms [us per step; best, median of the rounds]",
          ["row", "model", "loop", "friction", "best", "median", "ratio to bare"],
          [[k, v["model"], v["loop"], v["friction"], f(v["us_per_step"]["best"], ".2f"),
            f(v["us_per_step"]["median"], ".2f"), f(v["ratio_to_bare"], ".2f")] for k, v in rows.items()])


def closed_loop(section: dict) -> None:
    table(f"single runs [us per control step: chunk-best ({section['chunks']} chunks), best and median whole run; "
          "CPU chunk-best]",
          ["row", "backend", "s", "rec", "rounds", "us/step", "best run", "median run", "CPU", "real-time factor",
           "ratio to bare", "status"],
          [[k, v["controller_backend"], f(v["duration_s"], "g"), "yes" if v["recording"] else "no", v["rounds"],
            f(v["us_per_control_step_chunk_best"], ".2f"), f(v["us_per_control_step"]["best"], ".2f"),
            f(v["us_per_control_step"]["median"], ".2f"), f(v["cpu_us_per_control_step_chunk_best"], ".2f"),
            f(v["real_time_factor"], ".1f"), f(v["ratio_to_bare"], ".2f"), v["status"]]
           for k, v in section["rows"].items()])
    for k, v in section["agreement"].items():
        print(f"  {k}: max |CM difference| {f(v['cm_m'], '.3g')} m, heading {f(v['heading_rad'], '.3g')} rad, "
              f"torques {f(v['torque_nm'], '.3g')} N m over {v['samples']} samples")
    for k, why in section.get("skipped", {}).items():
        print(f"  skipped {k}: {why}")
    for k, v in section.get("obstacle_ratio", {}).items():
        print(f"  500 pegs rec / stock rec, {k}: {v:.2f} (issue 17: at most 2)")


def paths(section: dict) -> None:
    table(f"every stock path [us per control step: chunk-best ({section['chunks']} chunks)]",
          ["row", "backend", "rounds", "us/step", "best run", "real-time factor", "ratio to straight", "CPU ratio",
           "ratio to bare", "time to 5 cm [s]", "first / last chunk us", "status"],
          [[k, v["controller_backend"], v["rounds"], f(v["us_per_control_step_chunk_best"], ".2f"),
            f(v["us_per_control_step"]["best"], ".2f"), f(v["real_time_factor"], ".1f"),
            f(v["ratio_to_straight"], ".3f"), f(v["cpu_ratio_to_straight"], ".3f"), f(v["ratio_to_bare"], ".2f"),
            f(v["time_to_5cm_s"], ".1f"),
            f"{v['chunk_us_per_control_step'][0]:.2f} / {v['chunk_us_per_control_step'][-1]:.2f}"
            if v["chunk_us_per_control_step"] else "-", v["status"]] for k, v in section["rows"].items()])
    for k, v in section["agreement"].items():
        print(f"  {k}: max |CM difference| {f(v['cm_m'], '.3g')} m, heading {f(v['heading_rad'], '.3g')} rad")


def batch(section: dict) -> None:
    table(f"batch, N = 4, B = {section['n_sim']}, {section['duration_s']:g} s [best of {section['rounds']} rounds]",
          ["row", "simulated steps/s", "us per snake-step", "median", "/ bare step() per period", "/ bare nstep=100"],
          [[k, f(v["steps_per_s"], ".3g"), f(v["us_per_snake_step"]["best"], ".3f"),
            f(v["us_per_snake_step"]["median"], ".3f"), f(v.get("ratio_to_bare_batch"), ".3f"),
            f(v.get("ratio_to_bare_batch_nstep100"), ".3f")] for k, v in section["rows"].items()])


def sweep(section: dict) -> None:
    if "skipped" in section:
        print(f"\nsweep: skipped: {section['skipped']}")
        return
    print(f"\nsweep: {section['processes']} processes x the stock scenario ({section['duration_s']:g} s): "
          f"{section['steps_per_s']:.3g} simulated steps/s in the loops "
          f"({', '.join(f'{r:.3g}' for r in section['per_process_steps_per_s'])}), "
          f"{f(section.get('ratio_to_bare_batch'), '.3f')} of bare Batch stepping on as many threads; "
          f"{section['steps_per_s_end_to_end']:.3g} end to end ({section['sweep_wall_s']:.2f} s, start-up included)")


def accuracy(section: dict) -> None:
    print(f"\naccuracy against {section['reference']}, {section['duration_s']:g} s")
    for k, v in section["rows"].items():
        print(f"  {k:44s} CM error {v['cm_error_m']:.3g} m   heading error {v['heading_error_rad']:.3g} rad")


def profile(section: dict) -> None:
    for name, p in section["cprofile"].items():
        print(f"\nprofile, {name} ({p['controller_backend']}), {p['duration_s']:g} s: "
              f"{p['us_per_control_step_under_cprofile']:.1f} us per control step under cProfile "
              f"({p['us_per_control_step_unprofiled']:.1f} without); top by tottime [us per control step]")
        print(f"  {'tottime':>8} {'cumtime':>8} {'calls':>6}  function")
        for r in p["top_by_tottime"]:
            print(f"  {r['tottime_us_per_control_step']:8.2f} {r['cumtime_us_per_control_step']:8.2f} "
                  f"{r['calls_per_control_step']:6.2f}  {r['function']}")
    print("\nisolated calls [us]")
    for k, v in section["isolated_us"].items():
        print(f"  {k:100s} {v:8.2f}")


def today(section: dict) -> None:
    if "skipped" in section:
        print(f"\ntoday: skipped: {section['skipped']}")
        return
    table(f"today ({section['commit']}) against this code, same rounds [us per control step, best of "
          f"{section['rounds']}]", ["run", "s", "today", "now", "now / today"],
          [[k, f(v["duration_s"], "g"), f(v["today"]["us_per_control_step"]["best"], ".2f"),
            f(v["now"]["us_per_control_step"]["best"], ".2f"), f(v["ratio"], ".3f")]
           for k, v in section["rows"].items()])


def targets(rows: list[dict], load: list[float]) -> None:
    print(f"\ntargets (load average {', '.join(f'{x:.2f}' for x in load)})")
    for t in rows:
        cpu = (f" [CPU time: {t['measured_cpu']:.3g}, {'pass' if t['pass_cpu'] else 'fail'}]"
               if "measured_cpu" in t else "")
        print(f"  {'PASS' if t['pass'] else 'FAIL'}  {t['target']}: measured {t['measured']:.3g} "
              f"({t['sense']} {t['limit']:.3g}); {t['detail']}{cpu}")
