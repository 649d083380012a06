"""dolsim.figures on fake data: every figure renders to a PNG of figsize x dpi pixels, and the
helpers that shape the data compute what the thesis's figures show."""

import io
import unittest

import grpc
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from dolsim import figures as F
from dolsim.client import Distribution
from dolsim import DolsimError
from dolsim.v1 import spec_pb2
from fakes import FORAGING_ID, SANET_ID, STATIC_ID, FakeRpcError, fake_client
from pngutil import png_size


def render(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi)
    return buf.getvalue()


class EveryFigureRendersTest(unittest.TestCase):
    def check(self, fig):
        self.assertIsInstance(fig, Figure)
        data = render(fig)
        w, h = fig.get_size_inches() * fig.dpi
        self.assertEqual(png_size(data), (int(w), int(h)))
        self.assertEqual((w % 25, h % 25), (0, 0))  # whole quarter inches at 100 dpi
        self.assertGreater(len(data), 5000)  # more than a blank canvas
        return fig

    def test_foraging(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        self.check(F.efficiency_boxplots(d))
        self.check(F.efficiency_boxplots(d, measure="relative_performance"))
        fig = self.check(F.pl_heatmaps(d))
        self.assertEqual(len([a for a in fig.axes if a.get_label() != "<colorbar>"]), 3 * 2 + 0)
        self.check(F.division_of_labour_bars(d))
        self.check(F.division_of_labour_change(d))
        self.check(F.tl_distributions(d))
        self.check(F.tl_dynamics(d))
        self.check(F.most_active_percentage(d, density=0.02))
        fig = self.check(F.efficiency_qq(d))
        self.assertEqual(len(fig.axes), 2)  # one panel per fitted policy
        self.check(F.efficiency_qq(d, policies=["VARIABLE_DELTA"]))

    def test_division_of_labour_figures_use_the_analysis_service(self):
        c = fake_client()
        d = F.ExperimentData(c, FORAGING_ID)
        self.check(F.division_of_labour_change(d))
        self.check(F.most_active_percentage(d))
        names = [n for n, _, _ in c.fake.calls]
        self.assertEqual(names.count("GetDivisionOfLabour"), 1)  # one call, kept
        self.assertNotIn("GetPlTrace", names)
        self.assertNotIn("GetPlDistribution", names)

    def test_without_the_analysis_service_they_fall_back_to_the_traces(self):
        c = fake_client()
        c.fake.errors["GetDivisionOfLabour"] = FakeRpcError(grpc.StatusCode.UNIMPLEMENTED, "")
        d = F.ExperimentData(c, FORAGING_ID)
        self.check(F.division_of_labour_change(d))
        self.check(F.most_active_percentage(d))
        names = [n for n, _, _ in c.fake.calls]
        self.assertIn("GetPlTrace", names)
        self.assertIn("GetPlDistribution", names)

    def test_qq_raises_when_the_model_cannot_be_fitted(self):
        c = fake_client()
        c.fake.errors["FitEfficiencyModel"] = FakeRpcError(grpc.StatusCode.FAILED_PRECONDITION,
                                                           "needs 2 densities")
        d = F.ExperimentData(c, FORAGING_ID)
        with self.assertRaises(DolsimError):
            F.efficiency_qq(d)
        self.assertEqual(d.fit_error.code, grpc.StatusCode.FAILED_PRECONDITION)

    def test_a_client_and_an_id_work_too(self):
        self.check(F.division_of_labour_bars(fake_client(), FORAGING_ID))
        with self.assertRaises(ValueError):
            F.division_of_labour_bars(fake_client())

    def test_sanet(self):
        d = F.ExperimentData(fake_client(), SANET_ID)
        self.check(F.entropy_boxplots(d))
        self.check(F.task_final_distributions(d, robots=8))
        self.check(F.task_final_distributions(d, agents="ROBOTS"))
        self.check(F.task_dynamics(d, robots=4))

    def test_data_is_fetched_once_per_experiment(self):
        c = fake_client()
        d = F.ExperimentData(c, FORAGING_ID)
        F.efficiency_boxplots(d)
        F.tl_distributions(d)
        n = sum(1 for name, _, _ in c.fake.calls if name == "GetRunResult")
        self.assertEqual(n, 23)


def texts(fig: Figure) -> list[str]:
    """Every text drawn in the figure: titles, labels, tick labels, annotations, legends."""
    render(fig)  # ticks are placed at draw time
    return [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]


class FigureContentTest(unittest.TestCase):
    def test_fig_5_3_has_one_panel_per_group_size_and_the_rules_side_by_side(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        fig = F.efficiency_comparison(d)
        axes = fig.axes
        self.assertEqual([a.get_title() for a in axes], ["G = 1", "G = 2", "G = 4"])
        for ax in axes:
            # the initial densities, and where they changed (the fake experiment has a change)
            self.assertEqual([t.get_text() for t in ax.get_xticklabels()],
                             ["0.01\n→ 0.04 at 300 s", "0.02\n→ 0.04 at 300 s"])
            # one box per (density, rule) with runs above 0: 2 x 2 at most, the rules side by side
            boxes = [p for p in ax.patches]
            self.assertLessEqual(len(boxes), 4)
        legend = [t.get_text() for t in fig.legends[0].get_texts()]
        self.assertEqual(legend, ["VARIABLE_DELTA", "ALWAYS_OUT"])

    def test_log_axes_have_plain_tick_labels(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        for fig in (F.efficiency_boxplots(d), F.efficiency_comparison(d)):
            render(fig)
            ax = fig.axes[0]
            self.assertEqual(ax.get_yscale(), "log")
            lo, hi = ax.get_ylim()
            shown = [(t.get_position()[1], t.get_text()) for t in ax.get_yticklabels()
                     if lo <= t.get_position()[1] <= hi]
            self.assertGreaterEqual(len(shown), 2, shown)
            for y, label in shown:
                self.assertNotIn("10^", label)
                self.assertNotIn("$", label)
                self.assertAlmostEqual(float(label), y, delta=abs(y) * 0.01)
            self.assertEqual({t.get_text() for t in ax.yaxis.get_minorticklabels()} - {""}, set())

    def test_density_changes_are_marked_and_labelled(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        for fig in (F.pl_heatmaps(d), F.tl_dynamics(d, density=0.02),
                    F.most_active_percentage(d, density=0.02)):
            self.assertIn("D: 0.02 → 0.04 at 300 s", texts(fig))
        self.assertIn("D: 0.01 → 0.04 at 300 s", texts(F.pl_heatmaps(d)))
        title = F.division_of_labour_change(d, density=0.01)._suptitle.get_text()
        self.assertIn("D: 0.01 → 0.04 at 300 s", title)
        self.assertIn("forager P_l > 0.042, loafer P_l < 0.007", title)
        # Figures that group runs by their initial density say where it changed.
        for fig in (F.efficiency_boxplots(d), F.efficiency_comparison(d),
                    F.division_of_labour_bars(d), F.tl_distributions(d)):
            drawn = texts(fig)
            self.assertTrue(any("0.01\n→ 0.04 at 300 s" in t for t in drawn), drawn)

    def test_fig_4_16_third_bar_from_a_static_experiment(self):
        c = fake_client()
        d = F.ExperimentData(c, FORAGING_ID)
        s = F.ExperimentData(c, STATIC_ID)
        self.assertIsNone(F.check_static_pairing(d, s))
        self.assertEqual(F.static_time_s(d, s), 300.0)  # 600 s - the change at 300 s
        two = F.division_of_labour_change(d)
        three = F.division_of_labour_change(d, static=s)
        render(three)
        for ax2, ax3 in zip(two.axes, three.axes):
            self.assertEqual(len(ax3.get_xticklabels()), len(ax2.get_xticklabels()) + 1)
        labels = [t.get_text() for t in three.axes[1].get_xticklabels()]
        self.assertEqual(labels, ["300 s\n(before)", "600 s\n(end)", "static\n300 s"])
        # G = 2: the static bar is all foragers (the fake's answer), three stacked parts
        bars = three.axes[1].patches
        self.assertAlmostEqual(bars[-1].get_height(), 1.0)  # foragers on top
        self.assertAlmostEqual(bars[-1].get_y(), 0.0)
        # G = 1 is not in the static experiment: an empty bar, said so
        self.assertIn("not in\nstatic", texts(three))
        req = [r for n, r, _ in c.fake.calls
               if n == "GetDivisionOfLabour" and r.experiment_id == STATIC_ID]
        self.assertEqual([list(r.times_s) for r in req], [[300.0]])
        self.assertIn("static: experiment 3", three._suptitle.get_text())

    def test_static_pairing_is_checked(self):
        c = fake_client()
        d = F.ExperimentData(c, FORAGING_ID)
        self.assertIn("changes the density", F.check_static_pairing(d, d))
        self.assertIn("not a prey-retrieval", F.check_static_pairing(
            d, F.ExperimentData(c, SANET_ID)))
        self.assertIn("has no density change", F.check_static_pairing(
            F.ExperimentData(c, STATIC_ID), F.ExperimentData(c, STATIC_ID)))
        c.fake.robot = spec_pb2.MINDSBOT
        d = F.ExperimentData(c, FORAGING_ID)
        self.assertIn("uses SBOT", F.check_static_pairing(d, F.ExperimentData(c, STATIC_ID)))
        with self.assertRaises(ValueError):
            F.division_of_labour_change(d, static=F.ExperimentData(c, STATIC_ID))

    def test_class_definitions_are_named_per_rule(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        fig = F.division_of_labour_bars(d)
        self.assertEqual(fig.axes[0].get_title(),
                         "VARIABLE_DELTA\nforager P_l > 0.042, loafer P_l < 0.007")


class ShapingTest(unittest.TestCase):
    def test_class_thresholds_from_the_spec_with_the_defaults(self):
        t = F.ClassThresholds.of(spec_pb2.ClassThresholds())
        self.assertEqual(t, F.ClassThresholds())
        self.assertEqual((t.forager_tl_s, t.loafer_tl_s), (100.0, 300.0))
        t = F.ClassThresholds.of(spec_pb2.ClassThresholds(forager_pl=0.025, loafer_tl_s=400,
                                                          alliance_most_active_max_s=350))
        self.assertEqual((t.forager_pl, t.loafer_pl, t.loafer_tl_s), (0.025, 0.007, 400))
        self.assertEqual(t.most_active_interval("ALLIANCE"), (200.0, 350.0))
        self.assertEqual(t.most_active_interval("LI"), (0.0, 100.0))
        self.assertEqual(t.describe("LI"), "forager T_l ≤ 100 s, loafer T_l > 400 s")
        self.assertEqual(t.describe("VARIABLE_DELTA"), "forager P_l > 0.025, loafer P_l < 0.007")

    def test_time_based_rules_are_classified_by_tl(self):
        t = F.ClassThresholds()
        tl = [30, 100, 228, 300, 301, 667]
        pl = [1 / x for x in tl]
        # ALLIANCE's peak at ~228 s is undecided by T_l; by P_l (0.0044) it would be a loafer
        self.assertEqual(t.fractions("ALLIANCE", pl, tl),
                         {"forager": 2 / 6, "undecided": 2 / 6, "loafer": 2 / 6})
        self.assertEqual(t.fractions("LI", pl, tl), t.fractions("ALLIANCE", pl, tl))
        # by P_l: 1/30 and 1/100 undecided, the rest (P_l < 0.007) loafers
        self.assertEqual(t.fractions("VARIABLE_DELTA", pl, tl),
                         {"forager": 0.0, "undecided": 2 / 6, "loafer": 4 / 6})
        self.assertEqual(F.class_fractions_tl([], 100, 300)["forager"], 0.0)

    def test_the_last_tl_interval_is_labelled_as_holding_everything_above(self):
        labels = F.tl_bin_labels(100.0, 7)
        self.assertEqual(labels[0], "0-100")
        self.assertEqual(labels[5], "500-600")
        self.assertEqual(labels[-1], "> 600")
        self.assertEqual(F.tl_histogram([650.0, 5000.0], 100.0, 7)[-1], 1.0)

    def test_tl_histogram_uses_right_closed_100s_intervals(self):
        h = F.tl_histogram([50, 100, 100.5, 250, 666.7, 900, float("nan")])
        # (0,100]: 50, 100; (100,200]: 100.5; (200,300]: 250; (600,700]: 666.7 and 900 (above)
        np.testing.assert_allclose(h, np.array([2, 1, 1, 0, 0, 0, 2]) / 6)
        self.assertEqual(F.tl_histogram([]).sum(), 0)

    def test_class_fractions_use_strict_thresholds(self):
        f = F.class_fractions([0.0015, 0.007, 0.02, 0.042, 0.05], 0.042, 0.007)
        self.assertEqual(f, {"loafer": 0.2, "undecided": 0.6, "forager": 0.2})

    def test_pl_at_takes_each_robots_value_at_t(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        at = d.pl_at(300.0)
        self.assertEqual(len(at), 3 * 23)  # the fake's 3 robots per succeeded run
        self.assertTrue(np.allclose(at.pl, 0.033 + 0.1))  # its last point, t = 100 s
        _, req, _ = next(c for c in d.client.fake.calls if c[0] == "GetPlTrace")
        self.assertEqual((req.from_s, req.to_s, req.step_s), (300.0, 300.0, 1.0))

    def test_most_active_fraction(self):
        d = Distribution(np.array([0, 100, 200.0]), np.linspace(0, 700, 8),
                         np.array([[3, 0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0]]), 1)
        np.testing.assert_allclose(F.most_active_fraction(d, 0, 100), [0.75, 0])
        np.testing.assert_allclose(F.most_active_fraction(d, 200, 300), [0.25, 0])

    def test_entropy_at_takes_the_last_sample_not_after_t(self):
        traces = pd.DataFrame({"run_id": [1, 1, 1, 2], "robots": 4, "help_density": 1e-5,
                               "t_s": [0, 60, 120, 0], "single_linkage": [1.0, 2.0, 3.0, 5.0]})
        at = F.entropy_at(traces, 100, "single_linkage").set_index("run_id").entropy
        self.assertEqual(at.to_dict(), {1: 2.0, 2: 5.0})

    def test_experiment_levels_from_the_spec(self):
        d = F.ExperimentData(fake_client(), FORAGING_ID)
        self.assertEqual(d.kind, "foraging")
        self.assertEqual(d.adaptive_policies, ["VARIABLE_DELTA"])
        self.assertEqual(d.density_changes, [(300.0, 0.04)])
        s = F.ExperimentData(fake_client(), SANET_ID)
        self.assertEqual((s.kind, s.sanet_robots, s.duration_s), ("sanet", [4, 8], 600.0))
        self.assertEqual(s.entropy_method, "single_linkage")


if __name__ == "__main__":
    unittest.main()
