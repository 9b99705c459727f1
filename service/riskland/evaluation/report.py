"""What `riskland trials` writes: `results.csv` (a row per trial), `summary.json` (means per
scene and configuration, with a Wilson 95% interval for Success), `table.md` (the paper's
Table 1 layout, best in bold, and what the labels put under each failed landing) and
`report.html` (one page that works offline)."""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from riskland.emulation.scene import Scene
from riskland.evaluation.examples import ExampleLanding

# Table 1's columns: (key in summary, heading, better when higher, format)
COLUMNS = (
    ("success_pct", "Succ %", True, "{:.0f}"),
    ("risk_pct", "Risk %", False, "{:.1f}"),
    ("proximity_m", "Prox m", True, "{:.2f}"),
    ("w1_pct", "W1 %", False, "{:.0f}"),
    ("w2_pct", "W2 %", False, "{:.0f}"),
    ("iou", "IoU", True, "{:.2f}"),
    ("time_s", "Time s", False, "{:.1f}"),
)
PAPER_DC_SUCCESS_PCT, PAPER_DC_TIME_S = (90, 100), (15, 17)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a proportion, in percent."""
    if n == 0:
        return (0.0, 100.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (round(100 * max(centre - half, 0.0), 1), round(100 * min(centre + half, 1.0), 1))


def _mean(values: list) -> float | None:
    kept = [float(v) for v in values if v is not None]
    return round(float(np.mean(kept)), 3) if kept else None


def summarize(rows: list[dict]) -> dict[str, dict[str, dict[str, object]]]:
    """{scene: {config: {metric: mean}}}; rates in percent. Touchdown metrics average the
    landings; Success counts a trial that never landed as a failure."""
    out: dict[str, dict[str, dict[str, object]]] = {}
    for row in rows:
        out.setdefault(str(row["scene"]), {}).setdefault(str(row["config"]), {"rows": []})["rows"].append(row)  # type: ignore[union-attr]
    for configs in out.values():
        for config, data in configs.items():
            group: list[dict] = data.pop("rows")  # type: ignore[assignment]
            n, wins = len(group), sum(bool(r["success"]) for r in group)
            landed = [r for r in group if r["landed"]]
            causes = Counter(r["nearest_hazard"] for r in landed if not r["success"] and r.get("nearest_hazard"))
            configs[config] = {
                "trials": n,
                "landed": len(landed),
                "success_pct": round(100 * wins / n, 1),
                "success_ci95_pct": wilson_interval(wins, n),
                "risk_pct": _mean([r["risk_pct"] for r in landed]),
                "proximity_m": _mean([r["proximity_m"] for r in landed]),
                "w1_pct": _mean([100.0 * bool(r["w1"]) for r in landed]),
                "w2_pct": _mean([100.0 * bool(r["w2"]) for r in landed]),
                "iou": _mean([r["iou"] for r in group]),
                "time_s": _mean([r["time_s"] for r in landed]),
                "worst_time_s": max((r["time_s"] for r in landed if r["time_s"] is not None), default=None),
                "search_s": _mean([r["search_s"] for r in landed]),
                "descend_s": _mean([r["descend_s"] for r in landed]),
                "search_timeout_pct": _mean([100.0 * (r["search_timeouts"] > 0) for r in group]),
                "no_safe_spot_pct": _mean([100.0 * (r.get("no_safe_spot", 0) > 0) for r in group]),
                "failed_on": dict(causes.most_common()),  # failed landings by their nearest hazard (the labels' class)
                "wall_s": round(sum(r["wall_s"] for r in group), 1),
            }
    return out


def table_markdown(summary: dict[str, dict[str, dict[str, object]]], judged_by: dict[str, str]) -> str:
    """Table 1's layout; `judged_by` names each scene's truth."""
    truths = sorted(set(judged_by.values()))
    header = f"Judged by: {truths[0]}." if len(truths) == 1 else "Judged by: " + "; ".join(f"{s}: {t}" for s, t in judged_by.items()) + "."
    lines = [header, "", "| scene | config | " + " | ".join(c[1] for c in COLUMNS) + " | Failed on |", "|---|---|" + "---|" * (len(COLUMNS) + 1)]
    for scene, configs in summary.items():
        best = {}
        for key, _, higher, _ in COLUMNS:
            values = [v[key] for v in configs.values() if v[key] is not None]
            best[key] = (max if higher else min)(values) if values else None  # type: ignore[type-var]
        for config, values in configs.items():
            cells = []
            for key, _, _, fmt in COLUMNS:
                value = values[key]
                text = "—" if value is None else fmt.format(value)
                cells.append(f"**{text}**" if value is not None and value == best[key] and len(configs) > 1 else text)
            causes = ", ".join(f"{name} {n}" for name, n in values["failed_on"].items()) or "—"  # type: ignore[union-attr]
            lines.append(f"| {scene} | {config} | " + " | ".join(cells) + f" | {causes} |")
    return "\n".join(lines) + "\n"


def write_csv(rows: list[dict], path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _png(figure) -> str:  # type: ignore[no-untyped-def]
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(figure)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def _touchdowns_figure(scene: Scene, rows: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = list(dict.fromkeys(r["config"] for r in rows))  # the study's order: SU, SC, DU, DC
    fig, axes = plt.subplots(1, len(configs), figsize=(4.6 * len(configs), 4.4), squeeze=False, layout="constrained")
    image = scene.image_at(0.0)[..., ::-1]
    half_ns, half_ew = (e / 2 for e in scene.extent_m)
    for ax, config in zip(axes[0], configs):
        ax.imshow(image, extent=(-half_ew, half_ew, -half_ns, half_ns))
        for success, colour in ((True, "#2ecc40"), (False, "#ff4136")):
            points = [(r["touchdown_east_m"], r["touchdown_north_m"]) for r in rows if r["config"] == config and r["landed"] and bool(r["success"]) == success]
            if points:
                ax.scatter(*zip(*points), s=30, c=colour, edgecolors="black", linewidths=0.4, label="success" if success else "failure")
        ax.set_title(f"{scene.name}: {config}")
        ax.set_xlabel("east, m")
        ax.set_ylabel("north, m")
        ax.legend(loc="lower right", fontsize=7)
    return _png(fig)


def _histograms_figure(rows: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = (("risk_pct", "Risk %"), ("proximity_m", "Proximity, m"), ("iou", "IoU"), ("time_s", "Time, s"))
    configs = list(dict.fromkeys(r["config"] for r in rows))
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.0 * len(metrics), 3.0), layout="constrained")
    for ax, (key, label) in zip(axes, metrics):
        drawn = False
        for config in configs:
            values = [r[key] for r in rows if r["config"] == config and r[key] is not None]
            if values:
                ax.hist(values, bins=15, alpha=0.5, label=config)
                drawn = True
        ax.set_xlabel(label)
        if drawn:
            ax.legend(fontsize=7)
        else:  # the baseline has no IoU, for one
            ax.text(0.5, 0.5, "none measured", ha="center", va="center", transform=ax.transAxes)
    return _png(fig)


def write_report(
    rows: list[dict], summary: dict, judged_by: dict[str, str], scenes: dict[str, Scene], out_dir: Path, command: str, examples: Sequence[ExampleLanding] = ()
) -> dict[str, Path]:
    """The summary, the table and the page into `out_dir`, beside the `results.csv` that
    `write_csv` wrote there first; the four paths. `judged_by` names each scene's truth;
    `examples` are drawn into the page as image strips."""
    paths = {name: out_dir / name for name in ("results.csv", "summary.json", "table.md", "report.html")}
    paths["summary.json"].write_text(json.dumps({"truth": judged_by, "command": command, "scenes": summary}, indent=2) + "\n", encoding="utf-8")
    table = table_markdown(summary, judged_by)
    paths["table.md"].write_text(table, encoding="utf-8")
    body = [f"<h1>riskland trials</h1><p><code>{html.escape(command)}</code></p>", _table_html(table)]
    body.append(f"<p>The paper's DC success: {PAPER_DC_SUCCESS_PCT[0]}–{PAPER_DC_SUCCESS_PCT[1]}%, its DC time {PAPER_DC_TIME_S[0]}–{PAPER_DC_TIME_S[1]} s.</p>")
    for name, scene in scenes.items():
        scene_rows = [r for r in rows if r["scene"] == name]
        body.append(f"<h2>{html.escape(name)}: touchdowns</h2><img src='{_touchdowns_figure(scene, scene_rows)}'>")
    body.append(f"<h2>Metrics</h2><img src='{_histograms_figure(rows)}'>")
    if examples:
        first = next(iter(scenes))
        body.append(f"<h2>{html.escape(first)}: one landing per configuration</h2>")
        body.append("<p>The camera's view, a moment a second apart from trigger to touchdown: risk tinted, the chosen spot (blue), p̄ (green) and τ around the point below (yellow).</p>")
        for example in examples:
            body.append(f"<h3>{html.escape(_example_caption(example, rows, first))}</h3><img src='{_jpeg(example.strip)}'>")
    page = "<!doctype html><meta charset='utf-8'><title>riskland trials</title><style>body{font-family:sans-serif;max-width:1400px;margin:2em auto}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}img{max-width:100%}</style>"
    paths["report.html"].write_text(page + "\n".join(body) + "\n", encoding="utf-8")
    return paths


def _jpeg(image) -> str:  # type: ignore[no-untyped-def]
    import cv2

    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    return "data:image/jpeg;base64," + base64.b64encode(data.tobytes()).decode()


def _example_caption(example: ExampleLanding, rows: list[dict], scene: str) -> str:
    row = next((r for r in rows if r["scene"] == scene and r["config"] == example.config and r["trial"] == example.trial), None)
    if row is None or not row["landed"]:
        return f"{example.config}, trial {example.trial}: did not land"
    verdict = "a success" if row["success"] else "a failure"
    return f"{example.config}, trial {example.trial}: {verdict}, down in {row['time_s']} s from {row['start_altitude_m']} m"


def _table_html(markdown: str) -> str:
    lines = [line for line in markdown.splitlines() if line.startswith("|") and not line.startswith("|---")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{_bold(c)}</td>" for c in row) + "</tr>" for row in rows[1:])
    return f"<table><tr>{head}</tr>{body}</table>"


def _bold(cell: str) -> str:
    return f"<b>{html.escape(cell[2:-2])}</b>" if cell.startswith("**") else html.escape(cell)
