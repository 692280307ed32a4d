#!/usr/bin/env python3
"""Measure, from the outputs of an electromechanical run, every number the paper reports in
§5.1 and §5.2, and print the side-by-side table of docs/paper-comparison.md.

    cargo run --release -- run --out results      # the default scenario
    python3 scripts/paper_comparison.py results

    # the docs-drift check: every row of docs/paper-comparison.md's first two tables that a
    # run of this length determines must read as this run gives it (exit 1 otherwise)
    python3 scripts/paper_comparison.py --check docs/paper-comparison.md results

    # the same numbers at several resolutions (coarse to fine), with the relative change
    # between the two finest and, with three levels, the observed order and the GCI of the
    # finest (Celik et al. 2008): how far the comparison is from converged
    gastrosim converge --in space --out conv
    python3 scripts/paper_comparison.py conv/space-0 conv/space-1 conv/space-2

Standard library only. Reads summary.json, regions_time.csv and probes.csv. The inflated
state of §5.1 is the t = 0 row of regions_time.csv (the start of the coupled phase).
"""
import csv
import json
import math
import os
import sys


def load(out):
    s = json.load(open(os.path.join(out, "summary.json")))
    rows = {}
    with open(os.path.join(out, "regions_time.csv")) as f:
        for r in csv.DictReader(f):
            t = round(float(r["t (s)"]), 6)
            rows.setdefault(t, {}).setdefault(r["region"], {})[r["field"]] = (
                float(r["min"]),
                float(r["mean"]),
                float(r["max"]),
            )
    probes = {}
    with open(os.path.join(out, "probes.csv")) as f:
        rd = csv.reader(f)
        head = next(rd)
        cols = [[] for _ in head]
        for line in rd:
            for c, v in enumerate(line):
                cols[c].append(float(v) if v else math.nan)
        probes = dict(zip(head, cols))
    return s, rows, probes


def regions_matching(stats, *words):
    return {r: v for r, v in stats.items() if r != "(all)" and all(w in r for w in words)}


def extreme(stats, field, which, *words):
    """(value, region) of the max (which=2) or min (which=0) of `field` over the matching regions."""
    best = None
    for r, v in regions_matching(stats, *words).items():
        if field in v:
            x = v[field][which]
            if best is None or (x > best[0] if which == 2 else x < best[0]):
                best = (x, r)
    return best if best else (math.nan, "-")


def mean_of(stats, field, *words):
    vals = [v[field][1] for v in regions_matching(stats, *words).values() if field in v]
    return sum(vals) / len(vals) if vals else math.nan


def nearest(rows, t):
    return rows[min(rows, key=lambda k: abs(k - t))]


def main(out):
    s, rows, probes = load(out)
    t0 = rows[min(rows)]
    c = s.get("coupling") or {}
    env = {
        r: {f: (v["min"], v["mean"], v["max"]) for f, v in m.items()}
        for r, m in c.get("regions_over_run", {}).items()
    }
    rest = t0["(all)"]["phi_c"][1]
    lines = []

    def row(section, quantity, paper, ours, where, note):
        lines.append((section, quantity, paper, ours, where, note))

    f = lambda x, n=3: "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{n}f}"

    # §5.1
    v, r = extreme(t0, "lambda_l", 2)
    row("5.1", "max λ_l", "1.35 (cardio-fundal, greater curvature)", f(v), r, "")
    v, r = extreme(t0, "lambda_l", 2, "fundus")
    row("5.1", "max λ_l in the fundus", "1.35", f(v), r, "")
    row("5.1", "fundus: mean λ_l, λ_c", "1.35, 1.04", f"{f(mean_of(t0, 'lambda_l', 'fundus'))}, {f(mean_of(t0, 'lambda_c', 'fundus'))}", "fundus-*", "")
    row("5.1", "body, lesser curvature: mean λ_l, λ_c", "1.01, 1.24", f"{f(mean_of(t0, 'lambda_l', 'body-lesser'))}, {f(mean_of(t0, 'lambda_c', 'body-lesser'))}", "body-lesser-*", "")
    row("5.1", "cardia: mean λ_l, λ_c", "1.01, 1.24", f"{f(mean_of(t0, 'lambda_l', 'cardia'))}, {f(mean_of(t0, 'lambda_c', 'cardia'))}", "cardia-*", "")
    row("5.1", "antrum, greater curvature: mean λ_l, λ_c", "0.5, 1.16", f"{f(mean_of(t0, 'lambda_l', 'antrum-greater'))}, {f(mean_of(t0, 'lambda_c', 'antrum-greater'))}", "antrum-greater-*", "")
    v, r = extreme(t0, "lambda_c", 0, "cardia")
    v2, r2 = extreme(t0, "lambda_c", 0, "pylorus")
    row("5.1", "min λ_c in cardia / pylorus (\"negative circumferential deformation\")", "< 1", f"{f(v)} / {f(v2)}", f"{r} / {r2}", "")
    v, r = extreme(t0, "T_l", 2, "fundus")
    v2, r2 = extreme(t0, "T_l", 2, "body")
    row("5.1", "max T_l in fundus / body (mN/cm)", "9.3", f"{f(v, 1)} / {f(v2, 1)}", f"{r} / {r2}", "")
    row("5.1", "mean T_c in fundus / body (mN/cm)", "14.5", f"{f(mean_of(t0, 'T_c', 'fundus'), 1)} / {f(mean_of(t0, 'T_c', 'body'), 1)}", "fundus-*, body-*", "")
    v, r = extreme(t0, "T_c", 2)
    row("5.1", "max T_c (mN/cm)", "34.7 (body, lesser curvature)", f(v, 1), r, "")
    row("5.1", "antrum: mean T_l, T_c (mN/cm)", "4.1, 14.5", f"{f(mean_of(t0, 'T_l', 'antrum'), 1)}, {f(mean_of(t0, 'T_c', 'antrum'), 1)}", "antrum-*", "")
    row("5.1", "pylorus: mean T_c, T_l (mN/cm)", "0, 3.0", f"{f(mean_of(t0, 'T_c', 'pylorus'), 1)}, {f(mean_of(t0, 'T_l', 'pylorus'), 1)}", "pylorus-*", "")
    row("5.1", "cardia: mean T_c, T_l (mN/cm)", "0, 3.0", f"{f(mean_of(t0, 'T_c', 'cardia'), 1)}, {f(mean_of(t0, 'T_l', 'cardia'), 1)}", "cardia-*", "")
    wr = {r: v["wrinkled"][1] for r, v in t0.items() if r != "(all)" and "wrinkled" in v}
    top = sorted(wr.items(), key=lambda kv: -kv[1])[:3]
    row("5.1", "most wrinkled regions (area fraction)", "cardia, pylorus", ", ".join(f"{r} {v:.2f}" for r, v in top), "", "")

    # §5.2
    pm = probes.get("pacemaker.phi_c (mV)")
    if pm:
        row("5.2", "depolarisation at the pacemaker, φ_c max − rest (mV)", "65–70", f(max(pm) - rest, 1), "pacemaker probe", "")
    by_t = s.get("electro", {}).get("activated_area_by_time", {})
    ts = by_t.get("t_s", [])

    def area_at(layer, t):
        vals = by_t.get(layer, [])
        k = min(range(len(ts)), key=lambda i: abs(ts[i] - t)) if ts else None
        return vals[k] if k is not None and k < len(vals) else math.nan

    def time_to(layer, frac):
        for t, v in zip(ts, by_t.get(layer, [])):
            if v >= frac:
                return t
        return math.nan

    act = {l: area_at(l, ts[-1]) for l in ("circular", "longitudinal")} if ts else {}
    row("5.2", "activated area fraction at 0.8 s, circular / longitudinal", "≈ 0.5 (circular); a narrow anterior zone (longitudinal)", f"{area_at('circular', 0.8):.3f} / {area_at('longitudinal', 0.8):.3f}", "whole surface", "")
    row("5.2", "activated area fraction at the end, circular / longitudinal", "—", f"{act.get('circular', math.nan):.3f} / {act.get('longitudinal', math.nan):.3f}", "whole surface", "")
    row("5.2", "time for the circular wave to cover half of the surface (s)", "≈ 0.8", f(time_to('circular', 0.5), 1), "whole surface", "")
    v, r = extreme(env, "phi_l", 2, "pylorus")
    row("5.2", "max φ_l − rest in the pylorus over the run (mV)", "25.2", f(v - rest, 2), r, "")
    v, r = extreme(env, "phi_c", 2, "cardia")
    v2, r2 = extreme(env, "phi_c", 2, "pylorus")
    row("5.2", "max φ_c − rest in cardia / pylorus (mV)", "63.3", f"{f(v - rest, 2)} / {f(v2 - rest, 2)}", f"{r} / {r2}", "")
    t56 = nearest(rows, 5.6)
    row("5.2", "surface mean φ_l − rest, φ_c − rest at 5.6 s (mV)", "3.7, 7.5", f"{f(t56['(all)']['phi_l'][1] - rest, 3)}, {f(t56['(all)']['phi_c'][1] - rest, 3)}", "(all)", "")
    for layer, paper_fb, paper_ca in [("Ta_l", "6.1", "3.0–3.6"), ("Ta_c", "7.4", "3.7–4.4")]:
        v, r = extreme(env, layer, 2, "fundus")
        v2, r2 = extreme(env, layer, 2, "body")
        row("5.2", f"max {layer} over the run in fundus / body (mN/cm)", paper_fb, f"{f(v, 2)} / {f(v2, 2)}", f"{r} / {r2}", "")
        v, r = extreme(env, layer, 2, "cardia")
        v2, r2 = extreme(env, layer, 2, "antrum")
        row("5.2", f"max {layer} over the run in cardia / antrum (mN/cm)", paper_ca, f"{f(v, 2)} / {f(v2, 2)}", f"{r} / {r2}", "")
    v, r = extreme(t56, "Ta_l", 2)
    row("5.2", "max T^a_l at 5.6 s (mN/cm)", "7.9 (body)", f(v, 2), r, "")
    v, r = extreme(t56, "Ta_c", 2)
    row("5.2", "max T^a_c at 5.6 s (mN/cm)", "10.5 (body, lesser curvature)", f(v, 2), r, "")

    # Qualitative claims (docs/paper-notes.md §6)
    q = []
    tc, tl = t0["(all)"]["T_c"][2], t0["(all)"]["T_l"][2]
    q.append(f"| circular forces exceed longitudinal ones | max T_c = {tc:.1f} vs max T_l = {tl:.1f} mN/cm (inflated); surface means {t0['(all)']['T_c'][1]:.1f} vs {t0['(all)']['T_l'][1]:.1f} | {'holds' if tc > tl else 'does not hold'} |")
    rank = sorted(((v["T_c"][2], r) for r, v in t0.items() if r != "(all)" and "T_c" in v), reverse=True)[:4]
    q.append("| the lesser-curvature body and the cardia–fundus are the most stressed | largest max T_c: " + ", ".join(f"{r} {v:.1f}" for v, r in rank) + " | see the ranking |")
    c8, l8 = area_at("circular", 0.8), area_at("longitudinal", 0.8)
    spread = max(act.values() or [0]) >= 0.01
    q.append(f"| the circular-layer wave spreads faster than the longitudinal one | activated area at 0.8 s: {c8:.3f} (c) vs {l8:.3f} (l); at the end {act.get('circular', math.nan):.3f} vs {act.get('longitudinal', math.nan):.3f} | {'not testable: no spreading' if not spread else ('holds' if c8 > l8 else 'does not hold')} |")
    q.append("| compression / wrinkles in cardia and pylorus | most wrinkled: " + ", ".join(f"{r} {v:.2f}" for r, v in top) + " | see the list |")

    return lines, q, f"run: {s['scenario']}, status {s['status']}, t = {s['t_end_s']} s, grid {s['grid']}, rest φ = {rest:.2f} mV", s["grid"]


def numbers(text):
    """The numbers in a cell ("1.315", "62.19 / 65.80", "0.547 / 0.329")."""
    return [v for v, _ in numbers_with_resolution(text)]


def numbers_with_resolution(text):
    """The numbers in a cell with the unit of their last printed digit."""
    out = []
    for tok in text.replace(",", " ").replace("/", " ").split():
        try:
            v = float(tok)
        except ValueError:
            continue
        digits = len(tok.split(".")[1]) if "." in tok else 0
        out.append((v, 10.0 ** -digits))
    return out


def change(coarse, fine):
    """Largest relative change (%) between the numbers of two cells, or "—"."""
    a, b = numbers(coarse), numbers(fine)
    if not a or len(a) != len(b):
        return "—"
    worst = 0.0
    for x, y in zip(a, b):
        scale = max(abs(x), abs(y))
        if scale > 0:
            worst = max(worst, abs(y - x) / scale)
    return f"{100 * worst:.1f} %"


def celik(h, phi, formal=2.0):
    """Observed order and fine-grid GCI (%) of three solutions, fine to coarse, written again
    here as an independent check of `gastrosim converge`: Celik et al. (2008) for the order,
    and the GCI with the order bounded by the formal one (Roy 2005: Fs = 1.25 and p = p_f
    within 10 % of p_f, otherwise Fs = 3 and p = min(max(p, 0.5), p_f)). Returns
    (behaviour, p, gci) with behaviour "monotone", "oscillatory", "diverging" or
    "converged"."""
    (h1, h2, h3), (f1, f2, f3) = h, phi
    r21, r32 = h2 / h1, h3 / h2
    e21, e32 = f2 - f1, f3 - f2
    scale = max(abs(f1), abs(f2), abs(f3))
    if abs(e21) <= 1e-12 * max(scale, 1e-300):
        return "converged", None, 0.0
    if abs(e32) <= 1e-12 * max(scale, 1e-300) or abs(e21 / e32) >= 1:
        return "diverging", None, None
    sgn = 1.0 if e32 / e21 > 0 else -1.0
    p = abs(math.log(abs(e32 / e21))) / math.log(r21)
    for _ in range(200):
        q = math.log((r21 ** p - sgn) / (r32 ** p - sgn))
        p_new = abs(math.log(abs(e32 / e21)) + q) / math.log(r21)
        if abs(p_new - p) < 1e-12:
            p = p_new
            break
        p = p_new
    behaviour = "monotone" if sgn > 0 else "oscillatory"
    if f1 == 0:
        return behaviour, p, None
    if abs(p - formal) <= 0.1 * formal:
        pg, fs = formal, 1.25
    else:
        pg, fs = min(max(p, 0.5), formal), 3.0
    return behaviour, p, fs * abs(e21 / f1) / (r21 ** pg - 1) * 100


def refinement(cells, h):
    """The worst GCI (%) over the numbers of a row's cells at three levels, with its order.
    A number whose three values differ by at most one unit of the last printed digit is
    converged to the printed digits."""
    nums = [numbers_with_resolution(c) for c in cells]
    if not nums[0] or any(len(n) != len(nums[0]) for n in nums):
        return "—", "—"
    worst = None
    for k in range(len(nums[0])):
        phi = [nums[2][k][0], nums[1][k][0], nums[0][k][0]]  # fine to coarse
        res = max(n[k][1] for n in nums)
        if max(phi) - min(phi) <= res * 1.0000001:
            b, p, g = "to the printed digits", None, 0.0
        else:
            b, p, g = celik([h[2], h[1], h[0]], phi)
        if g is None:
            return b, "—"
        if worst is None or g > worst[2]:
            worst = (b, p, g)
    b, p, g = worst
    order = "—" if p is None else f"{p:.2f}"
    if b == "to the printed digits":
        return "≈ 0 (to the printed digits)", order
    return f"{g:.1f} % ({b})", order


def needs_s(section, quantity):
    """The simulated time (s) a row needs: the inflated state (§5.1, the claims on it) needs
    none, the rows at 0.8 s need 0.8 s, the rows over the run, at its end or at 5.6 s the
    whole default run (infinite here: only a run as long as the documented one checks
    them)."""
    if section == "5.1" or quantity.startswith(("circular forces exceed", "the lesser-curvature body", "compression / wrinkles")):
        return 0.0
    if "at 0.8 s" in quantity or quantity.startswith("time for the circular wave to cover half"):
        return 0.8
    return math.inf


def check(doc_path, out):
    """The docs-drift check: each row of the doc's side-by-side and claims tables that the run
    `out` determines (its length covers the row's `needs_s`; the documented default run is
    6 s) must be in the doc exactly as this run writes it. Prints what differs; returns the
    number of differing rows."""
    summary = json.load(open(os.path.join(out, "summary.json")))
    if summary["status"] != "complete":
        print(f"{out}: the run is {summary['status']}, not complete: nothing to check against")
        return 1
    lines, q, _, _ = main(out)
    t_end = summary["t_end_s"]
    t_doc = 6.0
    doc = open(doc_path).read().splitlines()
    bad, checked, skipped = 0, 0, 0
    rows = [(r[0], r[1], "| " + " | ".join(r) + " |") for r in lines]
    rows += [("claim", line.split(" | ")[0].lstrip("| "), line) for line in q]
    for section, quantity, line in rows:
        need = needs_s(section if section != "claim" else "", quantity)
        if need > t_end + 1e-9 and not t_end >= t_doc - 1e-6:
            skipped += 1
            continue
        checked += 1
        if line in doc:
            continue
        bad += 1
        key = f"| {section} | {quantity} |" if section != "claim" else f"| {quantity} |"
        found = [d for d in doc if d.startswith(key)]
        print(f"drift: {doc_path} says\n  {found[0] if found else '(no such row)'}\nthe run ({out}, t = {t_end} s) gives\n  {line}")
    print(f"{checked} rows checked against {out} (t = {t_end} s), {skipped} need a longer run, {bad} differ")
    return bad


def cli(outs):
    if outs and outs[0] == "--check":
        if len(outs) != 3:
            sys.exit("usage: paper_comparison.py --check DOC RUN")
        sys.exit(1 if check(outs[1], outs[2]) else 0)
    runs = [main(o) for o in outs]
    if len(runs) == 1:
        lines, q, foot, _ = runs[0]
        print("| § | quantity | paper | gastrosim | region | note |")
        print("|---|---|---|---|---|---|")
        for r in lines:
            print("| " + " | ".join(r) + " |")
        print()
        print("| claim | measured | verdict |")
        print("|---|---|---|")
        print("\n".join(q))
        print()
        print(foot)
        return
    grids = [f"{g[0]} × {g[1]}" for *_, g in runs]
    h = [1.0 / math.sqrt(g[0] * g[1]) for *_, g in runs]
    three = len(runs) == 3
    extra = " GCI, finest (worst number) | order |" if three else ""
    print("| § | quantity | paper | " + " | ".join(grids) + " | change, last two |" + extra + " region (finest) |")
    print("|---|---|---|" + "---|" * len(runs) + "---|" + ("---|---|" if three else "") + "---|")
    for k, r in enumerate(runs[-1][0]):
        cells = [run[0][k][3] for run in runs]
        est = " | ".join(refinement(cells, h)) + " |" if three else ""
        print(f"| {r[0]} | {r[1]} | {r[2]} | " + " | ".join(cells) + f" | {change(cells[-2], cells[-1])} | {est} {r[4]} |")
    print()
    for *_, foot, _ in runs:
        print(foot)


if __name__ == "__main__":
    cli(sys.argv[1:] or ["results"])
