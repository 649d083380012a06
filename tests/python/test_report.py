"""dolsim.report on fake experiments: the figures that fit the experiment, and index.html."""

import io
import os
import shutil
import tempfile
import unittest

import grpc

from dolsim import report
from dolsim import figures as F
from dolsim.v1 import spec_pb2
from fakes import FORAGING_ID, SANET_ID, STATIC_ID, FakeRpcError, fake_client
from pngutil import png_size


class ReportTest(unittest.TestCase):
    def run_report(self, client, eid):
        out = tempfile.mkdtemp(prefix="dolsim-report-test-")
        self.addCleanup(shutil.rmtree, out, ignore_errors=True)
        failed = report.write_report(client, eid, out, log=io.StringIO())
        return out, failed

    def test_dynamic_foraging_experiment(self):
        out, failed = self.run_report(fake_client(), FORAGING_ID)
        self.assertEqual(failed, 0)
        pngs = sorted(f for f in os.listdir(out) if f.endswith(".png"))
        self.assertEqual(pngs, sorted([
            "fig4-7-efficiency.png", "fig4-8-performance.png", "fig4-10-qq.png",
            "fig4-14-pl-variable_delta.png",
            "fig4-15-division-of-labour.png", "fig5-8-tl-distribution.png",
            "fig4-16-change-variable_delta-d0_01.png", "fig4-16-change-variable_delta-d0_02.png",
            "fig5-10-tl-dynamics-d0_01.png", "fig5-11-most-active-d0_01.png",
            "fig5-10-tl-dynamics-d0_02.png", "fig5-11-most-active-d0_02.png"]))
        for p in pngs:
            with open(os.path.join(out, p), "rb") as f:
                w, h = png_size(f.read())
            self.assertGreater(w * h, 0)
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            page = f.read()
        for p in pngs:
            self.assertIn(f'src="{p}"', page)
        self.assertIn("median_efficiency", page)   # the summary table
        self.assertIn("fake-foraging", page)
        self.assertIn("Efficiency model (Eq. 4.5)", page)   # the fit table
        self.assertIn("thesis α (Table 4.4)", page)
        self.assertIn("0.65 [0.63, 0.66]", page)
        self.assertIn("Crossover (Eq. 4.6)", page)

    def test_a_sweep_gets_each_figure_per_level_and_its_fit_rows_name_the_levels(self):
        from fakes import DELTA, SWEEP_ID
        d = F.ExperimentData(fake_client(), SWEEP_ID)
        stems = [stem for stem, _, _ in report.planned_figures(d)]  # not drawn: cheap
        self.assertIn("fig4-7-efficiency-delta0.001", stems)
        self.assertIn("fig4-7-efficiency-delta0.02", stems)
        fit, failed = report.fit_section(d)
        self.assertFalse(failed)
        self.assertIn(f"<th>{DELTA}</th>", fit)  # 2 policies x 2 levels, told apart
        self.assertEqual(fit.count("<td>0.001</td>"), 2)
        self.assertEqual(fit.count("<td>0.02</td>"), 2)

    def test_static_experiment_gives_the_third_bar_of_fig_4_16(self):
        out, failed = self.run_report_static(fake_client(), FORAGING_ID, STATIC_ID)
        self.assertEqual(failed, 0)
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            page = f.read()
        self.assertIn("and experiment 3 at D = 0.04 from the start after 300 s (static)", page)
        self.assertIn("D: 0.01 → 0.04 at 300 s", page)

    def run_report_static(self, client, eid, static_id):
        out = tempfile.mkdtemp(prefix="dolsim-report-test-")
        self.addCleanup(shutil.rmtree, out, ignore_errors=True)
        return out, report.write_report(client, eid, out, log=io.StringIO(), static_id=static_id)

    def test_a_static_experiment_that_does_not_pair_is_refused(self):
        with self.assertRaises(report.StaticPairingError) as e:
            self.run_report_static(fake_client(), FORAGING_ID, SANET_ID)
        self.assertIn("--static 2: experiment 2 is not a prey-retrieval experiment",
                      str(e.exception))

    def test_figure_names_follow_the_thesis(self):
        c = fake_client()
        stems = [s for s, _, _ in report.planned_figures(F.ExperimentData(c, FORAGING_ID))]
        self.assertIn("fig4-14-pl-variable_delta", stems)  # s-bots: Fig. 4.14
        self.assertIn("fig4-7-efficiency", stems)
        c.fake.robot = spec_pb2.MINDSBOT
        c.fake.policies = [spec_pb2.VARIABLE_DELTA, spec_pb2.ALLIANCE, spec_pb2.LI]
        plan = report.planned_figures(F.ExperimentData(c, FORAGING_ID))
        stems = [s for s, _, _ in plan]
        # MindS-bots: Fig. 4.13; T_l for the time-based rules; the rules compared: Fig. 5.3/5.4
        for s in ("fig4-13-pl-variable_delta", "fig4-13-tl-alliance", "fig4-13-tl-li",
                  "fig5-3-efficiency", "fig5-4-performance", "fig5-7-qq"):
            self.assertIn(s, stems)
        self.assertNotIn("fig4-7-efficiency", stems)
        captions = dict((s, c) for s, c, _ in plan)
        self.assertIn("ALLIANCE: forager T_l ≤ 100 s, loafer T_l > 300 s",
                      captions["fig4-15-division-of-labour"])
        # each rule's variable, as the figure's legend: 1/P_l for VD, T_l for the others
        self.assertIn("VARIABLE_DELTA: 1/P_l in [0, 100] s", captions["fig5-11-most-active-d0_01"])
        self.assertIn("ALLIANCE: T_l in (200, 300] s", captions["fig5-11-most-active-d0_01"])
        self.assertIn("LI: T_l in [0, 100] s", captions["fig5-11-most-active-d0_01"])
        self.assertIn("all above 600 s in the last", captions["fig5-8-tl-distribution"])

    def test_an_unfittable_design_is_a_note_not_a_failure(self):
        c = fake_client()
        c.fake.errors["FitEfficiencyModel"] = FakeRpcError(
            grpc.StatusCode.FAILED_PRECONDITION,
            "policy VARIABLE_DELTA: the efficiency model cannot be fitted")
        out, failed = self.run_report(c, FORAGING_ID)
        self.assertEqual(failed, 0)
        self.assertFalse(os.path.exists(os.path.join(out, "fig4-10-qq.png")))
        self.assertTrue(os.path.exists(os.path.join(out, "fig4-7-efficiency.png")))
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            page = f.read()
        self.assertIn("Not fitted: policy VARIABLE_DELTA: the efficiency model cannot be fitted",
                      page)
        self.assertIn('class=note', page)

    def test_other_fit_errors_are_failures(self):
        c = fake_client()
        c.fake.errors["FitEfficiencyModel"] = FakeRpcError(grpc.StatusCode.INTERNAL, "boom")
        out, failed = self.run_report(c, FORAGING_ID)
        self.assertEqual(failed, 1)
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            self.assertIn("INTERNAL", f.read())

    def test_sanet_experiment(self):
        out, failed = self.run_report(fake_client(), SANET_ID)
        self.assertEqual(failed, 0)
        pngs = sorted(f for f in os.listdir(out) if f.endswith(".png"))
        self.assertEqual(pngs, sorted([
            "fig6-9-entropy.png", "fig6-10-final-tasks-4robots.png",
            "fig6-10-final-tasks-8robots.png", "fig6-13-task-dynamics-4robots.png",
            "fig6-13-task-dynamics-8robots.png"]))
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            self.assertIn("entropy_120s", f.read())

    def test_a_failing_rpc_is_listed_and_counted(self):
        c = fake_client()
        c.fake.errors["GetTaskDistribution"] = FakeRpcError(grpc.StatusCode.UNIMPLEMENTED, "")
        out, failed = self.run_report(c, SANET_ID)
        self.assertEqual(failed, 2)
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            self.assertIn("UNIMPLEMENTED", f.read())
        self.assertTrue(os.path.exists(os.path.join(out, "fig6-9-entropy.png")))


if __name__ == "__main__":
    unittest.main()
