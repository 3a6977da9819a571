"""The sections of docs/RESULTS.md for issue 10: start and goal anywhere, maps of any size, many discs.

Tables of the shipped model on the test splits (``anywhere``, ``rooms``, ``clicks``, ``gaps``, ``traps``) in
both modes against the issue's targets; the seed spread of the ``default`` and the literal ``paper``
recipes; the leave-one-out ablation of issue 10's levers. Every function takes evaluations and returns
Markdown lines.
"""
from __future__ import annotations

import math

from .results_sections import MODES, fe, fr

TEST_SUITES = ("anywhere", "rooms", "clicks", "gaps", "traps")
TARGET_SUITES = ("anywhere", "rooms", "clicks")
PAPER_SUITES = ("paper", "stress", "random")
# issue 10's targets (shipped model, default options)
METRIC_MIN = {"anywhere": 1.0, "clicks": 1.0, "rooms": 0.99}
RATIO_MAX = {"median_length_ratio": 1.01, "p90_length_ratio": 1.04, "max_length_ratio": 1.2}
EMPTY_MAX = 1.005
ABLATION_LABELS = {
    "default": "default recipe (every lever)",
    "abl_absfeat": "− invariant features (the paper's absolute positions and goal offsets)",
    "abl_onescene": "− a distribution of scenes (the paper's training scene only)",
    "abl_nofree": "− near-identity supervision away from the discs",
    "abl_goalabs": "− the bounded goal term (the paper's: absolute reach, obstacles see the goal)",
    "abl_softplus": "− the log-amplitude barrier (the paper's softplus amplitude, h_max = 20)",
    "paper": "the paper's recipe, literally (one scene, absolute features, ratio loss)",
}


def _s(ev: dict, suite: str, mode: str) -> dict | None:
    got = ev.get("suites", {}).get(suite, {}).get(mode)
    return got["summary"] if got else None


def suite_checks(ev: dict) -> list[tuple[str, bool]]:
    """Every target of issue 10 for one evaluation: (label, met)."""
    out = []
    for suite in TARGET_SUITES:
        g, m = _s(ev, suite, "guarded"), _s(ev, suite, "metric")
        if g is None or m is None:
            return [("missing suites", False)]
        out.append((f"{suite}: guarded 100%", g["success"] == g["feasible"]))
        out.append((f"{suite}: metric only ≥ {METRIC_MIN[suite]:.0%}", m["success"] >= METRIC_MIN[suite] * m["feasible"]))
        for key, limit in RATIO_MAX.items():
            out.append((f"{suite}: {key.replace('_', ' ')} ≤ {limit}", (g.get(key) or math.inf) <= limit))
        if g.get("max_empty_length_ratio") is not None:
            out.append((f"{suite}: empty map ≤ {EMPTY_MAX}", g["max_empty_length_ratio"] <= EMPTY_MAX))
    for suite in (*TARGET_SUITES, *PAPER_SUITES):
        g = _s(ev, suite, "guarded")
        if g is not None:
            out.append((f"{suite}: separation ≥ 1e3 on every deep crossing",
                        g.get("crossing_deep_sep_ge_1e3", 0) == g.get("crossing_deep_scenes", 0)))
    for suite in PAPER_SUITES:
        g = _s(ev, suite, "guarded")
        if g is not None:
            out.append((f"{suite}: all succeed, median ratio ≤ 1.01 (our own check on the paper's suites, not issue 10's)",
                        g["success"] == g["feasible"] and (g["median_length_ratio"] or 9) <= 1.01))
    return out


def section_targets(ev: dict) -> list[str]:
    """The shipped model against every target, and the suites in both modes."""
    lines = ["| suite | mode | success | median / p90 / max length ratio | empty map max | deep crossings with "
             "separation ≥ 1e3 (min separation) | median plan time |", "|---|---|---|---|---|---|---|"]
    for suite in (*TEST_SUITES, *PAPER_SUITES):
        for mode in MODES:
            s = _s(ev, suite, mode)
            if s is None:
                continue
            lines.append(f"| {suite} | {mode} | {s['success']}/{s['feasible']} | {fr(s['median_length_ratio'])} / "
                         f"{fr(s.get('p90_length_ratio'))} / {fr(s['max_length_ratio'])} | "
                         f"{fr(s.get('max_empty_length_ratio')) if s.get('empty_scenes') else '–'} | "
                         f"{s.get('crossing_deep_sep_ge_1e3', 0)}/{s.get('crossing_deep_scenes', 0)} "
                         f"({fe(s.get('min_crossing_deep_separation'))}) | {s['median_time_ms']:.0f} ms |")
    checks = suite_checks(ev)
    missed = [label for label, ok in checks if not ok]
    lines += ["", f"Checks met by the shipped model (issue 10's targets, plus our own check that the paper's suites "
                  f"still all succeed with a median ratio ≤ 1.01): **{sum(ok for _, ok in checks)} of {len(checks)}**"
              + (f"; missed: {'; '.join(missed)}." if missed else ".")]
    return lines


def _cells(runs_of_group: dict, suite: str) -> str:
    """'g success, m success, med/p90/max' per seed, space-separated."""
    parts = []
    for seed in sorted(runs_of_group):
        g, m = _s(runs_of_group[seed], suite, "guarded"), _s(runs_of_group[seed], suite, "metric")
        if g is None:
            parts.append("–")
            continue
        parts.append(f"{g['success']}/{m['success']}/{g['feasible']} {fr(g['median_length_ratio'], 3)}/"
                     f"{fr(g.get('p90_length_ratio'), 3)}/{fr(g['max_length_ratio'], 2)} "
                     f"sep {g.get('crossing_deep_sep_ge_1e3', 0)}/{g.get('crossing_deep_scenes', 0)}")
    return "<br>".join(parts)


def section_seeds(runs: dict) -> list[str]:
    """The default and paper recipes, every seed, on every test suite; which seeds meet every target."""
    lines = ["Per seed (one line each): guarded / metric-only successes / feasible scenes, guarded median / p90 / "
             "max length ratio, deep crossings with separation ≥ 1e3.", "",
             "| suite | default recipe, seeds " + ", ".join(map(str, sorted(runs.get("default", {})))) +
             " | paper recipe, seeds " + ", ".join(map(str, sorted(runs.get("paper", {})))) + " |", "|---|---|---|"]
    for suite in (*TEST_SUITES, *PAPER_SUITES):
        lines.append(f"| {suite} | {_cells(runs.get('default', {}), suite)} | {_cells(runs.get('paper', {}), suite)} |")
    lines += ["", "| recipe | seed | targets met | missed |", "|---|---|---|---|"]
    for group in ("default", "paper"):
        for seed in sorted(runs.get(group, {})):
            checks = suite_checks(runs[group][seed])
            missed = [label for label, ok in checks if not ok]
            lines.append(f"| {group} | {seed} | {sum(ok for _, ok in checks)}/{len(checks)} | "
                         f"{'; '.join(missed) if missed else 'none'} |")
    return lines


def section_ablation(runs: dict) -> list[str]:
    """Leave-one-out: the default recipe without one lever at a time (seeds 1 and 2), on the test suites."""
    lines = ["Each row removes one lever from the default recipe (seeds 1, 2; the default and paper rows show the "
             "same seeds). Cells: metric-only success / feasible, guarded median / p90 / max length ratio, deep "
             "crossings with separation ≥ 1e3; seeds on separate lines.", "",
             "| recipe | " + " | ".join(TEST_SUITES) + " | paper |", "|---|" + "---|" * (len(TEST_SUITES) + 1)]
    for group, label in ABLATION_LABELS.items():
        if group not in runs:
            continue
        sub = {s: ev for s, ev in runs[group].items() if s in (1, 2)}
        row = []
        for suite in (*TEST_SUITES, "paper"):
            parts = []
            for seed in sorted(sub):
                g, m = _s(sub[seed], suite, "guarded"), _s(sub[seed], suite, "metric")
                parts.append("–" if g is None else
                             f"{m['success']}/{m['feasible']} {fr(g['median_length_ratio'], 3)}/"
                             f"{fr(g.get('p90_length_ratio'), 3)}/{fr(g['max_length_ratio'], 2)} "
                             f"s{g.get('crossing_deep_sep_ge_1e3', 0)}/{g.get('crossing_deep_scenes', 0)}")
            row.append("<br>".join(parts))
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    return lines
