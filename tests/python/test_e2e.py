"""The Python client end to end against the real dolsimd (issue 5, "Tests").

Starts $DOLSIM_DOLSIMD on 127.0.0.1 with ephemeral ports and a temporary database, submits a
small foraging experiment (a density change, so the dynamic-environment figures are drawn too;
two densities and two group sizes, so the efficiency model can be fitted), waits, reads a trace
into a DataFrame, renders one figure to a PNG, fits the model, runs comparisons and the
division-of-labour measures, runs `python3 -m dolsim.report` and stops the server with SIGTERM. Only the process this test started is ever signalled.
"""

import os
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

import grpc
import pandas as pd

from dolsim import Client, DolsimError
from dolsim import figures as F
from dolsim.v1 import service_pb2
from dolsimd_proc import Dolsimd
from pngutil import png_size

SPEC = {"name": "python-e2e", "seed": 5, "instances": 2,
        "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2, 4],
                     "densities": [0.01, 0.03], "densityChanges": [{"atS": 300, "density": 0.04}],
                     "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 600}}


# Sec. 6.7's set-up cut down: 4 robots, one help density, 600 s (about a second per run).
SANET_SPEC = {"name": "python-e2e-sanet", "seed": 6, "instances": 2,
              "sanet": {"robots": [4], "helpDensities": [50e-6], "durationS": 600,
                        "measurement": {"entropyPeriodS": 60, "snapshotPeriodS": 60,
                                        "upperBoundStarts": 4}}}


class EndToEndTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="dolsim-python-e2e-")
        cls.server = Dolsimd(cls.tmp, db_name="e2e.db")
        cls.client = Client(cls.server.grpc, timeout=30)

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        rc = cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)
        assert rc == 0, f"dolsimd exited {rc} on SIGTERM"

    def test_submit_wait_trace_figure_report(self):
        t0 = time.monotonic()
        c = self.client
        eid = c.submit(SPEC, request_id="python-e2e-1")
        self.assertEqual(c.submit(SPEC, request_id="python-e2e-1"), eid)  # idempotent
        final = c.wait(eid, progress=True, timeout=120)
        self.assertEqual(final.state, service_pb2.SUCCEEDED)
        self.assertEqual(final.runs_succeeded, 16)

        runs = c.runs(eid)
        self.assertEqual(len(runs), 16)
        self.assertEqual(set(runs.state), {"SUCCEEDED"})
        vd = runs[(runs.policy == "VARIABLE_DELTA") & (runs.group_size == 4)].iloc[0]

        # A resampled trace, paged by the client (page_size 500 < 4 robots x 601 points).
        trace = c.pl_trace(int(vd.id), step=1, page_size=500)
        self.assertEqual(list(trace.columns), ["robot", "t_s", "pl", "tl_s"])
        self.assertEqual(len(trace), 4 * 601)
        self.assertEqual(sorted(trace.robot.unique()), [0, 1, 2, 3])
        self.assertTrue(((trace.pl >= 0.0015 - 1e-12) & (trace.pl <= 0.05 + 1e-12)).all())
        self.assertAlmostEqual(trace[trace.t_s == 0].pl.iloc[0], 0.033)
        one = c.pl_trace(int(vd.id), robot=1, step=10)
        self.assertEqual(len(one), 61)
        every_10s = trace[(trace.robot == 1) & (trace.t_s % 10 == 0)].pl.to_numpy()
        self.assertEqual(list(one.pl), list(every_10s))
        changes = c.pl_trace(int(vd.id))
        self.assertGreater(len(changes), 0)

        summary = c.summary(eid)
        self.assertEqual(len(summary), 8)
        self.assertEqual(summary.attrs["runs"], 16)

        # Client.export: the files of `dolsim export`, runs.csv equal to results(), pl.csv the
        # runs' ExportTrace with run_id, every column named in the README.
        out = os.path.join(self.tmp, "export")
        paths = c.export(eid, out)
        self.assertEqual(sorted(os.path.basename(p) for p in paths),
                         ["README.md", "experiment.json", "pl.csv", "robots.csv", "runs.csv",
                          "spec.json", "summary.json", "transitions.csv"])
        with self.assertRaises(FileExistsError):
            c.export(eid, out)
        exported = pd.read_csv(os.path.join(out, "runs.csv"), float_precision="round_trip")
        per_run, per_robot = c.results(eid)
        self.assertEqual(list(exported.run_id), list(per_run.run_id))
        self.assertEqual(list(exported.efficiency), list(per_run.efficiency))
        self.assertEqual(list(exported.prey_retrieved), list(per_run.prey_retrieved))
        self.assertEqual(list(exported.foragers + exported.undecided + exported.loafers),
                         list(exported.group_size))
        self.assertEqual(len(pd.read_csv(os.path.join(out, "robots.csv"))), len(per_robot))
        with open(os.path.join(out, "pl.csv")) as f:
            pl_lines = f.read().splitlines()
        want = sum(len(c.export_trace(int(r)).splitlines()) - 1 for r in runs.id)
        self.assertEqual(len(pl_lines), 1 + want)
        with open(os.path.join(out, "README.md")) as f:
            readme = f.read()
        for name in ("runs.csv", "robots.csv", "pl.csv", "transitions.csv"):
            for col in pd.read_csv(os.path.join(out, name), nrows=0).columns:
                self.assertIn(f"| {col} |", readme, f"{name}: {col}")
        self.assertEqual(c.submit(os.path.join(out, "spec.json"), request_id="python-e2e-1"), eid)

        # The analysis service: the fit (Eq. 4.5), comparisons, the division of labour.
        fit = c.fit(eid)
        self.assertEqual(list(fit.table.policy), ["VARIABLE_DELTA", "ALWAYS_OUT"])
        for _, row in fit.table.iterrows():
            self.assertLessEqual(row.alpha_lower, row.alpha)
            self.assertLessEqual(row.alpha, row.alpha_upper)
            self.assertLessEqual(row.gamma_lower, row.gamma)
            self.assertEqual(row.n_input, 8)
            self.assertEqual(row.n_input, row.n_used + row.n_zero_efficiency + row.n_invalid
                             + row.n_outliers)
            self.assertEqual(len(fit.qq[fit.qq.policy == row.policy]), row.n_used)
        self.assertEqual(len(fit.points[~fit.points.outlier]), int(fit.table.n_used.sum()))
        fig = F.efficiency_qq(c, eid)
        self.assertEqual(len(fig.axes), 2)
        tests = c.compare(eid, [
            {"test": "SIGN", "alternative": "greater", "label": "fn.7",
             "groups": ["VARIABLE_DELTA", "ALWAYS_OUT"]},
            {"test": "RANK_SUM", "metric": "PREY_RETRIEVED",
             "groups": [{"policy": "VARIABLE_DELTA", "group_size": 2},
                        {"policy": "VARIABLE_DELTA", "group_size": 4}]}])
        self.assertEqual(len(tests), 2)
        self.assertEqual(list(tests.label), ["fn.7", ""])
        self.assertEqual(tests.alternative.iloc[0], "greater")
        self.assertGreater(tests.n.iloc[0], 0)
        self.assertGreater(tests.pairs.iloc[0], 0)  # paired by instance
        self.assertTrue(((tests.p_value >= 0) & (tests.p_value <= 1)).all())
        self.assertTrue((tests.p_value >= tests.p_value_unadjusted).all())  # Bonferroni
        self.assertTrue(tests.attrs["correction"].startswith("bonferroni"))
        with self.assertRaises(DolsimError) as cm:
            c.compare(eid, [{"test": "SIGN", "groups": ["VARIABLE_DELTA", "LI"]}])
        self.assertEqual(cm.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        dol = c.division_of_labour(eid)
        self.assertEqual(sorted(set(dol.proportions.t_s)), [300.0, 600.0])  # change and end
        self.assertEqual(len(dol.proportions), 8 * 2)
        self.assertEqual(set(dol.most_active.t_s), {100.0 * k for k in range(7)})

        # One figure to a PNG of the expected size.
        fig = F.pl_heatmaps(c, eid)
        path = os.path.join(self.tmp, "pl.png")
        fig.savefig(path, dpi=fig.dpi)
        with open(path, "rb") as f:
            data = f.read()
        w, h = fig.get_size_inches() * fig.dpi
        self.assertEqual(png_size(data), (int(w), int(h)))
        self.assertGreater(len(data), 10000)

        # The report, as a user runs it.
        out = os.path.join(self.tmp, "report")
        r = subprocess.run([sys.executable, "-m", "dolsim.report", str(eid), "--server",
                            self.server.grpc, "--out", out], capture_output=True, text=True,
                           timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        pngs = sorted(f for f in os.listdir(out) if f.endswith(".png"))
        for expected in ["fig4-7-efficiency.png", "fig4-14-pl-variable_delta.png",
                         "fig4-15-division-of-labour.png", "fig5-8-tl-distribution.png",
                         "fig4-16-change-variable_delta-d0_01.png",
                         "fig5-10-tl-dynamics-d0_01.png", "fig5-11-most-active-d0_01.png"]:
            self.assertIn(expected, pngs)
        for p in pngs:
            with open(os.path.join(out, p), "rb") as f:
                self.assertGreater(png_size(f.read())[0], 0, p)
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            page = f.read()
        for p in pngs:
            self.assertIn(f'src="{p}"', page)
        self.assertIn("median_efficiency", page)
        self.assertIn("fig4-10-qq.png", pngs)
        self.assertIn("Efficiency model (Eq. 4.5)", page)
        self.assertLess(time.monotonic() - t0, 90)

    def test_sanet_entropy_tasks_and_report(self):
        c = self.client
        eid = c.submit(SANET_SPEC)
        self.assertEqual(c.wait(eid, progress=False, timeout=120).state, service_pb2.SUCCEEDED)
        runs = c.runs(eid)
        self.assertEqual(list(runs.kind), ["sanet", "sanet"])
        self.assertEqual(list(runs.robots), [4, 4])
        try:
            entropy = c.entropy(int(runs.id[0]))
        except DolsimError as e:
            if e.code == grpc.StatusCode.UNIMPLEMENTED:
                self.skipTest("this dolsimd has no GetEntropyTrace yet")
            raise
        # Sampled every 60 s from 0 (the times carry float noise, e.g. 60.00000000000001).
        self.assertEqual(len(entropy), 11)
        for t, expected in zip(entropy.t_s, range(0, 601, 60)):
            self.assertAlmostEqual(t, expected, places=6)
        self.assertTrue((entropy.single_linkage > 0).all())
        snaps = c.task_snapshots(int(runs.id[0]), from_s=599)
        self.assertEqual(len(snaps), 25 + 4)  # every mote and robot at t = 600 s
        summary = c.summary(eid)
        self.assertEqual(summary.attrs["kind"], "sanet")
        self.assertIn("entropy_120s", summary.columns)

        out = os.path.join(self.tmp, "sanet-report")
        r = subprocess.run([sys.executable, "-m", "dolsim.report", str(eid), "--server",
                            self.server.grpc, "--out", out], capture_output=True, text=True,
                           timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(sorted(f for f in os.listdir(out) if f.endswith(".png")),
                         ["fig6-10-final-tasks-4robots.png", "fig6-13-task-dynamics-4robots.png",
                          "fig6-9-entropy.png"])
        self.assertTrue(os.path.exists(os.path.join(out, "index.html")))

    def test_errors_carry_the_grpc_code(self):
        with self.assertRaises(DolsimError) as cm:
            self.client.experiment(987654)
        self.assertEqual(cm.exception.code, grpc.StatusCode.NOT_FOUND)
        bad = {"instances": 1, "foraging": {"robot": "SBOT", "groupSizes": [2],
                                            "densities": [-0.01], "policies": ["VARIABLE_DELTA"],
                                            "durationS": 60}}
        with self.assertRaises(DolsimError) as cm:
            self.client.submit(bad)
        self.assertEqual(cm.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("foraging.densities[0]", cm.exception.details)
        r = subprocess.run([sys.executable, "-m", "dolsim.report", "987654", "--server",
                            self.server.grpc, "--out", os.path.join(self.tmp, "none")],
                           capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("NOT_FOUND", r.stderr)


if __name__ == "__main__":
    unittest.main()
