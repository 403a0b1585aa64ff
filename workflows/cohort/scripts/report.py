"""The cohort's summary (median and spread per label and pipeline), metric plots and HTML page,
from OUT/metrics.csv and OUT/failures.txt (as `medxr batch-collect` writes them).

Usage: report.py OUT PIPELINE
"""

import csv
import html
import os
import statistics
import sys

out, pipeline = sys.argv[1], sys.argv[2]
with open(os.path.join(out, "metrics.csv"), newline="") as f:
    rows = list(csv.DictReader(f))
with open(os.path.join(out, "failures.txt")) as f:
    failures = [line.strip() for line in f if line.strip()]

METRICS = ["dice", "a_vox", "a_total", "hausdorff_mm", "hd95_mm", "mean_mm", "mesh_ml"]
labels = sorted({r["label"] for r in rows}, key=int)
summary = []
for label in labels:
    these = [r for r in rows if r["label"] == label]
    for metric in METRICS:
        values = sorted(float(r[metric]) for r in these)
        q = statistics.quantiles(values, n=4) if len(values) > 1 else [values[0]] * 3
        summary.append({
            "pipeline": pipeline, "label": label, "metric": metric, "cases": len(values),
            "median": statistics.median(values), "q1": q[0], "q3": q[2],
            "min": values[0], "max": values[-1],
        })
with open(os.path.join(out, "summary.csv"), "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=list(summary[0]) if summary else ["pipeline"])
    writer.writeheader()
    writer.writerows(summary)

plots = []
try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(os.path.join(out, "plots"), exist_ok=True)
    for metric in METRICS:
        fig, ax = plt.subplots(figsize=(4, 3), dpi=100)
        ax.boxplot([[float(r[metric]) for r in rows if r["label"] == l] for l in labels],
                   tick_labels=[f"label {l}" for l in labels])
        ax.set_title(f"{metric} ({pipeline}, {len({r['case'] for r in rows})} cases)")
        fig.tight_layout()
        name = f"plots/{metric}.png"
        fig.savefig(os.path.join(out, name))
        plt.close(fig)
        plots.append(name)
except ImportError:
    print("report.py: matplotlib is not installed: no plots", file=sys.stderr)

cells = lambda r, keys: "".join(f"<td>{html.escape(str(r[k]) if not isinstance(r[k], float) else f'{r[k]:.4g}')}</td>" for k in keys)
page = ["<!doctype html><meta charset=utf-8><title>medxr cohort</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}</style>",
        f"<h1>Cohort: {len({r['case'] for r in rows})} cases meshed, {len(failures)} failed</h1>",
        f"<p>Pipeline {html.escape(pipeline)}; rows in <a href=metrics.csv>metrics.csv</a>, "
        "summary in <a href=summary.csv>summary.csv</a>.</p>",
        "<h2>Summary</h2><table><tr>" + "".join(f"<th>{k}</th>" for k in (summary[0] if summary else [])) + "</tr>"]
page += [f"<tr>{cells(s, list(s))}</tr>" for s in summary]
page.append("</table><h2>Distributions</h2>")
page += [f"<img src='{p}' alt='{p}'>" for p in plots]
page.append("<h2>Failures</h2><ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in failures) + "</ul>")
with open(os.path.join(out, "index.html"), "w") as f:
    f.write("\n".join(page))
print(f"report.py: {len(summary)} summary rows, {len(plots)} plots, {len(failures)} failures")
