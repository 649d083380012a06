#!/usr/bin/python3
"""Fig. 5.11 proxy: share of 'most active' robots (ALLIANCE 200 < T_l <= 300 s, VD/Li T_l <= 100 s)
at the end of a 3600 s run at D = 0.005 (pre) and of a 7200 s run with D -> 0.02 at 3600 s (dyn)."""
import sys, pandas as pd, numpy as np
pre, dyn = (pd.read_csv(f, sep='\t') for f in sys.argv[1:3])
def share(d, pol, g):
    c = d[(d.policy == pol) & (d.G == g)]
    tl = np.concatenate([np.array(s.split(','), float) for s in c.final_tl]) if len(c) else np.array([])
    if not len(tl): return float('nan'), float('nan')
    act = ((tl > 200) & (tl <= 300)) if pol == 'AL' else (tl <= 100)
    return act.mean(), np.median(tl)
print('policy G | most active at 3600 s (median T_l) | at 7200 s after 0.005->0.02 (median T_l)')
for pol in ['AL', 'VD', 'LI']:
    for g in [2, 4, 6]:
        a, ma = share(pre, pol, g); b, mb = share(dyn, pol, g)
        print(f'{pol} {g} | {a:.2f} ({ma:.0f}) | {b:.2f} ({mb:.0f})')
