"""A campaign's report from its ``campaign.json``: the success rate by parameter bin
(``success_by_bin.md``), robustness maps (``push_map.png``: success over push impulse ×
direction, polar; ``map_<a>_<b>.png``: success over two sampled parameters) and each metric's
distribution (``metrics_distribution.png``). Rates are over the runs that finished (errors
and crashes are counted apart). ``python -m sims.campaign_report DIR`` redraws them.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

BINS = 5
#: polar map: direction sectors and impulse rings
SECTORS, RINGS = 12, 6


def _done(data) -> list:
    return [r for r in data["runs"] if r["status"] == "done"]


def _varied(data) -> list[str]:
    return [k for k, (lo, hi) in data["spec"]["sample"].items() if hi > lo]


def success_by_bin(data, bins: int = BINS) -> dict:
    """{parameter: [{lo, hi, runs, successes, rate}]} over equal-width bins of its range."""
    runs = _done(data)
    out = {}
    for name in _varied(data):
        lo, hi = data["spec"]["sample"][name]
        edges = np.linspace(lo, hi, bins + 1)
        x = np.array([r["params"][name] for r in runs])
        ok = np.array([r["success"] for r in runs], dtype=bool)
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1) if len(x) else np.zeros(0, int)
        rows = []
        for b in range(bins):
            m = idx == b
            rows.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "runs": int(m.sum()),
                         "successes": int(ok[m].sum()), "rate": float(ok[m].mean()) if m.any() else None})
        out[name] = rows
    return out


def table_markdown(data, table: dict) -> str:
    s = data["summary"]
    lines = [f"# Campaign: {data['spec']['behaviour']} {' '.join(data['spec']['behaviour_args'])}", "",
             f"Success: {data['success_criterion']}.", "",
             f"{s['successes']} / {s['runs_done']} finished runs succeeded"
             + (f" ({100 * s['success_rate']:.1f} %)" if s["success_rate"] is not None else "")
             + f"; {s['runs_error']} raised, {s['runs_crashed']} crashed, of {s['runs_planned']} planned.", ""]
    for name, rows in table.items():
        lines += [f"## {name}", "", "| bin | runs | successes | rate |", "|---|---|---|---|"]
        for r in rows:
            rate = f"{100 * r['rate']:.0f} %" if r["rate"] is not None else "—"
            lines.append(f"| {r['lo']:.4g} – {r['hi']:.4g} | {r['runs']} | {r['successes']} | {rate} |")
        lines.append("")
    return "\n".join(lines)


def _drawn_push(run) -> dict | None:
    """The run's one random push as the plant drew it (``--random-pushes 1:IMAX``), or None."""
    p = (run.get("metrics") or {}).get("perturbations") or {}
    drawn = p.get("random_pushes_drawn") or []
    return drawn[0] if len(drawn) == 1 else None


def _push_points(data):
    """(runs, direction °, impulse N·s, impulse range) of the campaign's pushes: the sampled
    ``push-direction`` × ``push-impulse`` or, when the runs' pushes are drawn inside each run
    (one ``--random-pushes`` push per run), the drawn ones; None when neither varies."""
    done = _done(data)
    if "push-direction" in _varied(data):
        runs = [r for r in done if "push-impulse" in r["params"] and "push-direction" in r["params"]]
        if runs:
            lo, hi = data["spec"]["sample"]["push-impulse"]
            return (runs, [r["params"]["push-direction"] for r in runs], [r["params"]["push-impulse"] for r in runs],
                    (lo, hi))
    runs = [r for r in done if _drawn_push(r) is not None]
    if len(runs) < 2:
        return None
    hi = max(r["metrics"]["perturbations"]["random_pushes"]["impulse_max"] for r in runs)
    return (runs, [_drawn_push(r)["direction_deg"] for r in runs], [_drawn_push(r)["impulse_ns"] for r in runs],
            (0.0, float(hi)))


def push_map(data) -> dict | None:
    """Per direction sector: the largest impulse survived and the smallest that failed."""
    pts = _push_points(data)
    if pts is None:
        return None
    runs, dirs, imps, _ = pts
    width = 360.0 / SECTORS
    sectors = []
    for s in range(SECTORS):
        a, b = s * width, (s + 1) * width
        inside = [(r, i) for r, d, i in zip(runs, dirs, imps) if a <= d % 360.0 < b]
        ok = [i for r, i in inside if r["success"]]
        bad = [i for r, i in inside if not r["success"]]
        sectors.append({"direction_deg": [a, b], "runs": len(inside), "largest_survived_ns": max(ok, default=None),
                        "smallest_failed_ns": min(bad, default=None)})
    return {"sectors": sectors}


def plot_push_map(data, path: Path) -> bool:
    pts = _push_points(data)
    if pts is None:
        return False
    runs, dirs, imps, (lo, hi) = pts
    th = np.radians(dirs)
    imp = np.array(imps, dtype=float)
    ok = np.array([r["success"] for r in runs], dtype=bool)
    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="polar")
    te = np.linspace(0, 2 * np.pi, SECTORS + 1)
    re = np.linspace(lo, hi, RINGS + 1)
    rate = np.full((RINGS, SECTORS), np.nan)
    si = np.clip((th % (2 * np.pi)) // (2 * np.pi / SECTORS), 0, SECTORS - 1).astype(int)
    ri = np.clip(np.searchsorted(re, imp, side="right") - 1, 0, RINGS - 1)
    for i in range(RINGS):
        for j in range(SECTORS):
            m = (ri == i) & (si == j)
            if m.any():
                rate[i, j] = ok[m].mean()
    mesh = ax.pcolormesh(te, re, np.ma.masked_invalid(rate), cmap="RdYlGn", vmin=0, vmax=1, alpha=0.55, shading="flat")
    ax.scatter(th[ok], imp[ok], s=14, c="tab:green", edgecolors="k", linewidths=0.3, label="success")
    ax.scatter(th[~ok], imp[~ok], s=18, c="tab:red", marker="x", label="failure")
    ax.set_ylim(lo, hi)
    ax.set_title(f"{data['spec']['behaviour']}: success over push direction (° from +x) × impulse (N·s)\n"
                 f"{len(runs)} runs, {ok.sum()} successes", fontsize=9)
    fig.colorbar(mesh, ax=ax, shrink=0.7, pad=0.1, label="success rate in the cell")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.12), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def heatmap_pairs(data) -> list[tuple[str, str]]:
    names = _varied(data)
    pairs = [p for p in itertools.combinations(names, 2) if set(p) != {"push-impulse", "push-direction"}]
    return pairs[:3]


def plot_heatmap(data, a: str, b: str, path: Path, bins: int = BINS) -> None:
    runs = _done(data)
    x = np.array([r["params"][a] for r in runs])
    y = np.array([r["params"][b] for r in runs])
    ok = np.array([r["success"] for r in runs], dtype=bool)
    (xa, xb), (ya, yb) = data["spec"]["sample"][a], data["spec"]["sample"][b]
    xe, ye = np.linspace(xa, xb, bins + 1), np.linspace(ya, yb, bins + 1)
    n, _, _ = np.histogram2d(x, y, bins=[xe, ye])
    s, _, _ = np.histogram2d(x[ok], y[ok], bins=[xe, ye])
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n > 0, s / np.maximum(n, 1), np.nan)
    fig, ax = plt.subplots(figsize=(6, 4.8))
    im = ax.pcolormesh(xe, ye, np.ma.masked_invalid(rate.T), cmap="RdYlGn", vmin=0, vmax=1)
    for i in range(bins):
        for j in range(bins):
            if n[i, j]:
                ax.text(0.5 * (xe[i] + xe[i + 1]), 0.5 * (ye[j] + ye[j + 1]), f"{int(s[i, j])}/{int(n[i, j])}",
                        ha="center", va="center", fontsize=7)
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.set_title(f"{data['spec']['behaviour']}: success rate (successes / runs per cell)", fontsize=9)
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scalar_metrics(runs) -> dict[str, np.ndarray]:
    """Every numeric metric (top level, and the medians/p95 of timing dicts) present in all
    finished runs, as arrays; booleans and the perturbation records left out."""
    keys = None
    flat = []
    for r in runs:
        f = {}
        for k, v in r["metrics"].items():
            if isinstance(v, bool) or k == "perturbations":
                continue
            if isinstance(v, (int, float)) and v is not None and math.isfinite(v):
                f[k] = float(v)
            elif isinstance(v, dict):
                for kk in ("median", "p95"):
                    if isinstance(v.get(kk), (int, float)) and not isinstance(v.get(kk), bool):
                        f[f"{k}.{kk}"] = float(v[kk])
        flat.append(f)
        keys = set(f) if keys is None else keys & set(f)
    return {k: np.array([f[k] for f in flat]) for k in sorted(keys or ())}


def plot_metrics(data, path: Path) -> list[str]:
    runs = _done(data)
    mets = {k: v for k, v in scalar_metrics(runs).items() if np.ptp(v) > 0 or len(v) == 1}
    if not mets:
        return []
    ok = np.array([r["success"] for r in runs], dtype=bool)
    n = len(mets)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for ax, (k, v) in zip(axes.flat, mets.items()):
        edges = np.histogram_bin_edges(v, bins=min(20, max(5, len(v) // 2)))
        ax.hist([v[ok], v[~ok]], bins=edges, stacked=True, color=["tab:green", "tab:red"], label=["success", "failure"])
        ax.set_title(k, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{data['spec']['behaviour']}: distribution of each metric over {len(runs)} runs", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return list(mets)


def write_reports(data, out) -> dict:
    """Write the table and the pictures into ``out``; returns what goes into the summary."""
    out = Path(out)
    table = success_by_bin(data)
    (out / "success_by_bin.md").write_text(table_markdown(data, table))
    written = ["success_by_bin.md"]
    summary = {"success_by_bin": table}
    pm = push_map(data)
    if pm is not None:
        summary["push_map"] = pm
    if plot_push_map(data, out / "push_map.png"):
        written.append("push_map.png")
    for a, b in heatmap_pairs(data):
        name = f"map_{a}_{b}.png"
        plot_heatmap(data, a, b, out / name)
        written.append(name)
    if _done(data) and plot_metrics(data, out / "metrics_distribution.png"):
        written.append("metrics_distribution.png")
    summary["outputs"] = written
    return summary


if __name__ == "__main__":
    d = Path(sys.argv[1])
    camp = json.loads((d / "campaign.json").read_text())
    print(json.dumps(write_reports(camp, d)["outputs"]))
