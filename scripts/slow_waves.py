#!/usr/bin/env python3
"""Print the table of docs/slow-waves.md from the outputs of a slow-wave run: gastrosim's
measured values beside the human reference data, region by region.

    gastrosim run --scenario slow-waves --out slow-waves
    python3 scripts/slow_waves.py slow-waves

    # two or more runs (e.g. 128² and 256²): one column per run, and the relative change
    # between the last two
    python3 scripts/slow_waves.py slow-waves sw-256

    # the docs-drift check: every gastrosim value in the table of DOC must read as RUN gives
    # it (exit 1 otherwise)
    python3 scripts/slow_waves.py --check docs/slow-waves.md slow-waves

    # band by band (the dysrhythmia table): frequency, speed, and the fraction of the greater
    # curvature along which the wave runs towards the cardia
    python3 scripts/slow_waves.py --bands slow-waves slow-waves-ectopic slow-waves-block \
        slow-waves-depletion

    # the electrode arrays of each run: amplitude, cycle, speed and direction of the waves
    python3 scripts/slow_waves.py --arrays slow-waves slow-waves-ectopic slow-waves-block \
        slow-waves-depletion

Standard library only. Reads summary.json → electro.slow_waves (docs/model.md, "Repeated
activations: frequency and conduction-speed maps"): area-weighted medians (10–90 % ranges)
over each band of the ICC layer, and one wave along the greater curvature; and
electro.electrodes (docs/model.md, "Extracellular potentials"): per electrode array the median
amplitude over its electrodes (10–90 % range), the cycle, and the speed and direction of the
waves fitted over it.
"""
import json
import os
import sys

def array(name, key):
    """A quantity of electrode array NAME (summary.json → electro.electrodes)."""
    def get(e):
        v = e["electrodes"][name][key]
        if isinstance(v, list):
            return {"p10": v[0], "median": v[1], "p90": v[2]}
        return v
    return get


def icc(get):
    return lambda e: get(e["slow_waves"][LAYER])


# (row label, human value, source, how to read it from summary.json → electro)
ROWS = [
    ("frequency, whole stomach (cycles/min)", "2.83 ± 0.35", "O'Grady et al. 2010",
     icc(lambda w: w["all"]["frequency_cpm"])),
    ("frequency, corpus (cycles/min)", "2.83 ± 0.35", "O'Grady et al. 2010",
     icc(lambda w: w["by_band"]["body"]["frequency_cpm"])),
    ("frequency, antrum (cycles/min)", "2.83 ± 0.35", "O'Grady et al. 2010",
     icc(lambda w: w["by_band"]["antrum"]["frequency_cpm"])),
    ("speed, corpus (mm/s)", "3.0", "O'Grady et al. 2010",
     icc(lambda w: w["by_band"]["body"]["speed_mm_per_s"])),
    ("speed, antrum (mm/s)", "5.9", "O'Grady et al. 2010",
     icc(lambda w: w["by_band"]["antrum"]["speed_mm_per_s"])),
    ("speed, fundus (mm/s)", "(quiescent in most subjects)", "O'Grady et al. 2010",
     icc(lambda w: w["by_band"]["fundus"]["speed_mm_per_s"])),
    ("speed, pylorus (mm/s)", "3.3 → 7.5 over the terminal 28 mm", "Berry et al. 2016",
     icc(lambda w: w["by_band"]["pylorus"]["speed_mm_per_s"])),
    ("wave origin on the greater curvature (cm from the cardia)",
     "mid to upper corpus", "O'Grady et al. 2010",
     icc(lambda w: w["greater_curvature"]["origin_cm"])),
    ("travel of one wave along the greater curvature (s)", "—", "",
     icc(lambda w: w["greater_curvature"]["travel_s"])),
    ("simultaneous wavefronts", "3–4", "O'Grady et al. 2010",
     icc(lambda w: w["greater_curvature"]["wavefronts"])),
    ("extracellular amplitude, pacemaker region (mV)", "0.57", "O'Grady et al. 2010",
     array("pacemaker", "amplitude_mv")),
    ("extracellular amplitude, corpus (mV)", "0.25", "O'Grady et al. 2010",
     array("corpus", "amplitude_mv")),
    ("extracellular amplitude, antrum (mV)", "0.52", "O'Grady et al. 2010",
     array("antrum", "amplitude_mv")),
    ("speed over the corpus array (mm/s)", "3.0", "O'Grady et al. 2010",
     array("corpus", "speed_mm_per_s")),
    ("speed over the antrum array (mm/s)", "5.9", "O'Grady et al. 2010",
     array("antrum", "speed_mm_per_s")),
    ("cycle from the antrum's electrograms (s)", "21.2 (60 / 2.83)", "O'Grady et al. 2010",
     array("antrum", "period_s")),
]

LAYER = "icc"


def electro_of(run):
    s = json.load(open(os.path.join(run, "summary.json")))
    return s["electro"]


def layer_of(run):
    return electro_of(run)["slow_waves"][LAYER]


def arrays(runs):
    """Per run and electrode array: amplitude, cycle, speed and direction of the waves."""
    lines = ["| run | array | amplitude (mV) | cycle (s) | speed (mm/s) | direction (deg) | cycles |",
             "|---|---|---|---|---|---|---|"]
    for r in runs:
        for name, a in electro_of(r).get("electrodes", {}).items():
            amp = a["amplitude_mv"]
            f = lambda v, d=2: "—" if v is None else f"{v:.{d}f}"
            lines.append(
                f"| `{os.path.basename(os.path.normpath(r))}` | {name} | "
                + ("—" if amp is None else f"{amp[1]:.2f} ({amp[0]:.2f}–{amp[2]:.2f})")
                + f" | {f(a['period_s'], 1)} | {f(a['speed_mm_per_s'], 1)} | "
                f"{f(a['direction_deg'], 0)} | {a['cycles']} |")
    return "\n".join(lines)


def fmt(v):
    if isinstance(v, dict):
        return f"{v['median']:.2f} ({v['p10']:.2f}–{v['p90']:.2f})"
    return f"{v:.2f}"


def central(v):
    return v["median"] if isinstance(v, dict) else v


def table(runs):
    layers = [electro_of(r) for r in runs]
    head = "| quantity | human | source | " + " | ".join(
        f"gastrosim `{os.path.basename(os.path.normpath(r))}`" for r in runs)
    if len(runs) > 1:
        head += " | change of the last |"
    else:
        head += " |"
    lines = [head, "|" + "---|" * (3 + len(runs) + (len(runs) > 1))]
    for label, human, source, get in ROWS:
        vals = [get(w) for w in layers]
        row = f"| {label} | {human} | {source} | " + " | ".join(fmt(v) for v in vals) + " |"
        if len(runs) > 1:
            a, b = central(vals[-2]), central(vals[-1])
            row += f" {100 * (b - a) / a:+.1f} % |"
        lines.append(row)
    return "\n".join(lines)


BANDS = ["cardia", "fundus", "body", "antrum", "pylorus"]


def bands(runs):
    """Per band and run: frequency and speed medians, retrograde fraction on the curvature."""
    lines = ["| band | " + " | ".join(
        f"`{os.path.basename(os.path.normpath(r))}`: cycles/min, mm/s, retrograde" for r in runs) + " |",
        "|" + "---|" * (1 + len(runs))]
    layers = [layer_of(r) for r in runs]
    for b in BANDS:
        cells = []
        for w in layers:
            r = w["by_band"].get(b, {})
            f, v = r.get("frequency_cpm"), r.get("speed_mm_per_s")
            g = w.get("greater_curvature") or {}
            back = g.get("retrograde", {}).get(b)
            cells.append(", ".join([
                "—" if f is None else f"{f['median']:.2f} ({f['p10']:.2f}–{f['p90']:.2f})",
                "—" if v is None else f"{v['median']:.2f}",
                "—" if back is None else f"{100 * back:.0f} %",
            ]))
        lines.append(f"| {b} | " + " | ".join(cells) + " |")
    acts = " | ".join(f"{w['activations'][0]}–{w['activations'][1]}" for w in layers)
    lines.append(f"| activations per node | {acts} |")
    origin = " | ".join(
        "—" if not w.get("greater_curvature") else f"{w['greater_curvature']['origin_cm']:.2f} cm"
        for w in layers)
    lines.append(f"| wave origin on the greater curvature | {origin} |")
    return "\n".join(lines)


def check(doc, run):
    """The rows of DOC's table (between the markers), in order, must be those RUN gives, and
    RUN must be a complete run of the `slow-waves` scenario."""
    summary = json.load(open(os.path.join(run, "summary.json")))
    bad = 0
    if summary.get("status") != "complete" or summary.get("scenario") != "slow-waves":
        print(f"{run}: status {summary.get('status')}, scenario {summary.get('scenario')}: "
              "not a complete run of slow-waves")
        bad += 1
    text = open(doc).read()
    start = text.index("<!-- slow-waves table -->")
    end = text.index("<!-- end slow-waves table -->")
    cells = lambda line: [c.strip() for c in line.strip().strip("|").split("|")][:4]
    want = [cells(l) for l in table([run]).splitlines()[2:]]
    have = [cells(l) for l in text[start:end].splitlines()
            if l.startswith("| ") and "---" not in l][1:]
    for k in range(max(len(want), len(have))):
        w = want[k] if k < len(want) else ["(no row)"]
        h = have[k] if k < len(have) else ["(no row)"]
        if w != h:
            print(f"row {k + 1} differs:\n  doc: {' | '.join(h)}\n  run: {' | '.join(w)}")
            bad += 1
    print(f"{len(want) - min(bad, len(want))} of {len(want)} rows as the run gives them")
    return bad == 0


def main(argv):
    if len(argv) >= 1 and argv[0] == "--check":
        if len(argv) != 3:
            print(__doc__)
            return 2
        return 0 if check(argv[1], argv[2]) else 1
    if not argv:
        print(__doc__)
        return 2
    if argv[0] == "--bands":
        print(bands(argv[1:]))
        return 0
    if argv[0] == "--arrays":
        print(arrays(argv[1:]))
        return 0
    print(table(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
