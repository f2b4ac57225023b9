"""paper_figures/STABILITY.md: the summary dataset as Markdown tables, one per group of cases.

Kept apart from :mod:`.record` so that an edit of the report's layout reruns no case."""
from __future__ import annotations

from .record import dataset_to_records


def _md(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def render_markdown(ds, source="results/stability/summary.nc") -> str:
    recs = dataset_to_records(ds)
    n_pass = sum(r.passed for r in recs)
    lines = ["# Numerical stability suite", "",
             f"Generated from `{source}` by `scripts/render_stability.py` "
             f"(git {ds.attrs.get('git_commit', '?')}, {ds.attrs.get('created', '?')}). "
             f"**{n_pass} of {len(recs)} cases show their expected behaviour.**", "",
             "Each case runs in its own process under a wall-clock guard: a hang is killed and reported, never waited "
             "for. Guard counts: TC = collisions made elastic by the collapse guard (t_c), stick = plate collisions "
             "raised to v_stick, plate_fix = particles found below the plate (must be 0).", ""]
    for group, title in (("engine", "Engine"), ("theory", "Theory"), ("input", "Bad input")):
        rows = [r for r in recs if r.group == group]
        if not rows:
            continue
        lines += [f"## {title}", "",
                  "| case | level | expected behaviour | what happened | result | conservation | overlap | guards | "
                  "time [s] (wall / CPU) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append("| " + " | ".join(_md(x) for x in (
                f"`{r.case}`", r.level, r.expected, r.outcome, "**pass**" if r.passed else "**FAIL**",
                r.conservation, r.overlap, r.guards, f"{r.wall_s:.1f} / {r.cpu_s:.1f}")) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"
