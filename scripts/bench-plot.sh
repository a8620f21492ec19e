#!/usr/bin/env bash
# Turns the benchmark results into BENCHMARKS.md's tables (between its `<!-- results:begin -->`
# and `<!-- results:end -->` markers) and the plots in benchmarks/*.png. Reads:
#   $CARGO_TARGET_DIR/criterion (default target/criterion)  host benches (`cargo bench`)
#   target/bench/m4.csv                                      scripts/bench-m4.sh
#   target/bench-train/results.csv                           scripts/bench-train.sh
# Plots use matplotlib from a venv it creates once in target/bench-venv.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/bench-venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import matplotlib' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q matplotlib
fi
mkdir -p benchmarks
"$venv/bin/python" - "${CARGO_TARGET_DIR:-target}/criterion" target/bench/m4.csv target/bench-train/results.csv <<'PY'
import csv, glob, json, os, re, statistics, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.ticker
import matplotlib.pyplot as plt

crit, m4csv, traincsv = sys.argv[1:4]
M = 3

def s_ticks(ax):
    """The benchmarked S values as the only, plain, ticks of a log x axis."""
    ax.set_xticks([20, 100, 500], ["20", "100", "500"])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())

def fmt(v, unit=""):
    if v >= 100: return f"{v:.0f}{unit}"
    if v >= 10: return f"{v:.1f}{unit}"
    return f"{v:.2f}{unit}"

# --- host (criterion): median and median absolute deviation of the per-iteration time
host = {}
for bj in glob.glob(os.path.join(crit, "**", "new", "benchmark.json"), recursive=True):
    b = json.load(open(bj))
    est = json.load(open(os.path.join(os.path.dirname(bj), "estimates.json")))
    med = est["median"]["point_estimate"]
    host[b["full_id"]] = dict(
        median=med, mad=est["median_abs_dev"]["point_estimate"],
        lo=est["median"]["confidence_interval"]["lower_bound"], hi=est["median"]["confidence_interval"]["upper_bound"])

out = []
out.append("### Host: full evaluation (criterion, wall time)\n")
out.append("Median time per evaluation (± median absolute deviation of the samples) and the same per "
           "support vector per class, t / (M·S) with M = 3.\n")
out.append("| scalar | N | S | time per evaluation | ns / SV / class |")
out.append("|---|---|---|---|---|")
evalrows = []
for key, v in host.items():
    m = re.match(r"eval/(f32|f64)/N(\d)/(\d+)$", key)
    if m:
        evalrows.append((m.group(1), int(m.group(2)), int(m.group(3)), v))
evalrows.sort()
for t, n, s, v in evalrows:
    per = v["median"] / (M * s)
    out.append(f"| {t} | {n} | {s} | {fmt(v['median'] / 1000)} µs ± {fmt(v['mad'] / 1000)} | "
               f"**{per:.2f}** ± {v['mad'] / (M * s):.2f} |")
other = [(k, v) for k, v in host.items() if not k.startswith("eval/")]
if other:
    out.append("\n### Host: controller step, parsing, training (criterion)\n")
    out.append("| benchmark | median | ± MAD | 95% CI of the median |")
    out.append("|---|---|---|---|")
    for k, v in sorted(other):
        scale, unit = (1e9, "s") if v["median"] > 1e8 else ((1e3, "µs") if v["median"] > 1e3 else (1, "ns"))
        out.append(f"| `{k}` | {fmt(v['median'] / scale)} {unit} | {fmt(v['mad'] / scale)} {unit} | "
                   f"{fmt(v['lo'] / scale)} – {fmt(v['hi'] / scale)} {unit} |")

if evalrows:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for t in ("f32", "f64"):
        for n in (2, 3):
            pts = [(s, v) for tt, nn, s, v in evalrows if tt == t and nn == n]
            if not pts: continue
            ax.errorbar([p[0] for p in pts], [p[1]["median"] / (M * p[0]) for p in pts],
                        yerr=[p[1]["mad"] / (M * p[0]) for p in pts], marker="o", capsize=3, label=f"{t}, N = {n}")
    ax.axhline(5, color="grey", ls="--", lw=1, label="target (f32): 5 ns")
    ax.set_xscale("log"); ax.set_xlabel("support vectors per class S (M = 3 classes)")
    s_ticks(ax)
    ax.set_ylabel("ns per support vector per class"); ax.set_ylim(bottom=0)
    ax.set_title("Host: full evaluation, median ± MAD (2-core shared VM)")
    ax.legend(); ax.grid(alpha=0.3); fig.tight_layout(); fig.savefig("benchmarks/eval-host.png", dpi=110)

# --- Cortex-M4F (QEMU + qemu-insncount): exact instruction counts
if os.path.exists(m4csv):
    rows = list(csv.DictReader(open(m4csv)))
    ev = [r for r in rows if r["what"] == "eval"]
    out.append("\n### Cortex-M4F (QEMU mps2-an386, executed instructions)\n")
    out.append("Instructions per call over 16 points (median, min – max) and per support vector per class; "
               "the marginal cost is (I(S=500) − I(S=100)) / (400·M).\n")
    out.append("| scalar | N | S | instructions per evaluation | insns / SV / class |")
    out.append("|---|---|---|---|---|")
    for r in ev:
        out.append(f"| {r['scalar']} | {r['n']} | {r['s']} | {float(r['median_insns']):,.0f} "
                   f"({float(r['min_insns']):,.0f} – {float(r['max_insns']):,.0f}) | **{r['insns_per_sv_class']}** |")
    med = {(r["scalar"], r["n"], r["s"]): float(r["median_insns"]) for r in ev}
    marg = []
    for t in ("f32", "f64"):
        for n in ("2", "3"):
            if (t, n, "100") in med and (t, n, "500") in med:
                marg.append(f"{t} N={n}: {(med[(t, n, '500')] - med[(t, n, '100')]) / (400 * M):.1f}")
    out.append("\nMarginal insns / SV / class: " + "; ".join(marg) + ".\n")
    out.append("| controller step and its parts (f32, M = 3, 100 SVs in all, N = 3) | median insns | min – max |")
    out.append("|---|---|---|")
    for r in rows:
        if r["what"] == "step":
            out.append(f"| `Controller::step` (steady state, {r['calls']} steps; first step {float(r['first_call']):,.0f}) | "
                       f"**{float(r['median_insns']):,.0f}** | {float(r['min_insns']):,.0f} – {float(r['max_insns']):,.0f} |")
    names = {"part:fk-jacobian": "FK + Jacobian (`pose_and_jacobian`)", "part:evaluate": "model evaluation (`evaluate_into`)",
             "part:ik": "velocity IK (`ik_step_with_jacobian`: DLS + limits)", "part:sigma-min": "σ_min(J) by the Jacobi eigenvalues of JJᵀ (the IK runs it only when σ_min ≤ ε may hold)",
             "part:sin-cos": "one `trig::sin_cos_f32` (the FK calls it 16 times)", "part:libm-sincosf": "one `libm::sincosf`, which it replaced (computes in f64)", "parse": "`Model::from_bytes`, N = 3, M = 3, S = 100 (10 kB)"}
    for r in rows:
        if r["what"] in names:
            out.append(f"| {names[r['what']]} | {float(r['median_insns']):,.0f} | {float(r['min_insns']):,.0f} – {float(r['max_insns']):,.0f} |")
    out.append("\n| memory | bytes |")
    out.append("|---|---|")
    labels = {"stack:step": "stack high-water mark of `Controller::step` (painted stack)",
              "stack:eval-f32-N3-S100": "stack high-water mark of `evaluate_into` (N = 3, S = 100)",
              "ram:model-f32-N3-M3-S256-K1": "RAM: `Model<f32, 3, 3, 256, 1>` (linear base DS)",
              "ram:model-f32-N3-M3-S256-K4": "RAM: `Model<f32, 3, 3, 256, 4>` (LPV base DS, K = 4)",
              "flash:model-f32-N3-M3-S256-K1": "flash: model file, N = 3, M = 3, S = 256 (header + body + CRC)",
              "max-bytes:model-f32-N3-M3-S256-K1": "`MAX_BYTES` bound of `Model<f32, 3, 3, 256, 1>`",
              "ram:model-f32-N3-M3-S34-K1": "RAM: the controller bench's model `Model<f32, 3, 3, 34, 1>`",
              "ram:controller-M3-S34-K1": "RAM: `Controller` (borrows the model)",
              "ram:model-f32-N3-standard": "RAM: `profile::Standard<f32, 3>` (M = 8, S = 2048, K = 8)",
              "flash:model-f32-N3-M3-S100-K1": "flash: model file, N = 3, M = 3, S = 100"}
    for r in rows:
        if r["what"] in labels:
            out.append(f"| {labels[r['what']]} | {int(float(r['median_insns'])):,} |")
    if ev:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for n in ("2", "3"):
            pts = [(int(r["s"]), float(r["insns_per_sv_class"])) for r in ev if r["scalar"] == "f32" and r["n"] == n]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=f"f32, N = {n}")
        ax.axhline(40, color="grey", ls="--", lw=1, label="target: 40 insns")
        ax.set_xscale("log"); ax.set_ylim(bottom=0); ax.set_xlabel("support vectors per class S (M = 3 classes)")
        s_ticks(ax)
        ax.set_ylabel("instructions per support vector per class")
        ax.set_title("Cortex-M4F (QEMU mps2-an386): full evaluation, f32")
        ax.legend(); ax.grid(alpha=0.3); fig.tight_layout(); fig.savefig("benchmarks/eval-m4.png", dpi=110)

# --- training
if os.path.exists(traincsv):
    rows = list(csv.DictReader(open(traincsv)))
    g = {}
    for r in rows:
        g.setdefault((int(r["points"]), r["solver"]), []).append(r)
    out.append("\n### Training time against points (curved 2-D example, 4 classes, linear base DS)\n")
    out.append("Wall time of `asvm fit` (median of the runs, min – max), peak RSS, support vectors (α + β, all classes).\n")
    out.append("| points | solver | runs | seconds | min – max | peak RSS | SVs |")
    out.append("|---|---|---|---|---|---|---|")
    for (p, s), rs in sorted(g.items()):
        secs = [float(r["seconds"]) for r in rs]
        out.append(f"| {p:,} | {s} | {len(rs)} | **{statistics.median(secs):.1f}** | {min(secs):.1f} – {max(secs):.1f} | "
                   f"{max(int(r['peak_rss_mb']) for r in rs)} MB | {rs[-1]['svs']} |")
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for s in ("full", "working-set"):
        pts = sorted((p, [float(r["seconds"]) for r in rs]) for (p, ss), rs in g.items() if ss == s)
        if not pts: continue
        meds = [statistics.median(v) for _, v in pts]
        ax.errorbar([p for p, _ in pts], meds, yerr=[[m - min(v) for m, (_, v) in zip(meds, pts)], [max(v) - m for m, (_, v) in zip(meds, pts)]],
                    marker="o", capsize=3, label=s)
    ax.set_xscale("log"); ax.set_yscale("log"); ax.set_xlabel("training points"); ax.set_ylabel("seconds (asvm fit, wall)")
    ax.set_title("Training time, median and range of the runs")
    ax.legend(); ax.grid(alpha=0.3, which="both"); fig.tight_layout(); fig.savefig("benchmarks/train.png", dpi=110)

text = "\n".join(out) + "\n"
open("benchmarks/results.md", "w").write(text)
md = "BENCHMARKS.md"
if os.path.exists(md):
    doc = open(md).read()
    b, e = "<!-- results:begin -->", "<!-- results:end -->"
    if b in doc and e in doc:
        doc = doc[: doc.index(b) + len(b)] + "\n" + text + doc[doc.index(e):]
        open(md, "w").write(doc)
print("wrote benchmarks/results.md, benchmarks/*.png" + (" and BENCHMARKS.md's results" if os.path.exists(md) else ""))
PY
