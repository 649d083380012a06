#!/usr/bin/python3
"""Aggregate diag TSV: per policy OLS of ln nu = a ln D - b ln G + d (one pass of 3.5 studentised
outlier removal, like engine/stats/efficiency_model.cc), per-cell medians, T_l histograms.
fit.py [--ch4] FILE.tsv...: --ch4 compares with Table 4.4 (s-bots) instead of Table 5.5."""
import sys
import numpy as np
import pandas as pd

THESIS = {"VD": (0.70, 0.58, 0.16), "AL": (0.60, 0.52, 0.13), "LI": (0.69, 0.55, 0.15),
          "AO": (float("nan"),) * 3}
THESIS_CH4 = {"VD": (0.65, 0.78, 0.33), "AO": (0.97, 0.95, 0.85)}  # Table 4.4


def fit(df):
    df = df[df.eff > 0]
    X = np.column_stack([np.log(df.D), np.log(df.G), np.ones(len(df))])
    y = np.log(df.eff.values)
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        res = y - X @ coef
        dof = len(y) - 3
        s = np.sqrt(res @ res / dof)
        xtx = np.linalg.inv(X.T @ X)
        h = np.einsum("ij,jk,ik->i", X, xtx, X)
        r = res / (s * np.sqrt(1 - h))
        keep = np.abs(r) <= 3.5
        if keep.all():
            break
        X, y = X[keep], y[keep]
    se = np.sqrt(np.diag(s * s * xtx))
    return coef[0], -coef[1], np.exp(coef[2]), se


def main():
    global THESIS
    files = sys.argv[1:]
    if files and files[0] == "--ch4":
        THESIS, files = THESIS_CH4, files[1:]
    frames = [pd.read_csv(f, sep="\t") for f in files]
    df = pd.concat(frames)
    df["perf_rel"] = df.ret / df.app.clip(lower=1)
    for pol, g in df.groupby("policy", sort=False):
        a, b, c, se = fit(g)
        t = THESIS.get(pol, (np.nan,) * 3)
        nu_c = c * 0.01 ** a / 4 ** b
        nu_t = t[2] * 0.01 ** t[0] / 4 ** t[1]
        print(f"{pol}: alpha {a:.2f}+-{1.96*se[0]:.2f} (thesis {t[0]})  beta {b:.2f}+-{1.96*se[1]:.2f}"
              f" (thesis {t[1]})  gamma {c:.3f} (thesis {t[2]})  nu(0.01,4) {nu_c:.2e} ratio {nu_c/nu_t:.2f}")
        cells = g.groupby(["G", "D"]).agg(eff=("eff", "median"), ret=("ret", "mean"),
                                           app=("app", "mean"), duty=("duty", "mean"),
                                           prey=("prey_mean", "mean"), act=("active_mean", "mean"),
                                           fails=("fails", "mean"), ss=("succ_search_mean", "mean"),
                                           giveup=("giveup_s", "mean"))
        G = cells.index.get_level_values("G")
        cells["duty_per_robot"] = cells.duty / G
        cells["giveup_per_robot"] = cells.giveup / G
        for col, name in (("retrieve_s", "retrieve_per_robot"), ("deposit_s", "deposit_per_robot")):
            if col in g:  # older TSVs lack these columns
                cells[name] = g.groupby(["G", "D"])[col].mean() / G
        cells = cells.drop(columns="giveup")
        print(cells.round(4).to_string())
        tl = []
        for _, row in g.iterrows():
            tl += [float(x) for x in str(row.final_tl).split(",")]
        tl = np.array(tl)
        hist = np.histogram(np.clip(tl, 0, 699.9), bins=np.arange(0, 701, 100))[0] / len(tl)
        print("  T_l hist (0-100..600-700):", " ".join(f"{x:.2f}" for x in hist),
              f" median {np.median(tl):.0f}")
        print()


main()
