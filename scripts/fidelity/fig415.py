#!/usr/bin/python3
"""Foragers (P_l > 0.042) and loafers (P_l < 0.007) per policy and cell of diag TSVs (Fig. 4.15)."""
import sys, pandas as pd, numpy as np
for f in sys.argv[1:]:
    d = pd.read_csv(f, sep='\t')
    out = []
    for (pol, g, D), c in d.groupby(['policy', 'G', 'D']):
        tl = [np.array(s.split(','), float) for s in c.final_tl]
        n_for = np.mean([np.sum(1 / t > 0.042) for t in tl])
        n_loaf = np.mean([np.sum(1 / t < 0.007) for t in tl])
        out.append(f"{pol} G{g} D{D}: foragers {n_for:.2f} ({n_for/g:.2f}) loafers {n_loaf:.2f} ret {c.ret.mean():.1f}/{c.app.mean():.1f} prey {c.prey_mean.mean():.2f} ss {c.succ_search_mean.mean():.1f}")
    print(f, *out, sep='\n  ')
