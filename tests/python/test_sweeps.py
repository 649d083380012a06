"""Factor sweeps (issue 11 item 7) in the Python client: submit(instances=), and one column per
factor (named by its path, holding the level's number) in the runs, results and summary
frames; the factor_sweep figure. Against fake stubs and hand-made messages."""

import unittest

from dolsim.client import runs_frame, summary_frame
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


if __name__ == "__main__":
    unittest.main()
