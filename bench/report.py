"""Render one run's results as docs/PERFORMANCE.md plus a plot in docs/figures/."""
from __future__ import annotations

import math
from pathlib import Path

NOTES = Path(__file__).with_name("notes.md")
COLD = "ours (cold: field+graph+search+refine+verify)"
WARM = "ours (warm: cached scene)"
FLOOR = "bare scipy Dijkstra 101² (search only, floor)"


def f(x, nd=2, unit=""):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{nd}f}{unit}"


def pct(x):
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.0f}%"


def _suite_table(sec: dict) -> list[str]:
    rows = ["| planner | median ms | p90 ms | median CPU ms | collision-free | verified | median length ratio | "
            "p90 ratio | min clearance | ours cold / peer | ours warm / peer | ours cold / peer, CPU |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, s in sec["methods"].items():
        floor = "floor" in name
        cr, wr = s.get("cold_over_peer", {}), s.get("warm_over_peer", {})
        free = "–" if floor else f"{s['free']}/{s['runs']} ({pct(s['success_rate'])})"
        ver = "–" if floor else f"{s['verified']}/{s['runs']}"
        c_over = "–" if name.startswith("ours") else f(cr.get("median"), 3)
        w_over = "–" if name.startswith("ours") else f(wr.get("median"), 3)
        cc_over = "–" if name.startswith("ours") else f(s.get("cold_over_peer_cpu", {}).get("median"), 3)
        rows.append(f"| {name} | {f(s['median_ms'])} | {f(s['p90_ms'])} | {f(s.get('median_cpu_ms'))} | {free} | "
                    f"{ver} | {f(s['median_ratio'], 4)} | {f(s['p90_ratio'], 4)} | {f(s['min_clearance'], 4)} | "
                    f"{c_over} | {w_over} | {cc_over} |")
    return rows


def _stage_table(sec: dict) -> list[str]:
    st = sec["methods"][COLD]["stages"]
    rows = ["| stage | median ms | p90 ms |", "|---|---:|---:|"]
    for k in ("field", "graph", "search", "refine", "verify", "total"):
        if k in st:
            rows.append(f"| {k if k != 'total' else 'end to end, cold (wall)'} | {f(st[k]['median'], 3)} | "
                        f"{f(st[k]['p90'], 3)} |")
    w = sec["methods"][WARM]
    rows.append(f"| end to end, warm (cached field+graph) | {f(w['median_ms'], 3)} | {f(w['p90_ms'], 3)} |")
    return rows


def targets(res: dict, before: dict | None = None) -> list[tuple]:
    """(target, measured, met on wall time, met on the planning thread's CPU time or None)."""
    out = []
    paper = res.get("paper", {}).get("methods", {})
    cold = paper.get(COLD)
    if cold:
        three = [s for s, v in cold["per_scene"].items() if s.startswith("3obs")]
        fields = [cold["per_scene"][s]["stages"].get("field", math.nan) for s in three]
        fmed = sorted(fields)[len(fields) // 2] if fields else math.nan
        out.append(("metric field, 101² grid, 3 obstacles ≤ 2 ms (median)", f"{f(fmed, 3)} ms ({', '.join(three)})",
                    fmed <= 2.0 if math.isfinite(fmed) else None, None))
        e2e, e2e_cpu = cold["median_ms"], cold.get("median_cpu_ms", math.nan)
        floor = paper.get(FLOOR, {}).get("median_ms", math.nan)
        out.append(("end to end, paper scene (cold) ≤ 5 ms median", f"{f(e2e, 2)} ms wall, {f(e2e_cpu, 2)} ms CPU",
                    e2e <= 5.0, e2e_cpu <= 5.0 if math.isfinite(e2e_cpu) else None))
        cr = paper.get(FLOOR, {}).get("cold_over_peer", {}).get("median", math.nan)
        crc = paper.get(FLOOR, {}).get("cold_over_peer_cpu", {}).get("median", math.nan)
        out.append(("… within 2× of the bare scipy Dijkstra 101² (same run, per-scene pairs)",
                    f"floor {f(floor, 2)} ms; ours/floor median {f(cr, 2)}× wall, {f(crc, 2)}× CPU",
                    cr <= 2.0 if math.isfinite(cr) else None, crc <= 2.0 if math.isfinite(crc) else None))
        grid = "grid Dijkstra 101² (scipy, NavFn-style)"      # graph build + one search, as issue 12 defines it
        pg = paper.get(grid, {}).get("cold_over_peer", {})
        rg = res.get("random", {}).get("methods", {}).get(grid, {}).get("cold_over_peer", {})
        worst = max(pg.get("median", math.nan), rg.get("median", math.nan))
        out.append(("cold plan 101² within 1× a bare scipy Dijkstra on the same grid, graph build + search "
                    "(issue 10)", f"ours/Dijkstra median {f(pg.get('median', math.nan), 2)}× (max "
                    f"{f(pg.get('max', math.nan), 2)}×) paper scenes, {f(rg.get('median', math.nan), 2)}× (max "
                    f"{f(rg.get('max', math.nan), 2)}×) random; against the search alone: the row above",
                    worst <= 1.0 if math.isfinite(worst) else None, None))
    comp = res.get("obstacles", {}).get("composer", {})
    if len(comp) >= 2 and all(comp.values()):
        ks = sorted(int(k) for k in comp)
        ex = [comp[str(k)]["exact"] for k in ks]
        kp = [comp[str(k)]["keypoints"] for k in ks]
        # growth exponent between the two largest counts: 1 = linear in keypoints
        expo = math.log(ex[-1] / ex[-2]) / math.log(kp[-1] / kp[-2])
        out.append(("composer cost linear in obstacle count (exact composer, 101², 1 thread)",
                    ", ".join(f"{k} discs {f(v, 2)} ms ({f(v / q, 3)} ms/keypoint)" for k, v, q in zip(ks, ex, kp))
                    + f"; growth exponent {kp[-2]}→{kp[-1]} keypoints {f(expo, 2)}", expo <= 1.1, None))
    rt = res.get("ros", {}).get("round_trip")
    if rt:
        out.append(("~/make_plan round trip, cached scene ≤ 8 ms median", f"{f(rt['median_ms'], 2)} ms",
                    rt["median_ms"] <= 8.0, None))
    grid = res.get("grid", {}).get("methods", {}).get("ours cold", {})
    if "401" in grid:
        v, vc = grid["401"]["median_ms"], grid["401"].get("median_cpu_ms", math.nan)
        out.append(("401² end to end ≤ 150 ms (cold)", f"{f(v, 1)} ms wall, {f(vc, 1)} ms CPU", v <= 150.0,
                    vc <= 150.0 if math.isfinite(vc) else None))
    rnd = res.get("random", {}).get("methods", {})
    for suite_name, suite in (("paper", paper), ("random", rnd)):
        c = suite.get(COLD)
        conn = suite.get("OMPL RRTConnect + simplify")
        if c and conn:
            ratio = conn["cold_over_peer"]["median"]
            rc = conn.get("cold_over_peer_cpu", {}).get("median", math.nan)
            rw = conn["warm_over_peer"]["median"]
            out.append((f"{suite_name}: at least as fast as OMPL RRTConnect+simplify at 100% collision-free",
                        f"ours cold/RRTConnect {f(ratio, 3)}× wall, {f(rc, 3)}× CPU (warm, cached scene: "
                        f"{f(rw, 3)}×); collision-free ours {pct(c['success_rate'])}, "
                        f"RRTConnect {pct(conn['success_rate'])}; length ratio ours {f(c['median_ratio'], 4)}, "
                        f"RRTConnect {f(conn['median_ratio'], 4)}",
                        ratio <= 1.0 and c["success_rate"] == 1.0,
                        (rc <= 1.0 and c["success_rate"] == 1.0) if math.isfinite(rc) else None))
        rs = suite.get("OMPL RRT* 0.05 s")
        if c and rs:
            ratio = rs["cold_over_peer"]["median"]
            rc = rs.get("cold_over_peer_cpu", {}).get("median", math.nan)
            out.append((f"{suite_name}: ≥ 10× faster than OMPL RRT* 0.05 s", f"ours cold/RRT* {f(ratio, 4)}× wall "
                        f"({f(1 / ratio if ratio else math.nan, 1)}× faster), {f(rc, 4)}× CPU; length ratio ours "
                        f"{f(c['median_ratio'], 4)}, RRT* 0.05 s {f(rs['median_ratio'], 4)}", ratio <= 0.1,
                        rc <= 0.1 if math.isfinite(rc) else None))
    c = rnd.get(COLD)
    if c:
        b = (before or {}).get("random", {}).get("methods", {}).get(COLD, {}).get("median_ratio", math.nan)
        out.append(("random suite median length ratio ≤ 1.03 (and no worse than before the speed work)",
                    f"{f(c['median_ratio'], 5)} (before: {f(b, 5)})",
                    c["median_ratio"] <= 1.03 and not (math.isfinite(b) and c["median_ratio"] > b), None))
        out.append(("every returned path verified, random + paper", f"{c['verified']}/{c['runs']} random, "
                    f"{paper[COLD]['verified']}/{paper[COLD]['runs']} paper (ours)",
                    c["verified"] == c["runs"] and paper[COLD]["verified"] == paper[COLD]["runs"], None))
    mem = res.get("ros", {}).get("memory", {})
    if "rss_startup_mib" in mem:
        out.append((f"node RSS: no growth over {mem['requests']} requests",
                    f"{f(mem['rss_startup_mib'], 1)} MiB after start-up → {f(mem['rss_end_mib'], 1)} MiB "
                    f"(growth {f(mem['growth_mib'], 1)} MiB; after the first tenth {f(mem['growth_after_first_tenth_mib'], 1)} MiB)",
                    mem["growth_after_first_tenth_mib"] < 2.0, None))
    return out


def plot(res: dict, path: Path) -> bool:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker
    except Exception:  # noqa: BLE001
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))

    def methods_on(ax, methods: dict, ticks, labels, xlabel: str, title: str, extra=()):
        """One median-time curve per method over the x values of its dict, log-log, plus ``extra`` curves."""
        for name, per in methods.items():
            xs = sorted(int(x) for x in per)
            ax.plot(xs, [per[str(x)]["median_ms"] for x in xs], "o-", label=name)
        for xs, ys, style, label in extra:
            ax.plot(xs, ys, style, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(ticks, labels)
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel(xlabel)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)

    g = res.get("grid")
    if g:
        methods_on(axes[0], g["methods"], g["sizes"], [f"{n}²" for n in g["sizes"]], f"grid ({g['scene']})",
                   "time vs grid size")
        axes[0].set_ylabel("median wall time per plan (ms)")
    o = res.get("obstacles")
    if o:
        extra = []
        cold = o["methods"].get("ours cold")
        if cold:
            ks = sorted(int(k) for k in cold)
            extra.append((ks, [cold[str(k)]["stages"]["field"]["median"] for k in ks], "k--", "ours: field stage"))
        comp = o.get("composer", {})
        if comp and all(comp.values()):
            ks = sorted(int(k) for k in comp)
            extra.append((ks, [comp[str(k)]["exact"] for k in ks], "k:", "ours: composer, exact, 1 thread"))
        methods_on(axes[1], o["methods"], o["counts"], [str(k) for k in o["counts"]], "discs (r = 0.1), 101² grid",
                   "time vs obstacle count", extra)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _before_after(res, before) -> list[str]:
    rows = ["| figure | before | after | after/before |", "|---|---:|---:|---:|"]

    def get(r, *keys):
        for k in keys:
            if not isinstance(r, dict) or k not in r:
                return math.nan
            r = r[k]
        return r

    items = [("paper: end to end cold, median ms", ("paper", "methods", COLD, "median_ms")),
             ("paper: end to end warm, median ms", ("paper", "methods", WARM, "median_ms")),
             ("paper: field stage, median ms", ("paper", "methods", COLD, "stages", "field", "median")),
             ("paper: graph stage, median ms", ("paper", "methods", COLD, "stages", "graph", "median")),
             ("paper: search stage, median ms", ("paper", "methods", COLD, "stages", "search", "median")),
             ("paper: refine stage, median ms", ("paper", "methods", COLD, "stages", "refine", "median")),
             ("paper: bare Dijkstra floor, median ms (same run)", ("paper", "methods", FLOOR, "median_ms")),
             ("random: end to end cold, median ms", ("random", "methods", COLD, "median_ms")),
             ("random: median length ratio", ("random", "methods", COLD, "median_ratio")),
             ("random: p90 length ratio", ("random", "methods", COLD, "p90_ratio")),
             ("paper: median length ratio", ("paper", "methods", COLD, "median_ratio")),
             ("grid 401²: end to end cold, median ms", ("grid", "methods", "ours cold", "401", "median_ms")),
             ("make_plan round trip, median ms", ("ros", "round_trip", "median_ms"))]
    for label, keys in items:
        b, a = get(before, *keys), get(res, *keys)
        ratio = a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b else math.nan
        nd = 4 if "ratio" in label else 2
        rows.append(f"| {label} | {f(b, nd)} | {f(a, nd)} | {f(ratio, 3)} |")
    # in-run normalised: ours / floor, which cancels machine load between the two runs
    bn = get(before, "paper", "methods", FLOOR, "cold_over_peer", "median")
    an = get(res, "paper", "methods", FLOOR, "cold_over_peer", "median")
    rows.append(f"| paper: ours cold / bare Dijkstra (per-scene pairs, each within its own run) | {f(bn, 2)} | "
                f"{f(an, 2)} | {f(an / bn if isinstance(bn, float) and bn else math.nan, 3)} |")
    return rows


# sections other scripts write into the page: python -m bench.maps, bench.incremental, bench.stream_load
KEPT = ("## Real maps (issue 12)", "## Incremental field (issue 13)", "## Moving obstacles at 20 Hz (issue 13)")


def section_span(lines: list[str], head: str) -> tuple[int, int]:
    """(first, end) line indices of the level-2 section ``head`` in ``lines``: up to the next level-2 heading
    (ValueError when the heading is not there)."""
    a = lines.index(head)
    return a, next((i for i in range(a + 1, len(lines)) if lines[i].startswith("## ")), len(lines))


def _kept_sections(page: Path) -> list[str]:
    """The KEPT sections of the page as it is (each up to the next level-2 heading), so that regenerating the
    page keeps them."""
    if not page.is_file():
        return []
    lines, out = page.read_text().splitlines(), []
    for head in KEPT:
        if head in lines:
            a, b = section_span(lines, head)
            out += lines[a:b] + ([""] if lines[b - 1:b] != [""] else [])
    return out


def write(res: dict, out: Path, before: dict | None = None, json_path: Path | None = None) -> None:
    out = Path(out)
    fig = out.parent / "figures" / "performance_scaling.png"
    has_fig = plot(res, fig)
    m = res["machine"]
    L = ["# Performance", "",
         f"Generated by `{res.get('command', 'python -m bench')}` in {f(res['wall_s'], 1)} s wall time, "
         f"{m['date']}, from commit `{m.get('commit', 'unknown')}`. Raw figures: "
         f"`{json_path.as_posix() if json_path else '?'}`.", "",
         "## Machine and libraries", "",
         f"- CPU: {m['cpu']}, {m['cores']} cores; torch threads {m['torch_threads']}; Python {m['python']}; "
         f"{m['platform']}",
         f"- load average at start {m['load_average_at_start']}, at end {m.get('load_average_at_end', '?')} "
         "(other work on the machine makes absolute times noisy; every ratio below pairs figures taken "
         "in this run, interleaved scene by scene)",
         "- versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()),
         f"- planner options: " + ", ".join(f"{k}={v}" for k, v in res["planner"].items() if k != "weights"),
         f"- weights: {res['planner']['weights']}" + (" (UNTRAINED seed-0 model: no weights shipped yet)"
                                                      if res["planner"].get("untrained") else ""),
         "- peers available: " + ", ".join(f"{k}: {'yes' if not v else 'NO (' + v + ')'}"
                                           for k, v in res["peers_available"].items()), ""]
    L += ["## Targets (issue 5)", "",
          "Timing targets are judged on wall time (the issue's figures). The machine was shared with other "
          "work during this run (load averages above); the planning thread's CPU time (`time.thread_time`, every "
          "planner here plans on one thread) is shown beside it, since it is far less sensitive to that load.", "",
          "| target | measured | met (wall) | met (CPU time) |", "|---|---|:-:|:-:|"]
    yn = lambda ok: "yes" if ok else "no" if ok is not None else "–"
    for name, val, ok, okc in targets(res, before):
        L.append(f"| {name} | {val} | {yn(ok)} | {yn(okc)} |")
    L.append("")
    if before is not None:
        L += ["## Before and after the speed work", "",
              f"Before: `{before.get('command', '?')}` on the code before the speed work, {before['machine']['date']}, "
              f"load average {before['machine'].get('load_average_at_start')}. Absolute times of two runs differ "
              "with the machine's load; the last row is normalised within each run.", ""]
        L += _before_after(res, before) + [""]
    for name, tb in res.get("errors", {}).items():
        L += [f"## Section '{name}' FAILED", "", "```", tb.strip(), "```", ""]
    if NOTES.is_file():
        L += [NOTES.read_text().strip(), ""]
    prof = res.get("profile")
    if prof and prof.get("available"):
        L += ["## Profile of this run (pyinstrument)", "",
              f"{prof['plans']} cold plans of the paper scenes, {f(prof['total_s'], 2)} s sampled. "
              "Inclusive time of the main functions:", "", "| function | s | share |", "|---|---:|---:|"]
        L += [f"| `{k}` | {f(v, 3)} | {pct(s)} |" for k, v, s in prof["inclusive"]]
        L += ["", "Largest self time:", "", "| function | s | share |", "|---|---:|---:|"]
        L += [f"| `{k}` | {f(v, 3)} | {pct(s)} |" for k, v, s in prof["top_self"][:10]]
        L.append("")
    elif prof:
        L += ["## Profile", "", f"pyinstrument unavailable: {prof.get('error')}", ""]
    if "paper" in res:
        L += ["## Stages, paper scenes (ours, cold)", "",
              f"{len(res['paper']['scenes'])} scenes × {res['config']['paper_reps']} repeats after "
              f"{res['config']['warmup']} warm-up(s); cold = per-scene cache cleared before each plan.", ""]
        L += _stage_table(res["paper"]) + [""]
        L += ["## Paper scenes: ours and peers", "",
              "Every path is checked against the exact discs (clearance by `core.geometry.polyline_clearance`, "
              "inside the bounds, joins start and goal); length ratio = length / `core.exact` shortest length, "
              "over collision-free paths. Ratios ours/peer: per scene, median of ours over median of the peer "
              "(same run), then the median over scenes. Grid peers' times include building their occupancy "
              "grid and graph; OMPL's include set-up.", ""]
        L += _suite_table(res["paper"]) + [""]
        cold = res["paper"]["methods"][COLD]["per_scene"]
        L += ["Per scene (ours, cold):", "", "| scene | end to end ms | field | graph | search | refine | verify | "
              "length ratio | clearance |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for s, v in cold.items():
            st = v["stages"]
            L.append(f"| {s} | {f(v['median_ms'])} | {f(st.get('field'))} | {f(st.get('graph'))} | "
                     f"{f(st.get('search'))} | {f(st.get('refine'))} | {f(st.get('verify'), 3)} | "
                     f"{f(v['ratio'], 4)} | {f(v['clearance'], 4)} |")
        L.append("")
    if "random" in res:
        L += [f"## Random suite ({len(res['random']['scenes'])} scenes × {res['config']['random_reps']})", ""]
        L += _suite_table(res["random"]) + [""]
    if "grid" in res:
        g = res["grid"]
        L += [f"## Grid size (scene {g['scene']})", "", "| planner | " + " | ".join(f"{n}² ms" for n in g["sizes"])
              + " | length ratio at each size |", "|---|" + "---:|" * len(g["sizes"]) + "---|"]
        for name, per in g["methods"].items():
            L.append(f"| {name} | " + " | ".join(f(per.get(str(n), {}).get("median_ms")) for n in g["sizes"]) +
                     " | " + ", ".join(f(per.get(str(n), {}).get("median_ratio"), 4) for n in g["sizes"]) + " |")
        c = g["methods"].get("ours cold", {})
        if c:
            L += ["", "Ours, cold, stage medians (ms): " + "; ".join(
                f"{n}²: " + ", ".join(f"{k} {f(v['median'])}" for k, v in c[str(n)]["stages"].items() if k != "total")
                for n in g["sizes"] if str(n) in c)]
        L.append("")
    if "obstacles" in res:
        o = res["obstacles"]
        L += ["## Obstacle count (discs r = 0.1, 3 × 3 world)", "",
              "| planner | " + " | ".join(f"{k} ms" for k in o["counts"]) + " | collision-free | length ratio |",
              "|---|" + "---:|" * len(o["counts"]) + "---|---|"]
        for name, per in o["methods"].items():
            L.append(f"| {name} | " + " | ".join(f(per.get(str(k), {}).get("median_ms")) for k in o["counts"]) +
                     " | " + ", ".join(f"{per[str(k)]['free']}/{per[str(k)]['runs']}" for k in o["counts"] if str(k) in per)
                     + " | " + ", ".join(f(per.get(str(k), {}).get("median_ratio"), 4) for k in o["counts"]) + " |")
        c = o["methods"].get("ours cold", {})
        if c:
            L += ["", "Ours, field stage (ms, median): " + ", ".join(
                f"{k} discs {f(c[str(k)]['stages']['field']['median'], 3)}" for k in o["counts"] if str(k) in c)]
        comp = o.get("composer", {})
        if comp and all(comp.values()):
            L += ["", "The Composer alone on the 101² lattice, float32, one thread (median ms): exact "
                  + ", ".join(f"{k} discs {f(comp[str(k)]['exact'], 2)}" for k in o["counts"] if str(k) in comp)
                  + "; with the planner's kernel cut-off " + ", ".join(
                      f"{k} discs {f(comp[str(k)]['cutoff'], 2)}" for k in o["counts"] if str(k) in comp)]
        L.append("")
    ros = res.get("ros")
    if ros:
        L += ["## ROS 2: `~/make_plan` and memory", ""]
        if not ros.get("available"):
            L += [f"ROS unavailable: {ros.get('error')}", ""]
        else:
            rt = ros["round_trip"]
            L += [f"Node in this process (MultiThreadedExecutor in a thread, ROS_DOMAIN_ID {ros['domain_id']}, "
                  f"discovery LOCALHOST), scene '{ros['scene']}', grid {ros['grid']}², the same request "
                  f"{rt['calls']} times after 10 warm-up calls (cached scene).", "",
                  f"- round trip: median {f(rt['median_ms'])} ms, p90 {f(rt['p90_ms'])} ms; the planner alone on "
                  f"the same request {f(rt['planner_only_median_ms'])} ms; {rt['poses']} poses; path "
                  f"collision-free {rt['free']}, clearance {f(rt['clearance'], 4)}, length ratio {f(rt['ratio'], 4)}",
                  f"- a different start on every request (50 free starts in turn, same map and goal, so the scene "
                  f"stays cached): median {f(rt.get('moving_start_median_ms'))} ms, p90 "
                  f"{f(rt.get('moving_start_p90_ms'))} ms; {rt.get('moving_start_free')}/{rt.get('moving_start_calls')} "
                  "paths collision-free against the exact discs",
                  f"- the node's logger was set to WARN for the run (it logs every plan at INFO)"]
            mem = ros.get("memory", {})
            if "rss_startup_mib" in mem:
                L += [f"- memory: node as its own process (`{mem['command']}`): RSS {f(mem['rss_startup_mib'], 1)} MiB "
                      f"after start-up, {f(mem['rss_end_mib'], 1)} MiB after {mem['requests']} `~/make_plan` requests "
                      f"(growth {f(mem['growth_mib'], 2)} MiB in all, {f(mem['growth_after_first_tenth_mib'], 2)} MiB "
                      f"after the first tenth); round trip there median {f(mem['round_trip_median_ms'])} ms.",
                      "- RSS samples (requests: MiB): " + ", ".join(f"{i}: {v / 1024:.1f}" for i, v in mem["samples"])]
            elif mem:
                L += [f"- memory: not measured ({mem.get('error')})"]
            L.append("")
    if has_fig:
        L += ["## Scaling plot", "", f"![time vs grid size and obstacle count]({fig.relative_to(out.parent).as_posix()})", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    L += _kept_sections(out)
    out.write_text("\n".join(L) + "\n")
