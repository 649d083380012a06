#!/usr/bin/python3
"""Turns the runs of a `dolsim sim` database into fit.py's TSV (the columns the driver alone
measures, prey and active robots in the arena, are NaN): db2tsv.py FILE.db [EXPERIMENT_ID] > x.tsv"""
import sqlite3
import sys

SHORT = {"VARIABLE_DELTA": "VD", "ALLIANCE": "AL", "LI": "LI", "ALWAYS_OUT": "AO", "FIXED_DELTA": "FD"}
db = sqlite3.connect(sys.argv[1])
exp = sys.argv[2] if len(sys.argv) > 2 else db.execute("SELECT max(id) FROM experiments").fetchone()[0]
print("policy\tG\tD\tinst\teff\tret\tapp\tduty\tprey_mean\tactive_mean\tfails\tsucc_search_mean\tfinal_tl\tgiveup_s")
rows = db.execute("""SELECT r.id, f.policy, f.group_size, f.density, r.instance, rr.efficiency,
                            rr.prey_retrieved, rr.prey_appeared, rr.group_duty_time_s
                     FROM runs r JOIN foraging_factors f ON f.run_id = r.id
                     JOIN run_results rr ON rr.run_id = r.id
                     WHERE r.experiment_id = ? ORDER BY r.run_index""", (exp,))
for run_id, pol, g, d, k, eff, ret, app, duty in rows.fetchall():
    robots = db.execute("SELECT failures, final_mean_rest_s FROM robot_results WHERE run_id = ? "
                        "ORDER BY robot", (run_id,)).fetchall()
    fails = sum(f for f, _ in robots)
    tl = ",".join(f"{t:.1f}" for _, t in robots)
    print(f"{SHORT[pol]}\t{g}\t{d:g}\t{k}\t{eff:.6g}\t{ret}\t{app}\t{duty:.1f}\tnan\tnan\t{fails}\tnan\t{tl}\tnan")
