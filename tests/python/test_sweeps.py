"""Factor sweeps (issue 11 item 7) in the Python client: submit(instances=), and one column per
factor (named by its path, holding the level's number) in the runs, results and summary
frames; the factor_sweep figure. Against fake stubs and hand-made messages."""

import unittest

from dolsim.client import (comparisons_frame, division_of_labour_result, efficiency_fit,
                           level_texts, parse_comparison, parse_spec, runs_frame,
                           summary_frame)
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


if __name__ == "__main__":
    unittest.main()
