#!/usr/bin/python3
"""Efficiency against group size beyond the thesis's nest (issue 14): the README's figure.

Reads the runs of examples/large-groups.json (VD vs always-out, 8-200 s-bots, arena scaled with
the group) from a `dolsim sim` database and draws the median efficiency nu (Eq. 4.4) of each
(policy, group size) with its interquartile range, on log-log axes, beside the thesis's fitted
model nu = gamma D^alpha / G^beta (Eq. 4.5, Table 4.4; fitted on G = 1..8 in the fixed 2.40 m
arena) extrapolated. Uses Debian's python3-matplotlib.
  /usr/bin/python3 scripts/figures/large_groups.py DB OUT.png
"""
import sqlite3
import statistics
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Table 4.4 (alpha, beta, gamma).
THESIS = {"VARIABLE_DELTA": (0.65, 0.78, 0.33), "ALWAYS_OUT": (0.97, 0.95, 0.85)}
LABEL = {"VARIABLE_DELTA": "Variable Delta", "ALWAYS_OUT": "always out"}
COLOUR = {"VARIABLE_DELTA": "tab:blue", "ALWAYS_OUT": "tab:red"}


def quartiles(values):
    q = statistics.quantiles(values, n=4, method="inclusive") if len(values) > 1 else values * 3
    return q[0], statistics.median(values), q[2]


def main(db_path, out_path):
    db = sqlite3.connect(db_path)
    rows = db.execute(
        """SELECT f.policy, f.group_size, f.density, x.efficiency
             FROM runs r JOIN foraging_factors f ON f.run_id = r.id
             JOIN run_results x ON x.run_id = r.id
            WHERE r.state = 'SUCCEEDED'""").fetchall()
    if not rows:
        sys.exit(f"{db_path}: no succeeded runs")
    densities = sorted({d for _, _, d, _ in rows})
    density = densities[0]
    cells = {}
    for policy, g, d, nu in rows:
        if d == density:
            cells.setdefault((policy, g), []).append(nu)
    instances = min(len(v) for v in cells.values())
    fig, ax = plt.subplots(figsize=(7, 4.6))
    ax.axvspan(0.9, 8, color="0.92", zorder=0)
    ax.text(1.05, 0.55, "thesis's range\n(G = 1-8)", transform=ax.get_xaxis_transform(),
            va="top", fontsize=8, color="0.35")
    for policy in ("VARIABLE_DELTA", "ALWAYS_OUT"):
        sizes = sorted(g for p, g in cells if p == policy)
        if not sizes:
            continue
        lo, med, hi = zip(*(quartiles(cells[(policy, g)]) for g in sizes))
        err = [[m - l for l, m in zip(lo, med)], [h - m for m, h in zip(med, hi)]]
        ax.errorbar(sizes, med, yerr=err, marker="o", capsize=3, color=COLOUR[policy],
                    label=f"{LABEL[policy]}, measured (median, IQR)")
        alpha, beta, gamma = THESIS[policy]
        xs = [1, 2, 4, 8, 16, 32, 64, 128, 200]
        ax.plot(xs, [gamma * density**alpha / x**beta for x in xs], ls="--", lw=1,
                color=COLOUR[policy], label=f"{LABEL[policy]}, Eq. 4.5 fit (Table 4.4), extrapolated")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(0.9, 260)
    ax.set_xticks([1, 2, 4, 8, 16, 32, 64, 128, 200])
    ax.get_xaxis().set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.set_xlabel("group size G (s-bots); arena scaled to the robot density of G = 8")
    ax.set_ylabel("efficiency ν (prey per robot-second on duty)")
    ax.set_title(f"Efficiency beyond the thesis's nest, D = {density:g} /s, "
                 f"{instances} instances per cell", fontsize=10)
    ax.legend(fontsize=7.5, loc="lower left")
    ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    for (policy, g), v in sorted(cells.items()):
        print(f"{policy:15s} G={g:4d} n={len(v):3d} median nu={statistics.median(v):.3g}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
