#!/usr/bin/env python3
"""docs/performance.md's measured tables, rendered from benchmarks/results/*.json.

    .venv/bin/python tools/perf/render_performance.py            # rewrite the tables in place
    .venv/bin/python tools/perf/render_performance.py --check    # exit 1 if they are stale

Every measured figure of the performance page lives in a result file that a benchmark
wrote (benchmarks/column.py, benchmarks/scaling.py, tools/perf/lockstep.py), together with
the machine, the commit and the load it was measured at. The page itself is prose; the
figures appear in it only between markers

    <!-- BEGIN GENERATED: column -->
    ...
    <!-- END GENERATED: column -->

which this script rewrites from the files, so that a figure and its circumstances cannot
drift apart and nobody types a number in by hand. The blocks are ``column`` (ms/step by
phase and thread count, upstream's ratio), ``targets``, ``stages`` (each stage at one and
two threads), ``scaling`` and ``lockstep``. tests/toolkit/test_performance_doc.py fails
when the page is not what this script renders from the files in the repository.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
PAGE = ROOT / "docs" / "performance.md"

BLOCK = re.compile(r"(<!-- BEGIN GENERATED: (\w+) -->\n)(.*?)(<!-- END GENERATED: \2 -->)", re.S)


def _load(pattern: str) -> list[tuple[str, dict]]:
    return [(p.name, json.loads(p.read_text())) for p in sorted(RESULTS.glob(pattern))]


def _f(x, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _load_text(load) -> str:
    return "/".join(f"{x:g}" for x in load)


def _provenance(name: str, d: dict) -> str:
    m, g = d.get("machine", {}), d.get("git", {})
    commit = g.get("commit", "?") + (" with modified solver sources" if g.get("solver_sources_modified") else "")
    lanes = d.get("peclet_simd")
    parts = [f"`benchmarks/results/{name}`: commit {commit}"]
    if lanes:
        parts.append(f"{lanes} lanes")
    parts.append(f"{m.get('cpu_model', '?')}, {m.get('nproc', '?')} cores")
    if "load_start" in d:
        parts.append(f"load {_load_text(d['load_start'])} at the start, {_load_text(d['load_end'])} at the end")
    text = "; ".join(parts)
    return text + (f". Note: {d['note']}" if d.get("note") else "") + "."


def _missing(what: str, command: str) -> str:
    return f"No {what} result file in benchmarks/results yet: `{command}` writes one.\n"


def column_block() -> str:
    files = _load("*-column.json")
    if not files:
        return _missing("column", ".venv/bin/python benchmarks/column.py")
    out = []
    for name, d in files:
        out.append(_provenance(name, d) + f" {d['grains']} grains"
                   + ("" if d.get("page_scene") else " (not the page's scene)") + ".\n")
        out.append("| phase | threads | ms/step, median of repeats (min..max) | in the solver | outside it "
                   "| upstream ms/step | upstream / peclet | other processes, cores |")
        out.append("|---|---|---|---|---|---|---|---|")
        for key, s in d["summary"].items():
            phase, threads = key.split("/")
            up = s.get("upstream") or {}
            out.append(f"| {phase} | {threads} | {_f(s['ms_per_step'])} ({_f(s['ms_min'])}..{_f(s['ms_max'])}) "
                       f"| {_f(s['solver_ms'])} | {_f(s['outside_solver_ms'])} | {_f(up.get('ms_per_step'))} "
                       f"| {_f(s.get('upstream_over_peclet'), 1)} | {_f(s.get('other_cores'))} |")
        derived = d.get("derived", {})
        ratios = [f"{k.split('_')[0]} {v:.2f}" for k, v in derived.items() if k.endswith("_1t_over_2t")]
        if ratios:
            out.append(f"\nOne thread's step over two threads': {', '.join(ratios)}.")
        if "page_steps_seconds" in derived:
            out.append(f"The page's settling and stirring steps at these rates: "
                       f"{derived['page_steps_seconds']:.0f} s of stepping.")
        out.append("")
    return "\n".join(out)


def targets_block() -> str:
    rows = [(t, ok, name) for name, d in _load("*-column.json")
            for t, ok in d.get("derived", {}).get("targets", {}).items()]
    if not rows:
        return _missing("column", ".venv/bin/python benchmarks/column.py --upstream PYTHON")
    out = ["| target | measured | result file |", "|---|---|---|"]
    out += [f"| {t} | {'met' if ok else '**not met**'} | `{name}` |" for t, ok, name in rows]
    return "\n".join(out) + "\n"


def stages_block() -> str:
    out = []
    for name, d in _load("*-column.json"):
        s = d["summary"]
        phases = [p for p in ("stir", "settle") if f"{p}/1" in s and f"{p}/2" in s]
        if not phases:
            continue
        head = "| stage |" + "".join(f" {p}, 1 thread | 2 threads | 1 / 2 |" for p in phases)
        out += [f"From `benchmarks/results/{name}`, ms/step (medians of the repeats):\n", head,
                "|---|" + "---|---|---|" * len(phases)]
        first = s[f"{phases[0]}/1"]["stages_ms"]
        for stage in sorted(first, key=lambda k: -first[k]) + ["solver"]:
            cells = []
            for p in phases:
                one, two = s[f"{p}/1"], s[f"{p}/2"]
                a = one["solver_ms"] if stage == "solver" else one["stages_ms"].get(stage)
                b = two["solver_ms"] if stage == "solver" else two["stages_ms"].get(stage)
                ratio = a / b if a is not None and b else None
                cells.append(f" {_f(a, 3)} | {_f(b, 3)} | {_f(ratio)} |")
            label = "**solver**" if stage == "solver" else stage.replace("_", " ")
            out.append(f"| {label} |" + "".join(cells))
        out.append("")
    return "\n".join(out) if out else _missing("column", ".venv/bin/python benchmarks/column.py")


def scaling_block() -> str:
    files = _load("*-scaling.json")
    if not files:
        return _missing("scaling", ".venv/bin/python benchmarks/scaling.py")
    out = []
    for name, d in files:
        out += [_provenance(name, d) + "\n",
                "| scene | threads | grains | ms/step | ns per grain-step | bytes per grain | contacts per grain |",
                "|---|---|---|---|---|---|---|"]
        for p in d["points"]:
            out.append(f"| {p['scene']} | {p['threads']} | {p['n']} | {_f(p['ms_per_step'], 3)} "
                       f"| {_f(p['ns_per_grain_step'], 0)} | {_f(p['bytes_per_grain'], 0)} "
                       f"| {_f(p.get('contacts_per_grain'))} |")
        for key, s in d.get("summary", {}).items():
            out.append(f"\n{key.replace('/', ', ')} threads: the cost per grain-step from 10^4 grains up varies by "
                       f"a factor {s['flatness_max_over_min_n_ge_1e4']:.2f} (largest over smallest); a grain adds "
                       f"{s['bytes_per_grain_slope']:.0f} bytes (the slope of memory against the grain count).")
        out.append("")
    return "\n".join(out)


def lockstep_block() -> str:
    files = _load("*-lockstep-*.json")
    if not files:
        return _missing("lockstep", ".venv/bin/python tools/perf/lockstep.py --upstream PYTHON")
    out = []
    for name, d in files:
        out += [_provenance(name, d) + f" {d['grains']} grains, {d['phase']}.\n",
                "| threads | peclet ms/step | upstream ms/step | upstream / peclet, median of rounds (quartiles) "
                "| rounds | load at the start, at the end |",
                "|---|---|---|---|---|---|"]
        for threads, r in d["threads"].items():
            q = r["ratio_quartiles"]
            out.append(f"| {threads} | {_f(r['peclet_ms'])} | {_f(r['upstream_ms'])} "
                       f"| {_f(r['ratio_median'], 1)} ({_f(q[0], 1)}..{_f(q[1], 1)}) | {r['rounds']} "
                       f"| {_load_text(r['load'][0])}, {_load_text(r['load'][1])} |")
        out.append("")
    return "\n".join(out)


BLOCKS = {"column": column_block, "targets": targets_block, "stages": stages_block,
          "scaling": scaling_block, "lockstep": lockstep_block}


def render(text: str) -> str:
    """``text`` with every generated block rewritten from the result files."""
    seen = set()

    def fill(m: re.Match) -> str:
        name = m.group(2)
        if name not in BLOCKS:
            raise SystemExit(f"{PAGE}: unknown generated block {name!r} (known: {', '.join(BLOCKS)})")
        seen.add(name)
        return m.group(1) + BLOCKS[name]() + m.group(4)

    out = BLOCK.sub(fill, text)
    if seen != set(BLOCKS):
        raise SystemExit(f"{PAGE} lacks the generated block(s) {', '.join(sorted(set(BLOCKS) - seen))}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report whether the page is current")
    args = ap.parse_args(argv)
    text = PAGE.read_text()
    new = render(text)
    if args.check:
        if new != text:
            print(f"{PAGE} is not current with benchmarks/results: run tools/perf/render_performance.py")
            return 1
        return 0
    if new != text:
        PAGE.write_text(new)
        print(f"rewrote the generated tables of {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
