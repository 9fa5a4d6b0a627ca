"""What a campaign shows: success per fault kind, recovery, strategies, safety, coverage."""
from __future__ import annotations

import statistics
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class CampaignSummary:
    runs: int
    successes: int
    violations: int
    per_fault: dict[str, dict[str, Any]]
    coverage: dict[str, dict[str, Any]]  # node name -> {"runs": n, "statuses": [...]}
    strategies_defined: list[str]
    strategies_used: dict[str, int] = field(default_factory=dict)

    @property
    def strategies_never_used(self) -> list[str]:
        return [s for s in self.strategies_defined if s not in self.strategies_used]

    def lines(self) -> list[str]:
        """The printed summary; it ends with the runs, success and safety lines."""
        out = ["fault kind            runs  fired  success (fired)  not fired  recover_s (median)  strategies"]
        for kind, row in sorted(self.per_fault.items()):
            rec = "-" if row["recover_s"] is None else f"{row['recover_s']:.0f}"
            strategies = ", ".join(f"{k} x{v}" for k, v in sorted(row["strategies"].items())) or "-"
            out.append(f"{kind:<20} {row['runs']:>5}  {row['fired']:>5}  {row['successes']:>7}/{row['fired']:<7}  "
                       f"{row['runs'] - row['fired']:>9}  {rec:>18}  {strategies}")
        unfired = [(kind, row["not_fired"]) for kind, row in sorted(self.per_fault.items()) if row["not_fired"]]
        if unfired:
            out.append("faults that never fired (the run ended first; not counted as handled): "
                       + "; ".join(f"{kind} in run(s) {', '.join(map(str, runs))}" for kind, runs in unfired))
        out.append("")
        never_ran = sorted(name for name, row in self.coverage.items() if not row["statuses"])
        out.append(f"tree coverage: {len(self.coverage) - len(never_ran)} of {len(self.coverage)} nodes ran in "
                   "some run (per node, with its statuses: campaign.html)"
                   + (f"; never ran: {len(never_ran)}" if never_ran else ""))
        for name in never_ran[:COVERAGE_LISTED]:
            out.append(f"  never ran: {name}")
        if len(never_ran) > COVERAGE_LISTED:
            out.append(f"  ... and {len(never_ran) - COVERAGE_LISTED} more (campaign.html)")
        never = self.strategies_never_used
        out.append(f"strategies never exercised: {', '.join(never) if never else 'none'}")
        out.append(f"runs: {self.runs}")
        out.append(f"success: {self.successes}/{self.runs}")
        out.append(f"safety violations: {self.violations}")
        return out


#: the nodes that never ran that the printed summary names (the rest are in campaign.html)
COVERAGE_LISTED = 10


def summarise(results: list[dict[str, Any]], strategies_defined: list[str]) -> CampaignSummary:
    per_fault: dict[str, dict[str, Any]] = {}
    by_kind: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in sorted(results, key=lambda r: r["index"]):
        by_kind[r["fault_kind"]].append(r)
    for kind, all_rows in by_kind.items():
        # success per fault kind counts only the runs in which the fault fired
        rows = [r for r in all_rows if r.get("fault_fired", True)]
        recover = [r["recover_s"] for r in rows if r["recover_s"] is not None]
        per_fault[kind] = {
            "runs": len(all_rows), "fired": len(rows), "successes": sum(r["success"] for r in rows),
            "success_rate": sum(r["success"] for r in rows) / len(rows) if rows else None,
            "not_fired": [r["index"] for r in all_rows if not r.get("fault_fired", True)],
            "recover_s": statistics.median(recover) if recover else None,
            "strategies": dict(Counter(s for r in rows for s in r["strategies"])),
            "violations": sum(len(r["violations"]) for r in rows),
        }
    coverage: dict[str, dict[str, Any]] = {}
    for r in results:
        for name, statuses in r["coverage"].items():
            row = coverage.setdefault(name, {"runs": 0, "statuses": set()})
            row["statuses"].update(s for s in statuses if s != "INVALID")
            row["runs"] += bool(statuses)
    for row in coverage.values():
        row["statuses"] = sorted(row["statuses"])
    used = Counter(s for r in results for s in set(r["strategies"]))
    return CampaignSummary(len(results), sum(r["success"] for r in results),
                           sum(len(r["violations"]) for r in results), per_fault, coverage,
                           strategies_defined, dict(used))


def write_campaign_report(summary: CampaignSummary, out_dir: Path, title: str,
                          runs: list[dict[str, Any]] | None = None) -> list[Path]:
    """success.png (success rate per fault kind) and campaign.html (tables + the plot; ``runs``:
    one row per run, with the command that runs it again)."""
    import base64
    from html import escape

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from nkauto.report import render_value

    kinds = sorted(summary.per_fault)
    fig = Figure(figsize=(max(5.0, 0.8 * len(kinds) + 2), 3.6), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    rates = [100 * (summary.per_fault[k]["success_rate"] or 0.0) for k in kinds]
    fired = [summary.per_fault[k]["fired"] for k in kinds]
    ax.bar(kinds, rates, color=["#9e9e9e" if n == 0 else "#2e7d32" if r >= 90 else "#f9a825" if r >= 50
                                else "#c62828" for r, n in zip(rates, fired)])
    for i, n in enumerate(fired):
        ax.annotate("never fired" if n == 0 else f"{n} fired", (i, 2), ha="center", fontsize=7, rotation=90)
    ax.set_ylabel("success over fired faults [%]")
    ax.set_ylim(0, 105)
    ax.set_title(f"{title}: success per fault kind ({summary.runs} runs)")
    ax.tick_params(axis="x", rotation=30)
    fig.tight_layout()
    png = out_dir / "success.png"
    fig.savefig(png)
    uri = "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")
    body = {"runs": summary.runs, "success": f"{summary.successes}/{summary.runs}",
            "safety violations": summary.violations, "per fault kind": summary.per_fault,
            "strategies used (runs)": summary.strategies_used,
            "strategies never exercised": summary.strategies_never_used,
            "tree coverage": summary.coverage}
    if runs:
        body["runs (each one again on its own: its rerun command)"] = runs
    html = out_dir / "campaign.html"
    html.write_text("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
                    f"<title>{escape(title)}</title><style>body{{font-family:sans-serif;margin:2em}}"
                    "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;"
                    "text-align:left;vertical-align:top}</style></head><body>"
                    f"<h1>Campaign: {escape(title)}</h1><img alt='success per fault kind' src='{uri}'>"
                    f"{render_value(body)}</body></html>\n")
    return [png, html]
