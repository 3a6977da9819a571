"""The statistics and the Markdown section of ``python -m bench.maps`` (issue 12): per-kind summaries, the
targets table, the peers table, the before/after table, and putting the section into docs/PERFORMANCE.md."""
from __future__ import annotations

import math
from pathlib import Path

from .measure import median, p90
from .report import section_span

SECTION = "## Real maps (issues 12, 17)"
OLD_SECTIONS = ("## Real maps (issue 12)",)       # the section's earlier headings, replaced in place
LARGE = 3_000_000                                  # cells: the 2000 x 2000-class maps of issue 17's targets
NAV2 = "https://docs.nav2.org/configuration/packages/configuring-smac-planner.html"


def _ratio(a, b):
    return a / b if a is not None and b and math.isfinite(a) and b > 0 else None


def _stats(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return {"median": median(xs), "p90": p90(xs), "max": max(xs, default=math.nan), "min": min(xs, default=math.nan),
            "n": len(xs)}


def summarise(maps: list[dict]) -> dict:
    """Per-method figures over the given maps' queries (ours, baseline, peers)."""
    qs = [q for mp in maps for q in mp["queries"]]
    base = {id(q): q["baseline"]["ms"] for q in qs}
    out = {"maps": len(maps), "queries": len(qs), "cells": sum(mp["cells"] for mp in maps)}
    ours = [q["ours"] for q in qs]
    claims = [o for o in ours if o["success"]]
    out["ours"] = {
        "success": len(claims), "free": sum(o["check"]["free"] for o in claims),
        "false_claims": sum(not o["check"]["free"] for o in claims),
        "reasons": {rsn: sum(o["reason"] == rsn for o in ours if not o["success"])
                    for rsn in sorted({o["reason"] for o in ours if not o["success"]})},
        "length_ratio": _stats([_ratio(o["length"], q["ref_length"]) for q, o in zip(qs, ours) if o["success"]]),
        "clearance": _stats([o["check"]["clearance"] for o in claims]),
        "later_ms": _stats([o["ms"] for o in ours]),
        "later_over_baseline": _stats([_ratio(q["ours"]["ms"], base[id(q)]) for q in qs]),
        "later_over_baseline_cpu": _stats([_ratio(q["ours"].get("cpu_ms"), q["baseline"].get("cpu_ms")) for q in qs]),
        "stages": {k: _stats([o["timings"].get(k) for o in ours]) for k in ("field", "search", "refine", "verify")},
        "expanded": _stats([o.get("expanded") for o in ours]),
        "refined": sum(o.get("refined", False) for o in claims),
    }
    firsts = [(mp, f) for mp in maps for f in mp["first"]]
    out["ours"]["first_ms"] = _stats([f["ms"] for _, f in firsts])
    out["ours"]["prepare_ms"] = _stats([f["prepare_ms"] for _, f in firsts])
    out["ours"]["first_over_baseline"] = _stats([_ratio(f["ms"], mp["queries"][f["query"]]["baseline"]["ms"])
                                                 for mp, f in firsts])
    out["ours"]["first_over_baseline_cpu"] = _stats([_ratio(f.get("cpu_ms"),
                                                            mp["queries"][f["query"]]["baseline"].get("cpu_ms"))
                                                     for mp, f in firsts])
    out["ours"]["prepare_stages"] = {k: _stats([f["prepare_timings"].get(k) for _, f in firsts])
                                     for k in ("decompose", "guard", "field", "graph")}
    out["baseline"] = {"ms": _stats([q["baseline"]["ms"] for q in qs]),
                       "build_ms": _stats([q["baseline"]["build_ms"] for q in qs]),
                       "search_ms": _stats([q["baseline"]["search_ms"] for q in qs]),
                       "length_ratio": _stats([_ratio(q["baseline"]["length"], q["ref_length"]) for q in qs])}
    for peer in ("pyastar2d", "ompl"):
        rows = [(q, q[peer]) for q in qs if peer in q]
        if not rows:
            continue
        solved = [(q, p) for q, p in rows if p["success"]]
        out[peer] = {"runs": len(rows), "success": len(solved), "free": sum(p["check"]["free"] for _, p in solved),
                     "false_claims": sum(not p["check"]["free"] for _, p in solved),
                     "length_ratio": _stats([_ratio(p["check"]["length"], q["ref_length"]) for q, p in solved]),
                     "clearance": _stats([p["check"]["clearance"] for _, p in solved]),
                     "ms": _stats([p["ms"] for _, p in rows]),
                     "endpoint_rejected": sum(not p.get("endpoints_valid", True) for _, p in rows),
                     "over_baseline": _stats([_ratio(p["ms"], q["baseline"]["ms"]) for q, p in rows])}
    out["ref_paths_free"] = sum(q["ref_check"]["free"] for q in qs)
    return out


KIND_ORDER = ("tb3_sandbox", "rooms", "corridors", "warehouse", "blobs", "warehouse_large")


def summaries(maps: list[dict]) -> dict:
    kinds = [k for k in KIND_ORDER if any(mp["kind"] == k for mp in maps)]
    kinds += sorted({mp["kind"] for mp in maps} - set(kinds))
    out = {k: summarise([mp for mp in maps if mp["kind"] == k]) for k in kinds}
    small, large = [mp for mp in maps if mp["cells"] <= 1_000_000], [mp for mp in maps if mp["cells"] >= LARGE]
    if small:
        out["up to 1000² cells"] = summarise(small)
    if large:
        out["2000² cells"] = summarise(large)
    out["all"] = summarise(maps)
    return out


def _met(st: dict, limit: float) -> bool | str:
    """A per-query ratio target: met when even the p90 is within it; 'median only' when just the median is."""
    return True if st["p90"] <= limit else "median only" if st["median"] <= limit else False


def targets(summ: dict) -> list[tuple[str, str, bool | str | None]]:
    a = summ["all"]["ours"]
    rows = []
    n = summ["all"]["queries"]
    rows.append(("every feasible query answered with a collision-free path (all maps; 0 NO_VALID_PATH where a "
                 "map-resolution path exists)",
                 f"{a['free']}/{n} answered and certified collision-free; failures: "
                 + (", ".join(f"{k} {v}" for k, v in a["reasons"].items()) or "none"), a["free"] == n))
    rows.append(("0 false claims (dense independent check)", f"{a['false_claims']} of {a['success']} successes",
                 a["false_claims"] == 0))
    L = a["length_ratio"]
    rows.append(("length: median <= 1.02x the 16-neighbour grid optimum", f"{L['median']:.4f}", L["median"] <= 1.02))
    rows.append(("length: p90 <= 1.05x", f"{L['p90']:.4f} (max {L['max']:.4f})", L["p90"] <= 1.05))
    for group, later, first in (("up to 1000² cells", 0.3, 3.0), ("2000² cells", 0.03, 1.0)):
        if group not in summ:
            continue
        g = summ[group]["ours"]
        lb, fb = g["later_over_baseline"], g["first_over_baseline"]
        rows.append((f"{group}: later plans <= {later:g}x the bare scipy 8-neighbour Dijkstra (per query, same run)",
                     f"median {lb['median']:.3f}x, p90 {lb['p90']:.3f}x, max {lb['max']:.3f}x", _met(lb, later)))
        rows.append((f"{group}: first plan (prepare + plan) <= {first:g}x that baseline",
                     f"median {fb['median']:.2f}x, p90 {fb['p90']:.2f}x, max {fb['max']:.2f}x", _met(fb, first)))
    big = summ.get("warehouse_large")
    if big:
        o = big["ours"]
        rows.append(("1000x1700 map: first plan <= 1.5 s", f"median {o['first_ms']['median']:.0f} ms, "
                     f"max {o['first_ms']['max']:.0f} ms (n={o['first_ms']['n']})", o["first_ms"]["median"] <= 1500))
        rows.append(("1000x1700 map: later plans <= 300 ms", f"median {o['later_ms']['median']:.0f} ms, p90 "
                     f"{o['later_ms']['p90']:.0f} ms, max {o['later_ms']['max']:.0f} ms", o["later_ms"]["median"] <= 300))
    return rows


# ---------------------------------------------------------------------------- report
def _f(x, d=2):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def render(res: dict) -> str:
    meta, summ = res["meta"], res["summary"]
    L = [SECTION, "",
         f"Generated by `{res['command']}` on {meta['date']}, commit `{meta['commit']}`, in {res['wall_s']:.0f} s "
         f"(load average at start {meta['load_average_at_start']}, at end {res.get('load_average_at_end')}; "
         "another job shared the 2 cores, so absolute times are noisy: every ratio pairs figures of the same query "
         f"in this run). Raw figures: `{res.get('json', 'maps.json')}`.", "",
         f"- model: {res['planner']['weights']} ({res['planner']['config']}; sha256 {res['planner']['sha256'][:12]}); "
         f"goal-free obstacle field reused across queries: {res['planner']['reusable']}",
         f"- planner options: {res['planner']['options']}; robot radius {res['robot_radius']} m",
         f"- maps: {len(res['maps'])}; queries per map {sorted({len(mp['queries']) for mp in res['maps']})}; "
         f"first plans per map {sorted({len(mp['first']) for mp in res['maps']})}; seed {res['seed']}",
         "- peers: " + ", ".join(f"{k}: {'yes' if not v else 'NO (' + v + ')'}" for k, v in res["avail"].items())
         + f"; OMPL budget {res['ompl_budget']} s per query", ""]
    for note in res.get("skipped", []):
        L.append(f"- skipped: {note}")
    L += ["How: start and goal are centres of safe cells (exact distance to every blocked square > robot radius, "
          "Nav2's inscribed-radius convention) that the reference connects; a quarter near walls, every other goal "
          "among the farthest fifth of the reachable cells. *Length ratio*: path length / the 16-neighbour grid "
          "optimum at map resolution (scipy Dijkstra on the safe cells, 16-neighbour edges whose segments stay in "
          "safe cells). *Baseline*: a bare scipy 8-neighbour Dijkstra on the same safe cells, CSR graph build + one "
          "single-source search, timed for every query. *First plan*: `prepare_map` + `plan_map` on a fresh "
          "planner cache; *later plan*: `plan_map` on the prepared map. *Clearance*: distance to the nearest blocked "
          "square minus the robot radius, from the bench's own dense check (`bench/map_geometry.py`: every 1 mm, "
          "exact point-to-square distances, certified by the 1-Lipschitz bound), which also decides *false claims* "
          "(a success it does not certify).", ""]
    L += ["### Targets", "", "| target | measured | met |", "|---|---|:-:|"]
    for name, val, ok in targets(summ):
        L.append(f"| {name} | {val} | {ok if isinstance(ok, str) else 'yes' if ok else 'no'} |")
    L += ["", "### Ours, per map kind", "",
          "| kind | maps | queries | success | false claims | length ratio median / p90 / max | clearance median / "
          "min (m) | first plan ms median / p90 | later plan ms median / p90 | first / baseline median / p90 | "
          "later / baseline median / p90 |", "|---|--:|--:|--:|--:|---|---|---|---|---|---|"]
    for kind, s in summ.items():
        o = s["ours"]
        L.append(f"| {kind} | {s['maps']} | {s['queries']} | {o['free']}/{s['queries']} | {o['false_claims']} | "
                 f"{_f(o['length_ratio']['median'], 4)} / {_f(o['length_ratio']['p90'], 4)} / "
                 f"{_f(o['length_ratio']['max'], 4)} | {_f(o['clearance']['median'], 3)} / "
                 f"{_f(o['clearance']['min'], 4)} | {_f(o['first_ms']['median'], 0)} / {_f(o['first_ms']['p90'], 0)} | "
                 f"{_f(o['later_ms']['median'], 1)} / {_f(o['later_ms']['p90'], 1)} | "
                 f"{_f(o['first_over_baseline']['median'])} / {_f(o['first_over_baseline']['p90'])} | "
                 f"{_f(o['later_over_baseline']['median'], 3)} / {_f(o['later_over_baseline']['p90'], 3)} |")
    a = summ["all"]
    L += ["", f"The same ratios in CPU time of the planning thread (`time.thread_time`, less sensitive to the other "
          f"job): first / baseline median {_f(a['ours']['first_over_baseline_cpu']['median'])}, p90 "
          f"{_f(a['ours']['first_over_baseline_cpu']['p90'])}; later / baseline median "
          f"{_f(a['ours']['later_over_baseline_cpu']['median'], 3)}, p90 {_f(a['ours']['later_over_baseline_cpu']['p90'], 3)}. "
          f"The reference paths themselves (cell centre to cell centre) are certified collision-free by the dense check "
          f"in {a['ref_paths_free']} of {a['queries']} queries (a segment between two safe centres may graze a "
          "corner; the reference is a length, not a path anyone returns)."]
    fails = {k: s["ours"]["reasons"] for k, s in summ.items() if s["ours"]["reasons"] and k != "all"}
    if fails:
        L += ["", "Failures: " + "; ".join(f"{k}: " + ", ".join(f"{r} {n}" for r, n in v.items())
                                           for k, v in fails.items())]
    L += ["", "### Later plans: where the time goes", "",
          "Medians over each group's queries: the stages of `plan_map` (`PlanResult.timings`) and the nodes A* "
          "expanded (`PlanResult.expanded`).", "",
          "| kind | later ms median / p90 | field | search | refine | verify | expanded median / p90 | refined |",
          "|---|---|--:|--:|--:|--:|---|--:|"]
    for kind, s in summ.items():
        o = s["ours"]
        st = o["stages"]
        L.append(f"| {kind} | {_f(o['later_ms']['median'], 1)} / {_f(o['later_ms']['p90'], 1)} | "
                 + " | ".join(_f(st[k]["median"], 1) for k in ("field", "search", "refine", "verify"))
                 + f" | {_f(o['expanded']['median'], 0)} / {_f(o['expanded']['p90'], 0)} | "
                 f"{o['refined']}/{o['success']} |")
    L += ["", "### Peers on the same queries", "",
          "| kind | method | solved | certified collision-free | claimed but not certified | length ratio median / "
          "p90 / max | clearance min (m) | ms median / p90 | / baseline median / p90 |",
          "|---|---|--:|--:|--:|---|--:|---|---|"]
    for kind, s in summ.items():
        b = s["baseline"]
        L.append(f"| {kind} | scipy 8-neighbour Dijkstra (baseline) | – | – | – | {_f(b['length_ratio']['median'], 4)}"
                 f" / {_f(b['length_ratio']['p90'], 4)} / {_f(b['length_ratio']['max'], 4)} | – | "
                 f"{_f(b['ms']['median'], 1)} / {_f(b['ms']['p90'], 1)} (build {_f(b['build_ms']['median'], 1)}, "
                 f"search {_f(b['search_ms']['median'], 1)}) | 1 |")
        for peer, label in (("pyastar2d", "pyastar2d (8-connected A*)"), ("ompl", "OMPL RRTConnect + simplify")):
            if peer not in s:
                continue
            p = s[peer]
            L.append(f"| {kind} | {label} | {p['success']}/{p['runs']} | {p['free']} | {p['false_claims']} | "
                     f"{_f(p['length_ratio']['median'], 4)} / {_f(p['length_ratio']['p90'], 4)} / "
                     f"{_f(p['length_ratio']['max'], 4)} | {_f(p['clearance']['min'], 4)} | {_f(p['ms']['median'], 1)}"
                     f" / {_f(p['ms']['p90'], 1)} | {_f(p['over_baseline']['median'], 3)} / "
                     f"{_f(p['over_baseline']['p90'], 3)} |")
    if "ompl" in summ["all"]:
        o = summ["all"]["ompl"]
        rest = o["runs"] - o["success"] - o["endpoint_rejected"]
        L += ["", f"OMPL: {o['runs'] - o['success']} of {o['runs']} queries unsolved: {o['endpoint_rejected']} with a "
              "start or goal closer to a wall than its checker's margin (half the motion-checking step, a quarter "
              f"cell), {rest} out of the {res['ompl_budget']:g} s budget."]
    big = [mp for mp in res["maps"] if mp["kind"] == "warehouse_large"]
    if big:
        s = summ["warehouse_large"]
        o = s["ours"]
        mp = big[0]
        L += ["", f"### The 1000×1700-cell map ({mp['name']}, {mp['n_discs']} discs, graph "
              f"{mp['lattice'][0]}×{mp['lattice'][1]} nodes)", "",
              "| figure | median | p90 | max |", "|---|--:|--:|--:|"]
        rows = [("first plan (prepare + plan), ms", o["first_ms"]), ("… of it prepare_map, ms", o["prepare_ms"])]
        rows += [(f"… prepare: {k}, ms", v) for k, v in o["prepare_stages"].items()]
        rows += [("later plan, ms", o["later_ms"])] + [(f"… later: {k}, ms", v) for k, v in o["stages"].items()]
        rows += [("baseline (8-neighbour Dijkstra: build + search), ms", s["baseline"]["ms"]),
                 ("first plan / baseline", o["first_over_baseline"]), ("later plan / baseline", o["later_over_baseline"]),
                 ("length ratio", o["length_ratio"]), ("clearance, m", o["clearance"])]
        for k in ("pyastar2d", "ompl"):
            if k in s:
                rows.append((f"{k}, ms", s[k]["ms"]))
        for name, st in rows:
            d = 4 if "clearance" in name else 3 if "ratio" in name or "/" in name else 1
            L.append(f"| {name} | {_f(st['median'], d)} | {_f(st['p90'], d)} | {_f(st['max'], d)} |")
        L += ["", "Queries on this map (euclidean distance m, reference length m, ours: later ms, length ratio; "
              "baseline ms): " + "; ".join(
                  f"{q['euclid']:.1f}/{q['ref_length']:.1f} m: {q['ours']['ms']:.0f} ms, "
                  f"{_f(_ratio(q['ours']['length'], q['ref_length']), 3)}, {q['baseline']['ms']:.0f} ms"
                  for q in mp["queries"])]
    if res.get("before"):
        b = res["before"]
        L += ["", "### Before and after the map-planning changes", "",
              f"Before: `{b['command']}` on {b['meta']['date']} (load average at start "
              f"{b['meta']['load_average_at_start']}), {b.get('note', '')}. Each run's ratios pair figures of that "
              "run; absolute times move with the machine's load.", ""] + before_after(res, b)
    L += ["", f"For scale, Nav2's published figures (other hardware, not measured here; {NAV2}): on a large map a "
          "roughly 75 m path takes NavFn about 146 ms and Smac 2D A* about 243 ms.", "",
          "The node's resident memory on a 2000 × 2000 map (`python -m bench.map_memory`) is in docs/RELIABILITY.md, "
          "\"Maps\": about 1.13 GiB after the preparation and after 20 plans (1160 and 1163 MiB, "
          "2026-12-22 12:55).", ""]
    return "\n".join(L)


def before_after(res: dict, before: dict) -> list[str]:
    """Rows comparing the headline figures of this run with an earlier run of this script (``--before``)."""
    A, B = res["summary"], before["summary"]
    rows = []

    def get(summ, *keys):
        v = summ
        for k in keys:
            v = v.get(k) if isinstance(v, dict) else None
        return v

    def row(name, keys, d=4, kinds=("all",)):
        for kind in kinds:
            b, a = get(B, kind, *keys), get(A, kind, *keys)
            if a is None and b is None:
                continue
            label = name if kind == "all" else f"{kind}: {name}"
            rows.append(f"| {label} | {_f(b, d)} | {_f(a, d)} |")

    qa, qb = A["all"]["queries"], B["all"]["queries"]
    rows.append(f"| answered and certified collision-free | {B['all']['ours']['free']}/{qb} | "
                f"{A['all']['ours']['free']}/{qa} |")
    rows.append(f"| false claims | {B['all']['ours']['false_claims']} | {A['all']['ours']['false_claims']} |")
    for stat in ("median", "p90", "max"):
        row(f"length ratio {stat}", ("ours", "length_ratio", stat))
    row("clearance median, m", ("ours", "clearance", "median"), 3)
    row("first plan median, ms", ("ours", "first_ms", "median"), 0)
    row("later plan median, ms", ("ours", "later_ms", "median"), 1)
    row("baseline (8-neighbour Dijkstra) median, ms (load check)", ("baseline", "ms", "median"), 1)
    for stat in ("median", "p90"):
        row(f"first plan / baseline {stat}", ("ours", "first_over_baseline", stat), 2)
    for stat in ("median", "p90"):
        row(f"later plan / baseline {stat}", ("ours", "later_over_baseline", stat), 3)
    big = ("warehouse_large",)
    row("first plan median, ms", ("ours", "first_ms", "median"), 0, big)
    for k in ("decompose", "guard", "field", "graph"):
        row(f"prepare: {k} median, ms", ("ours", "prepare_stages", k, "median"), 0, big)
    row("later plan median, ms", ("ours", "later_ms", "median"), 1, big)
    row("later plan p90, ms", ("ours", "later_ms", "p90"), 1, big)
    for k in ("search", "refine", "verify"):
        row(f"later: {k} median, ms", ("ours", "stages", k, "median"), 1, big)
    row("baseline median, ms", ("baseline", "ms", "median"), 0, big)
    discs = lambda r: next((mp["n_discs"] for mp in r["maps"] if mp["kind"] == "warehouse_large"), None)
    rows.append(f"| warehouse_large: discs | {discs(before)} | {discs(res)} |")
    return ["| figure | before | after |", "|---|--:|--:|"] + rows


def _span_or_none(lines, heading):
    try:
        return section_span(lines, heading)
    except ValueError:
        return None


def update_doc(doc: Path, section: str) -> None:
    """Replace (or append) the SECTION heading's section in ``doc`` (up to the next level-2 heading)."""
    text = doc.read_text() if doc.is_file() else ""
    lines = text.splitlines()
    try:
        try:
            a, b = section_span(lines, SECTION)
        except ValueError:
            a, b = next(span for old in OLD_SECTIONS for span in [_span_or_none(lines, old)] if span)
        lines[a:b] = section.rstrip().splitlines() + ([""] if b < len(lines) else [])
        new = "\n".join(lines) + "\n"
    except (ValueError, StopIteration):
        new = text.rstrip() + "\n\n" + section.rstrip() + "\n"
    doc.write_text(new)
