"""Factor sweeps (issue 11 item 7) in the Python client: submit(instances=), and one column per
factor (named by its path, holding the level's number) in the runs, results and summary
frames; the factor_sweep figure. Against fake stubs and hand-made messages."""

import unittest

import numpy as np

from dolsim.client import (comparisons_frame, division_of_labour_result, efficiency_fit,
                           level_texts, parse_comparison, parse_spec, runs_frame,
                           speed_factor_frame, summary_frame)
from dolsim.v1 import analysis_service_pb2 as apb
from dolsim.v1 import service_pb2, summary_pb2
from fakes import fake_client

DELTA = "policyOverrides.variableDelta.delta"
SWEEP = {"name": "sweep", "instances": 20, "seed": 3,
         "factors": [{"path": DELTA, "values": [0.001, 0.02]}],
         "foraging": {"robot": "SBOT", "groupSizes": [2], "densities": [0.01],
                      "policies": ["VARIABLE_DELTA"], "durationS": 60}}


def level(value):
    return dict(path=DELTA, value=f"{value:g}", number=value)


class SweepsTest(unittest.TestCase):
    def test_submit_replaces_the_instance_count_and_keeps_the_factors(self):
        c = fake_client()
        c.submit(SWEEP, instances=2)
        _, req, _ = c.fake.calls[-1]
        self.assertEqual(req.spec.instances, 2)
        self.assertEqual(req.spec.factors[0].path, DELTA)
        self.assertEqual([v.number_value for v in req.spec.factors[0].values], [0.001, 0.02])
        c.submit(SWEEP)
        _, req, _ = c.fake.calls[-1]
        self.assertEqual(req.spec.instances, 20)

    def test_runs_and_summary_have_a_column_per_factor(self):
        runs = [service_pb2.Run(id=i, kind="foraging", policy="VARIABLE_DELTA", instance=i % 2,
                                factor_levels=[level(0.001 if i < 2 else 0.02)])
                for i in range(4)]
        df = runs_frame(runs)
        self.assertEqual(df.attrs["factors"], [DELTA])
        self.assertEqual(list(df[DELTA]), [0.001, 0.001, 0.02, 0.02])
        self.assertEqual(list(runs_frame([service_pb2.Run(id=1)]).columns)[-1], "error")

        s = summary_pb2.ExperimentSummary(groups=[
            summary_pb2.GroupSummary(policy="VARIABLE_DELTA", group_size=2, runs=2,
                                     median_efficiency=e, factor_levels=[level(d)])
            for d, e in [(0.001, 0.1), (0.02, 0.3)]])
        sf = summary_frame(s)
        self.assertEqual(list(sf[DELTA]), [0.001, 0.02])
        self.assertEqual(sf.groupby(DELTA).median_efficiency.first().to_dict(),
                         {0.001: 0.1, 0.02: 0.3})
        # Sec. 4.10's table: a row per cell and speed factor, the cells told apart by level
        for g, d in zip(s.groups, (0.001, 0.02)):
            for f in (1.0, 0.5):
                g.by_speed_factor.add(speed_factor=f, forager_fraction=d * 10 + f, robots=2)
        sp = speed_factor_frame(s)
        self.assertEqual(list(sp[DELTA]), [0.001, 0.001, 0.02, 0.02])
        self.assertEqual(list(sp.forager_fraction), [1.01, 0.51, 1.2, 0.7])

    def test_factor_sweep_draws_every_level(self):
        import io

        import pandas as pd

        from dolsim import figures as F
        from fakes import FORAGING_ID

        d = F.ExperimentData(fake_client(), FORAGING_ID)
        rows = [dict(run_id=i, kind="foraging", policy="VARIABLE_DELTA", group_size=g,
                     density=0.01, instance=k, efficiency=0.001 * (1 + k) * (1 + 10 * delta),
                     **{DELTA: delta})
                for i, (g, delta, k) in enumerate((g, delta, k) for g in (2, 4)
                                                  for delta in (0.001, 0.02) for k in range(4))]
        d.__dict__["_results"] = (pd.DataFrame(rows), pd.DataFrame())
        fig = F.factor_sweep(d)
        self.assertEqual(fig.axes[0].get_xlabel(), DELTA)
        self.assertEqual([t.get_text() for t in fig.axes[0].get_xticklabels()], ["0.001", "0.02"])
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=fig.dpi)
        self.assertGreater(len(buf.getvalue()), 5000)
        with self.assertRaisesRegex(ValueError, "not a factor"):
            F.factor_sweep(d, factor="radio.rangeM")


    def test_fit_compare_and_division_of_labour_frames_have_a_column_per_factor(self):
        m = apb.EfficiencyModel(experiment_id=1, fits=[
            apb.PolicyEfficiencyFit(policy=p, alpha=apb.ParameterEstimate(value=a),
                                    n_input=8, factor_levels=[level(d)],
                                    qq=[apb.QuantilePoint(theoretical=0, sample=0)] * 3)
            for p, d, a in [("VARIABLE_DELTA", 0.001, 0.5), ("VARIABLE_DELTA", 0.02, 0.7),
                            ("ALWAYS_OUT", 0.001, 0.9)]],
            crossovers=[apb.EfficiencyCrossover(policy_a="VARIABLE_DELTA", policy_b="ALWAYS_OUT",
                                                c=0.05, k=0.5, factor_levels=[level(0.001)])])
        fit = efficiency_fit(m)
        self.assertEqual(list(fit.table[DELTA]), [0.001, 0.02, 0.001])
        self.assertEqual(fit.table.attrs["factors"], [DELTA])
        self.assertEqual(fit.fit_of("VARIABLE_DELTA", at={DELTA: 0.02}).alpha, 0.7)
        self.assertEqual(fit.fit_of("variable_delta").alpha, 0.5)
        with self.assertRaises(KeyError):
            fit.fit_of("ALWAYS_OUT", at={DELTA: 0.02})
        self.assertEqual(list(fit.qq[DELTA]), [0.001] * 3 + [0.02] * 3 + [0.001] * 3)
        self.assertEqual(list(fit.crossovers[DELTA]), [0.001])
        self.assertIsNone(fit.crossover)

        g = apb.GroupComparisons(results=[apb.TestOutcome(test="Sign", groups=[
            apb.GroupValues(label="VARIABLE_DELTA " + DELTA + "=0.001", experiment_id=1,
                            factor_levels=[level(0.001)]),
            apb.GroupValues(label="experiment 2: ALWAYS_OUT", experiment_id=2)])])
        row = comparisons_frame(g).iloc[0]
        self.assertEqual(row.group_levels, (DELTA + "=0.001", ""))
        self.assertEqual(row.group_experiments, (1, 2))

        d = apb.DivisionOfLabour(cells=[
            apb.CellDivisionOfLabour(policy="VARIABLE_DELTA", group_size=2, density=0.01,
                                     factor_levels=[level(v)],
                                     proportions=[apb.ClassProportions(t_s=t) for t in (0, 60)],
                                     tl_counts=[1, 2, 3])
            for v in (0.001, 0.02)],
            forager_tables=[apb.ForagerTable(policy="VARIABLE_DELTA",
                                             factor_levels=[level(0.02)])])
        dol = division_of_labour_result(d)
        self.assertEqual(list(dol.proportions[DELTA]), [0.001, 0.001, 0.02, 0.02])
        self.assertEqual(list(dol.tl[DELTA]), [0.001] * 3 + [0.02] * 3)
        self.assertEqual(list(dol.forager_tables), ["VARIABLE_DELTA at " + DELTA + "=0.02"])

    def test_requests_name_levels_as_path_equals_value(self):
        self.assertEqual(level_texts({DELTA: 0.005, "arenaOverrides.x": True}),
                         [DELTA + "=0.005", "arenaOverrides.x=true"])
        self.assertEqual(level_texts([DELTA + "=0.02"]), [DELTA + "=0.02"])
        self.assertEqual(level_texts(None), [])
        c = parse_comparison({"test": "sign", "groups": [
            {"policy": "variable_delta", "factor_levels": {DELTA: 0.001}},
            {"policy": "ALWAYS_OUT", "experiment_id": 7}]})
        self.assertEqual(list(c.groups[0].factor_levels), [DELTA + "=0.001"])
        self.assertEqual(c.groups[1].experiment_id, 7)
        c = fake_client()
        c.fit_proto(1, factor_levels={DELTA: 0.02})
        _, req, _ = c.fake.calls[-1]
        self.assertEqual(list(req.factor_levels), [DELTA + "=0.02"])


    def test_figures_draw_one_factor_cell(self):
        import pandas as pd
        from matplotlib.figure import Figure

        from dolsim import figures as F
        from fakes import FORAGING_ID

        c = fake_client()
        d = F.ExperimentData(c, FORAGING_ID)
        e = service_pb2.Experiment(id=FORAGING_ID)
        e.spec.CopyFrom(parse_spec(SWEEP))
        d.__dict__["experiment"] = e
        runs = pd.DataFrame({"id": [1, 2, 3, 4], "state": ["SUCCEEDED"] * 4,
                             DELTA: [0.001, 0.001, 0.02, 0.02]})
        runs.attrs["factors"] = [DELTA]
        d.__dict__["runs"] = runs
        self.assertEqual(d.factor_combinations(), [{DELTA: 0.001}, {DELTA: 0.02}])
        high = d.at({"foraging." + DELTA: 0.02})
        self.assertEqual(list(high.runs.id), [3, 4])
        self.assertEqual(high.levels_label, f" at {DELTA}=0.02")
        with self.assertRaisesRegex(ValueError, "not a factor"):
            d.at({"radio.rangeM": 1}).runs
        s = summary_pb2.ExperimentSummary(groups=[
            summary_pb2.GroupSummary(policy="VARIABLE_DELTA", factor_levels=[level(v)])
            for v in (0.001, 0.02)])
        d.client.summary_proto = lambda _id: s
        self.assertEqual([g.factor_levels[0].value for g in high.summary_proto.groups], ["0.02"])
        high._fit  # asks the server for the cell's fit
        fits = [req for name, req, _ in c.fake.calls if name == "FitEfficiencyModel"]
        self.assertEqual(list(fits[-1].factor_levels), [DELTA + "=0.02"])

        def figure(data):
            fig = Figure()
            fig.suptitle(f"{len(data.runs)} runs")
            return fig
        figs = F.by_level(figure, d)
        self.assertEqual(list(figs), [((DELTA, 0.001),), ((DELTA, 0.02),)])
        self.assertEqual(figs[((DELTA, 0.02),)]._suptitle.get_text(), f"2 runs at {DELTA}=0.02")


def _ys(ax) -> np.ndarray:
    """Every y value drawn in a panel by lines (boxes' medians, whiskers, caps, fliers, markers,
    curves) and horizontal segments."""
    ys = [np.asarray(line.get_ydata(), float) for line in ax.lines]
    for coll in ax.collections:
        for seg in getattr(coll, "get_segments", lambda: [])():
            ys.append(np.asarray(seg, float)[:, 1])
    return np.concatenate(ys) if ys else np.array([])


def _bar_heights(ax, colour) -> list:
    """Heights of the bars of one face colour (a grey level as matplotlib takes it)."""
    from matplotlib.colors import to_rgba
    want = to_rgba(colour)
    return [p.get_height() for p in ax.patches
            if hasattr(p, "get_height") and p.get_facecolor() == want]


class SweepFiguresTest(unittest.TestCase):
    """Every figure of a sweep keeps the factor levels apart: a row of panels (or its rows) per
    level, each drawn from that level's runs or asked for at that level. The fake sweeps' levels
    give answers far apart (fakes.py), so a pooled panel would hold both."""

    def setUp(self):
        from dolsim import figures as F
        from fakes import SANET_SWEEP_ID, SWEEP_ID
        self.F = F
        self.client = fake_client()
        self.d = F.ExperimentData(self.client, SWEEP_ID)
        self.s = F.ExperimentData(self.client, SANET_SWEEP_ID)

    def rows(self, fig, per_row):
        """The figure's panels (colour bars left out) in rows of per_row."""
        axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
        self.assertEqual(len(axes) % per_row, 0)
        return [axes[i:i + per_row] for i in range(0, len(axes), per_row)]

    def assert_rows_named(self, rows, labels, where=lambda ax: ax.get_title()):
        for row, label in zip(rows, labels, strict=True):
            for ax in row:
                self.assertIn(label, where(ax))

    def test_the_blocks_are_the_free_factor_cells(self):
        blocks = self.d.level_blocks()
        self.assertEqual([label for label, _ in blocks], ["delta = 0.001", "delta = 0.02"])
        self.assertEqual([len(b.runs) for _, b in blocks], [16, 16])
        self.assertIs(blocks[1][1], self.d.at({DELTA: 0.02}))  # made once
        high = self.d.at({DELTA: 0.02})
        self.assertEqual(high.level_blocks(), [("", high)])
        # the cells filter the experiment's results, fetched once
        self.assertEqual(set(high.run_results[DELTA]), {0.02})
        for _, b in blocks:
            b.run_results
        n = sum(1 for name, _, _ in self.client.fake.calls if name == "GetRunResult")
        self.assertEqual(n, 32)

    def test_efficiency_figures_have_a_row_per_level(self):
        F = self.F
        for fig, per_row in ((F.efficiency_boxplots(self.d), 1),  # VD only: always-out is control
                             (F.efficiency_comparison(self.d), 2)):  # G = 2, 4
            rows = self.rows(fig, per_row)
            self.assert_rows_named(rows, ["delta = 0.001", "delta = 0.02"])
            low, high = (np.concatenate([_ys(ax) for ax in row]) for row in rows)
            # efficiency = prey / (500 G): 1-2 prey at 0.001, 8-9 at 0.02
            self.assertTrue(len(low) and len(high))
            self.assertLess(low.max(), 0.0025)
            self.assertGreater(high.min(), 0.0035)
            self.assertIn("per level of delta", fig._suptitle.get_text())
        one = F.efficiency_boxplots(self.d.at({DELTA: 0.02}))
        self.assertEqual(len(one.axes), 1)
        self.assertGreater(_ys(one.axes[0]).min(), 0.0035)

    def test_division_of_labour_figures_have_a_row_per_level(self):
        F = self.F
        loafers = F.CLASS_COLOURS["loafer"]
        rows = self.rows(F.division_of_labour_bars(self.d), 1)
        self.assert_rows_named(rows, ["delta = 0.001", "delta = 0.02"])
        # summary: loafers 0.7 at 0.001, 0.1 at 0.02, in each of the 2 x 2 cells
        self.assertEqual(_bar_heights(rows[0][0], loafers), [0.7] * 4)
        self.assertEqual(_bar_heights(rows[1][0], loafers), [0.1] * 4)

        fig = F.division_of_labour_change(self.d)
        rows = self.rows(fig, 2)
        self.assert_rows_named(rows, ["delta = 0.001", "delta = 0.02"])
        forager = F.CLASS_COLOURS["forager"]
        for ax in rows[0]:  # at the end: every robot a loafer at 0.001, a forager at 0.02
            self.assertEqual(_bar_heights(ax, loafers)[-1], 1.0)
        for ax in rows[1]:
            self.assertEqual(_bar_heights(ax, forager)[-1], 1.0)
        asked = [list(r.factor_levels) for n, r, _ in self.client.fake.calls
                 if n == "GetDivisionOfLabour"]
        self.assertEqual(asked, [[DELTA + "=0.001"], [DELTA + "=0.02"]])

        rows = self.rows(F.most_active_percentage(self.d), 2)
        self.assert_rows_named(rows, ["delta = 0.001", "delta = 0.02"])
        for r, row in enumerate(rows):
            for ax in row:  # no robot most active at 0.001, every one at 0.02
                curve = [line for line in ax.lines if line.get_label().startswith("VARIABLE")]
                self.assertEqual(len(curve), 1)
                self.assertEqual(set(curve[0].get_ydata()), {0.0} if r == 0 else {100.0})

    def test_tl_distributions_have_rows_per_level(self):
        rows = self.rows(self.F.tl_distributions(self.d), 2)  # D = 0.01, 0.02
        self.assertEqual(len(rows), 4)  # G = 2, 4 at each level
        self.assert_rows_named(rows, ["G = 2\ndelta = 0.001", "G = 4\ndelta = 0.001",
                                      "G = 2\ndelta = 0.02", "G = 4\ndelta = 0.02"],
                               where=lambda ax: rows_label(rows, ax))
        vd = self.F.RULE_GREYS[0]
        for r, row in enumerate(rows):
            for ax in row:  # T_l = 1/P_l: 667 s (the last interval) at 0.001, 20 s at 0.02
                h = _bar_heights(ax, vd)
                self.assertEqual(h, [0.0] * 6 + [1.0] if r < 2 else [1.0] + [0.0] * 6)

    def test_heat_maps_ask_for_each_level(self):
        F = self.F
        for fig, rows_per_level in ((F.pl_heatmaps(self.d), 2), (F.tl_dynamics(self.d), 2)):
            axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
            per_row = len(axes) // (2 * rows_per_level)  # densities, or the rules (VD)
            rows = self.rows(fig, per_row)
            self.assertEqual(len(rows), 2 * rows_per_level)
            for r, row in enumerate(rows):
                low = r < rows_per_level
                self.assertIn("delta = 0.001" if low else "delta = 0.02", row[0].get_ylabel())
                for ax in row:
                    mesh = ax.collections[0].get_array().reshape(-1, ax.collections[0]
                                                                 .get_coordinates().shape[1] - 1)
                    filled = sorted(set(np.nonzero(mesh.sum(axis=1))[0]))
                    self.assertEqual(filled, [0] if low else [mesh.shape[0] - 1])
        asked = {tuple(r.factor_levels) for n, r, _ in self.client.fake.calls
                 if n == "GetPlDistribution"}
        self.assertEqual(asked, {(DELTA + "=0.001",), (DELTA + "=0.02",)})

    def test_qq_has_a_row_per_level_of_that_levels_fit(self):
        fig = self.F.efficiency_qq(self.d)
        rows = self.rows(fig, 2)
        self.assert_rows_named(rows, ["delta = 0.001", "delta = 0.02"])
        for row in rows:
            for ax in row:  # the level's 8 runs, not the 16 of both
                self.assertIn("n = 8", ax.get_title())
                self.assertEqual(len(ax.lines[0].get_xdata()), 8)
        fits = [r for n, r, _ in self.client.fake.calls if n == "FitEfficiencyModel"]
        self.assertEqual(len(fits), 1)  # one fit, a row per policy and factor cell

    def test_sanet_figures_have_a_row_per_level(self):
        F = self.F
        rows = self.rows(F.entropy_boxplots(self.s), 1)  # the run lasts 600 s: t = 120 s only
        self.assert_rows_named(rows, ["rangeM = 10", "rangeM = 20"])
        low, high = _ys(rows[0][0]), _ys(rows[1][0])
        self.assertLess(low.max(), 3.0)  # entropy and bounds about 1 at 10 m, 11 at 20 m
        self.assertGreater(high.min(), 10.0)

        rows = self.rows(F.task_final_distributions(self.s), 4)
        self.assertEqual(len(rows), 4)  # two help densities at each level
        for r, row in enumerate(rows):
            self.assertIn("rangeM = 10" if r < 2 else "rangeM = 20", row[0].get_ylabel())
            t1 = [p.get_height() for p in row[0].patches]  # P(T1): 0.05 at 10 m, 0.95 at 20 m
            self.assertEqual(int(np.argmax(t1)), 0 if r < 2 else 9)
            self.assertEqual(max(t1), 1.0)

        rows = self.rows(F.task_dynamics(self.s), 4)
        self.assertEqual(len(rows), 4)
        for r, row in enumerate(rows):
            self.assertIn("rangeM = 10" if r < 2 else "rangeM = 20", row[0].get_ylabel())
            mesh = row[0].collections[0].get_array()
            nv = row[0].collections[0].get_coordinates().shape[0] - 1
            filled = sorted(set(np.nonzero(mesh.reshape(nv, -1).sum(axis=1))[0]))
            self.assertEqual(filled, [0] if r < 2 else [nv - 1])

    def test_a_static_sweep_is_refused_for_fig_4_16(self):
        from fakes import FORAGING_ID
        d = self.F.ExperimentData(self.client, FORAGING_ID)
        self.assertIsNone(self.F.check_static_pairing(d, self.F.ExperimentData(self.client, 3)))
        self.assertIn("is a sweep", self.F.check_static_pairing(d, self.d) or "")


def rows_label(rows, ax) -> str:
    """The y label of the first panel of ax's row."""
    return next(row for row in rows if ax in row)[0].get_ylabel()


if __name__ == "__main__":
    unittest.main()
