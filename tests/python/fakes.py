"""Fake dolsimd stubs for the Python client's unit tests: the generated messages, no server.

FakeService holds one foraging experiment (id 1: VD + always-out, G 1/2/4, D 0.01/0.02, a
density change at 300 s, 2 instances, 600 s), one SANET experiment (id 2: robots 4/8, help
densities 12.5e-6/25e-6, 2 instances, 600 s) and a static partner of experiment 1 for Fig. 4.16
(id 3: D 0.04, no runs, only GetDivisionOfLabour), and two sweeps (ExperimentSpec.factors) whose
levels give answers far apart, so that a figure that pooled them would show it: id 4, experiment
1's design at VD's delta 0.001 and 0.02 (G 2/4; few prey, loafers and short rest times at 0.001,
many prey, foragers at 0.02), and id 5, SANET at radio range 10 and 20 m (entropy about 1 and
11). Every call is recorded in `calls` as
(method, request copy, timeout). The AnalysisService calls compute their answers from the fake
runs (a numpy least-squares fit, echoed comparisons, class shares of the final P_l).
"""

from __future__ import annotations

import itertools

import grpc
import numpy as np

from dolsim.client import Client
from dolsim.v1 import analysis_service_pb2 as apb
from dolsim.v1 import service_pb2, spec_pb2, summary_pb2


class FakeRpcError(grpc.RpcError):
    def __init__(self, code, details):
        super().__init__(details)
        self._code, self._details = code, details

    def code(self):
        return self._code

    def details(self):
        return self._details


class _Method:
    """A stub method: callable, with .future() like grpc's unary-unary callables."""

    def __init__(self, service, name, fn):
        self.service, self.name, self.fn = service, name, fn

    def __call__(self, request, timeout=None):
        copy = type(request)()
        copy.CopyFrom(request)
        self.service.calls.append((self.name, copy, timeout))
        return self.fn(request)

    def future(self, request, timeout=None):
        outer = self

        class _Future:
            def result(self):
                return outer(request, timeout)

        return _Future()


FORAGING_ID, SANET_ID, STATIC_ID, SWEEP_ID, SANET_SWEEP_ID = 1, 2, 3, 4, 5
DURATION_S = 600.0
DELTA = "policyOverrides.variableDelta.delta"
RANGE = "radio.rangeM"
SWEEP_LEVELS = {SWEEP_ID: (DELTA, [0.001, 0.02]), SANET_SWEEP_ID: (RANGE, [10.0, 20.0])}


def level_msg(path, value):
    return spec_pb2.FactorLevel(path=path, value=f"{value:g}", number=value)


def requested_levels(req) -> dict:
    """A request's factor_levels ("path=value" texts) as {path: number}."""
    out = {}
    for text in req.factor_levels:
        path, _, value = text.partition("=")
        out[path] = float(value)
    return out


def at_levels(item, levels: dict) -> bool:
    """Whether a message with factor_levels is at every one of `levels`."""
    have = {l.path: l.number for l in item.factor_levels}
    return all(have.get(p) == v for p, v in levels.items())


def sweep_spec():
    s = foraging_spec()
    s.name = "fake-sweep"
    del s.foraging.group_sizes[:]
    s.foraging.group_sizes.extend([2, 4])
    f = s.factors.add(path=DELTA)
    for v in SWEEP_LEVELS[SWEEP_ID][1]:
        f.values.add(number_value=v)
    return s


def sanet_sweep_spec():
    s = sanet_spec()
    s.name = "fake-sanet-sweep"
    del s.sanet.robots[:]
    s.sanet.robots.extend([4])
    f = s.factors.add(path=RANGE)
    for v in SWEEP_LEVELS[SANET_SWEEP_ID][1]:
        f.values.add(number_value=v)
    return s


def foraging_spec():
    s = spec_pb2.ExperimentSpec(name="fake-foraging", seed=1, instances=2)
    f = s.foraging
    f.robot = spec_pb2.SBOT
    f.group_sizes.extend([1, 2, 4])
    f.densities.extend([0.01, 0.02])
    f.density_changes.add(at_s=300, density=0.04)
    f.policies.extend([spec_pb2.VARIABLE_DELTA, spec_pb2.ALWAYS_OUT])
    f.duration_s = DURATION_S
    return s


def static_spec():
    """Experiment 3: the final density of experiment 1's change (0.04) from the start, VD only,
    no runs; GetDivisionOfLabour answers every robot a forager at every time."""
    s = spec_pb2.ExperimentSpec(name="fake-static", seed=3, instances=2)
    f = s.foraging
    f.robot = spec_pb2.SBOT
    f.group_sizes.extend([2, 4])
    f.densities.extend([0.04])
    f.policies.extend([spec_pb2.VARIABLE_DELTA])
    f.duration_s = DURATION_S
    return s


def sanet_spec():
    s = spec_pb2.ExperimentSpec(name="fake-sanet", seed=2, instances=2)
    s.sanet.robots.extend([4, 8])
    s.sanet.help_densities.extend([12.5e-6, 25e-6])
    s.sanet.duration_s = DURATION_S
    s.sanet.measurement.snapshot_period_s = 60
    return s


class FakeService:
    """Both services' methods; `pl_page_size` caps points per GetPlTrace response (paging) and
    `chunk` points per streamed chunk."""

    def __init__(self, pl_page_size=7, chunk=3, runs_page_size=5, snapshot_page_size=11):
        self.calls = []
        self.pl_page_size, self.chunk = pl_page_size, chunk
        self.runs_page_size, self.snapshot_page_size = runs_page_size, snapshot_page_size
        self.errors = {}  # method -> FakeRpcError raised by it
        self.watch_script = None  # list of lists of events (one per stream) or exceptions
        self.robot = spec_pb2.SBOT  # experiment 1's robot and (None: VD, always-out) policies
        self.policies = None
        rng = np.random.default_rng(7)
        self.runs = []
        self.results = {}
        run_id = itertools.count(1)
        idx = itertools.count()
        for policy in ["VARIABLE_DELTA", "ALWAYS_OUT"]:
            for g in [1, 2, 4]:
                for d in [0.01, 0.02]:
                    for inst in range(2):
                        r = service_pb2.Run(id=next(run_id), experiment_id=FORAGING_ID,
                                            run_index=next(idx), state=service_pb2.SUCCEEDED,
                                            policy=policy, robot="SBOT", physics="PLANAR",
                                            group_size=g, density=d, instance=inst,
                                            simulated_s=DURATION_S, kind="foraging")
                        self.runs.append(r)
                        res = service_pb2.RunResult(run_id=r.id, prey_appeared=10,
                                                    prey_retrieved=int(rng.integers(0, 10)),
                                                    group_duty_time_s=500.0 * g,
                                                    simulated_s=DURATION_S)
                        res.efficiency = res.prey_retrieved / res.group_duty_time_s
                        for k in range(g):
                            pl = 1.0 if policy == "ALWAYS_OUT" else float(
                                rng.choice([0.0015, 0.02, 0.05]))
                            cls = "FORAGER" if pl > 0.042 else "LOAFER" if pl < 0.007 else "UNDECIDED"
                            res.robots.add(robot=k, speed_factor=1.0, retrieved=1, failures=1,
                                           duty_time_s=400.0, final_pl=pl,
                                           final_mean_rest_s=1.0 / pl, final_class=cls)
                        self.results[r.id] = res
        self.sanet_runs = []
        idx = itertools.count()
        for robots in [4, 8]:
            for hd in [12.5e-6, 25e-6]:
                for inst in range(2):
                    r = service_pb2.Run(id=next(run_id), experiment_id=SANET_ID,
                                        run_index=next(idx), state=service_pb2.SUCCEEDED,
                                        kind="sanet", robots=robots, help_density=hd,
                                        instance=inst, simulated_s=DURATION_S)
                    self.sanet_runs.append(r)
                    res = service_pb2.RunResult(run_id=r.id, simulated_s=DURATION_S)
                    res.sanet.motes, res.sanet.robots = 25, robots
                    res.sanet.lower_bound, res.sanet.upper_bound_estimate = 0.5, 9.0
                    self.results[r.id] = res
        self.runs[3].state = service_pb2.FAILED  # left out of results
        # Experiment 4: the low delta retrieves 1-2 prey and its robots loaf (P_l 0.0015), the
        # high one 8-9 prey and they forage (P_l 0.05); always-out follows the same split.
        self.sweep_runs = []
        idx = itertools.count()
        for delta in SWEEP_LEVELS[SWEEP_ID][1]:
            high = delta > 0.01
            for policy in ["VARIABLE_DELTA", "ALWAYS_OUT"]:
                for g in [2, 4]:
                    for d in [0.01, 0.02]:
                        for inst in range(2):
                            r = service_pb2.Run(id=next(run_id), experiment_id=SWEEP_ID,
                                                run_index=next(idx), state=service_pb2.SUCCEEDED,
                                                policy=policy, robot="SBOT", physics="PLANAR",
                                                group_size=g, density=d, instance=inst,
                                                simulated_s=DURATION_S, kind="foraging",
                                                factor_levels=[level_msg(DELTA, delta)])
                            self.sweep_runs.append(r)
                            res = service_pb2.RunResult(
                                run_id=r.id, prey_appeared=10,
                                prey_retrieved=(8 if high else 1) + inst,
                                group_duty_time_s=500.0 * g, simulated_s=DURATION_S)
                            res.efficiency = res.prey_retrieved / res.group_duty_time_s
                            pl = 0.05 if high else 0.0015
                            for k in range(g):
                                res.robots.add(robot=k, speed_factor=1.0, retrieved=1,
                                               failures=1, duty_time_s=400.0, final_pl=pl,
                                               final_mean_rest_s=1.0 / pl,
                                               final_class="FORAGER" if high else "LOAFER")
                            self.results[r.id] = res
        # Experiment 5: entropy about 1 at range 10 m, about 11 at 20 m.
        self.sanet_sweep_runs = []
        idx = itertools.count()
        for rng_m in SWEEP_LEVELS[SANET_SWEEP_ID][1]:
            for hd in [12.5e-6, 25e-6]:
                for inst in range(2):
                    r = service_pb2.Run(id=next(run_id), experiment_id=SANET_SWEEP_ID,
                                        run_index=next(idx), state=service_pb2.SUCCEEDED,
                                        kind="sanet", robots=4, help_density=hd, instance=inst,
                                        simulated_s=DURATION_S,
                                        factor_levels=[level_msg(RANGE, rng_m)])
                    self.sanet_sweep_runs.append(r)
                    res = service_pb2.RunResult(run_id=r.id, simulated_s=DURATION_S)
                    res.sanet.motes, res.sanet.robots = 25, 4
                    self.results[r.id] = res

    def runs_of(self, eid):
        return {FORAGING_ID: self.runs, SANET_ID: self.sanet_runs, SWEEP_ID: self.sweep_runs,
                SANET_SWEEP_ID: self.sanet_sweep_runs}.get(eid, [])

    def run_level(self, run) -> float | None:
        """A sweep run's level (None outside the sweeps)."""
        return run.factor_levels[0].number if len(run.factor_levels) else None

    # --- ExperimentService ---
    def experiment_msg(self, eid):
        if eid == FORAGING_ID:
            runs, spec = self.runs, foraging_spec()
            spec.foraging.robot = self.robot
            if self.policies is not None:
                del spec.foraging.policies[:]
                spec.foraging.policies.extend(self.policies)
        elif eid == SANET_ID:
            runs, spec = self.sanet_runs, sanet_spec()
        elif eid == STATIC_ID:
            runs, spec = [], static_spec()
        elif eid == SWEEP_ID:
            runs, spec = self.sweep_runs, sweep_spec()
        elif eid == SANET_SWEEP_ID:
            runs, spec = self.sanet_sweep_runs, sanet_sweep_spec()
        else:
            raise FakeRpcError(grpc.StatusCode.NOT_FOUND, f"experiment {eid} not found")
        return service_pb2.Experiment(id=eid, name=spec.name, state=service_pb2.SUCCEEDED,
                                      spec=spec, runs_total=len(runs),
                                      runs_succeeded=len(runs), progress=1.0)

    def SubmitExperiment(self, req):
        return service_pb2.Experiment(id=42, name=req.spec.name, spec=req.spec,
                                      state=service_pb2.QUEUED)

    def GetExperiment(self, req):
        return self.experiment_msg(req.id)

    def ListRuns(self, req):
        runs = self.runs_of(req.experiment_id)
        start = int(req.page_token or 0)
        end = start + self.runs_page_size
        return service_pb2.ListRunsResponse(runs=runs[start:end],
                                            next_page_token=str(end) if end < len(runs) else "")

    def WatchExperiment(self, req):
        stream = self.watch_script.pop(0)
        for item in stream:
            if isinstance(item, Exception):
                raise item
            yield item

    # --- TraceService ---
    def GetRunResult(self, req):
        for r in self.runs + self.sanet_runs + self.sweep_runs + self.sanet_sweep_runs:
            if r.id == req.run_id and r.state != service_pb2.SUCCEEDED:
                raise FakeRpcError(grpc.StatusCode.FAILED_PRECONDITION, "not succeeded")
        return self.results[req.run_id]

    def pl_points(self, req):
        """Robots 0..2, a point every 10 s from 0 to 100 s; T_l only for robot 2."""
        pts = []
        for robot in range(3):
            if req.HasField("robot") and robot != req.robot:
                continue
            for t in range(0, 101, 10):
                p = service_pb2.PlPoint(robot=robot, t_s=float(t), pl=0.033 + 0.001 * t)
                if robot == 2:
                    p.tl_s = 30.0 + t
                pts.append(p)
        return pts

    def GetPlTrace(self, req):
        pts = self.pl_points(req)
        start = int(req.page_token or 0)
        page = pts[start:start + self.pl_page_size]
        end = start + len(page)
        for i in range(0, len(page), self.chunk):
            chunk = service_pb2.PlTraceChunk(points=page[i:i + self.chunk])
            if i + self.chunk >= len(page) and end < len(pts):
                chunk.next_page_token = str(end)
            yield chunk

    def GetExperimentSummary(self, req):
        s = summary_pb2.ExperimentSummary(experiment_id=req.experiment_id, runs=23,
                                          wall_seconds=3.0, simulated_seconds=13800.0)
        if req.experiment_id == SWEEP_ID:  # class shares and efficiency far apart per level
            for delta in SWEEP_LEVELS[SWEEP_ID][1]:
                high = delta > 0.01
                for policy in ["VARIABLE_DELTA", "ALWAYS_OUT"]:
                    for g in [2, 4]:
                        for d in [0.01, 0.02]:
                            s.groups.add(policy=policy, robot="SBOT", group_size=g, density=d,
                                         runs=2, median_efficiency=0.008 if high else 0.001,
                                         forager_fraction=0.8 if high else 0.1,
                                         undecided_fraction=0.1 if high else 0.2,
                                         loafer_fraction=0.1 if high else 0.7,
                                         classified_by="P_L",
                                         factor_levels=[level_msg(DELTA, delta)])
            return s
        if req.experiment_id == SANET_SWEEP_ID:
            for rng_m in SWEEP_LEVELS[SANET_SWEEP_ID][1]:
                for hd in [12.5e-6, 25e-6]:
                    b = 10.0 if rng_m > 15 else 0.0
                    s.sanet_groups.add(robots=4, help_density=hd, runs=2, lower_bound=0.5 + b,
                                       upper_bound_estimate=2.0 + b, delivery_ratio=0.8,
                                       factor_levels=[level_msg(RANGE, rng_m)])
            return s
        if req.experiment_id == SANET_ID:
            for robots in [4, 8]:
                for hd in [12.5e-6, 25e-6]:
                    g = s.sanet_groups.add(robots=robots, help_density=hd, runs=2, lower_bound=0.5,
                                           upper_bound_estimate=9.0, delivery_ratio=0.8)
                    for t in (0, 120, 600):
                        g.median_entropy[t] = 1.0 + t / 600
            return s
        for policy in ["VARIABLE_DELTA", "ALWAYS_OUT"]:
            for g in [1, 2, 4]:
                for d in [0.01, 0.02]:
                    row = s.groups.add(policy=policy, robot="SBOT", group_size=g, density=d,
                                       runs=2, median_efficiency=0.01, median_performance=5,
                                       forager_fraction=0.5, undecided_fraction=0.2,
                                       loafer_fraction=0.3, classified_by="P_L",
                                       most_active_fraction=0.4)
                    if d == 0.02:
                        row.median_relative_performance = 0.5
        return s

    def GetPlDistribution(self, req):
        if req.policy not in ("VARIABLE_DELTA", "ALWAYS_OUT"):
            raise FakeRpcError(grpc.StatusCode.INVALID_ARGUMENT, "policy: not a level")
        nt = int(DURATION_S / (req.time_bin_s or 100))
        nv = req.value_bins or 20
        lo = req.value_min if req.HasField("value_min") else 0.0
        hi = req.value_max if req.HasField("value_max") else (
            700.0 if req.value == req.MEAN_REST_S else 0.05)
        d = service_pb2.PlDistribution(runs=2)
        d.time_edges_s.extend(np.linspace(0, DURATION_S, nt + 1))
        d.value_edges.extend(np.linspace(lo, hi, nv + 1))
        if req.experiment_id == SWEEP_ID:  # every robot in the lowest bin at 0.001, the top at 0.02
            levels = [v for v in SWEEP_LEVELS[SWEEP_ID][1]
                      if requested_levels(req).get(DELTA, v) == v]
            for t in range(nt):
                d.counts.add(counts=[sum(1 for lv in levels
                                         if v == (nv - 1 if lv > 0.01 else 0))
                                     for v in range(nv)])
            return d
        for t in range(nt):
            d.counts.add(counts=[(t + v) % 3 for v in range(nv)])
        return d

    def GetEntropyTrace(self, req):
        tr = service_pb2.EntropyTrace(run_id=req.run_id)
        for t in range(0, int(DURATION_S) + 1, 60):
            tr.points.add(t_s=t, single_linkage=1 + t / 600 + req.run_id * 0.01,
                          balch_cu=2 + t / 600)
        run = next((r for r in self.sanet_sweep_runs if r.id == req.run_id), None)
        if run is not None and self.run_level(run) > 15:
            for p in tr.points:
                p.single_linkage += 10
        return tr

    def GetTaskSnapshots(self, req):
        snaps = []
        run = next(r for r in self.sanet_runs + self.sanet_sweep_runs if r.id == req.run_id)
        level = self.run_level(run)
        for t in range(0, int(DURATION_S) + 1, 60):
            if req.HasField("from_s") and t < req.from_s:
                continue
            for a in range(25 + run.robots):
                s = service_pb2.TaskSnapshot(t_s=t, agent=a, kind="MOTE" if a < 25 else "ROBOT",
                                             x_m=a, y_m=a)
                p = np.array([1.0 + a % 4, 1.0, 1.0, 0.5])
                if level is not None:  # P(T1) 0.05 at range 10 m, 0.95 at 20 m
                    p = np.array([0.95, 0.05 / 3, 0.05 / 3, 0.05 / 3]) if level > 15 else \
                        np.array([0.05, 0.95 / 3, 0.95 / 3, 0.95 / 3])
                s.p.extend(p / p.sum())
                snaps.append(s)
        start = int(req.page_token or 0)
        end = start + self.snapshot_page_size
        return service_pb2.TaskSnapshots(snapshots=snaps[start:end],
                                         next_page_token=str(end) if end < len(snaps) else "")

    def GetTaskDistribution(self, req):
        nt = int(DURATION_S / (req.time_bin_s or 600))
        nv = req.value_bins or 20
        d = service_pb2.TaskDistribution(runs=2)
        d.time_edges_s.extend(np.linspace(0, DURATION_S, nt + 1))
        d.value_edges.extend(np.linspace(0, 1, nv + 1))
        levels = [v for v in SWEEP_LEVELS[SANET_SWEEP_ID][1]
                  if requested_levels(req).get(RANGE, v) == v]
        for k, name in enumerate(["T1_TEMPERATURE", "T2_SOUND", "T3_VIDEO", "T4_HELP"]):
            task = d.tasks.add(task=name)
            for t in range(nt):
                if req.experiment_id == SANET_SWEEP_ID:  # the lowest bin at 10 m, the top at 20 m
                    task.counts.add(counts=[sum(1 for lv in levels
                                                if v == (nv - 1 if lv > 15 else 0))
                                            for v in range(nv)])
                else:
                    task.counts.add(counts=[(t * k + v) % 4 for v in range(nv)])
        return d


    # --- AnalysisService ---
    def _foraging_only(self, eid):
        if eid == SANET_ID:
            raise FakeRpcError(grpc.StatusCode.FAILED_PRECONDITION,
                               f"experiment {eid} is a SANET experiment")
        if eid == SANET_SWEEP_ID:
            raise FakeRpcError(grpc.StatusCode.FAILED_PRECONDITION,
                               f"experiment {eid} is a SANET experiment")
        if eid not in (FORAGING_ID, STATIC_ID, SWEEP_ID):
            raise FakeRpcError(grpc.StatusCode.NOT_FOUND, f"experiment {eid} not found")

    def _done(self, eid=FORAGING_ID, levels=None):
        """The experiment's succeeded runs at `levels` ({path: number}; None: all)."""
        return [r for r in self.runs_of(eid) if r.state == service_pb2.SUCCEEDED
                and at_levels(r, levels or {})]

    def _cells_of_levels(self, req):
        """[(factor_levels messages, runs)]: one per level of the experiment's sweep that the
        request keeps ([([], runs)] outside the sweeps)."""
        if req.experiment_id not in SWEEP_LEVELS:
            return [([], self._done(req.experiment_id))]
        path, values = SWEEP_LEVELS[req.experiment_id]
        wanted = requested_levels(req)
        return [([level_msg(path, v)], self._done(req.experiment_id, {path: v}))
                for v in values if wanted.get(path, v) == v]

    def FitEfficiencyModel(self, req):
        self._foraging_only(req.experiment_id)
        policies = list(req.policies) or ["VARIABLE_DELTA", "ALWAYS_OUT"]
        m = apb.EfficiencyModel(experiment_id=req.experiment_id,
                                confidence=req.confidence if req.HasField("confidence") else 0.95,
                                outlier_threshold=3.5, outlier_passes=1,
                                outlier_rule="points with |internally studentised residual| > "
                                             "3.5 dropped and the model refitted, 1 pass")
        for levels, cell_runs in self._cells_of_levels(req):
            self._fit_cell(req, m, policies, levels, cell_runs)
        if len(policies) == 2 and "ALWAYS_OUT" in policies and req.experiment_id != SWEEP_ID:
            other = [p for p in policies if p != "ALWAYS_OUT"][0]
            m.crossover.CopyFrom(apb.EfficiencyCrossover(
                policy_a=other, policy_b="ALWAYS_OUT", c=0.52, k=0.53, a_better_below=True,
                description=f"{other} is more efficient than ALWAYS_OUT where D < 0.52 G^0.53"))
        return m

    def _fit_cell(self, req, m, policies, levels, cell_runs):
        for policy in policies:
            runs = [r for r in cell_runs if r.policy == policy]
            used = [r for r in runs if self.results[r.id].efficiency > 0]
            x = np.array([[np.log(r.density), -np.log(r.group_size), 1.0] for r in used])
            y = np.array([np.log(self.results[r.id].efficiency) for r in used])
            coef, *_ = np.linalg.lstsq(x, y, rcond=None)
            fitted = x @ coef
            res = y - fitted
            dof = len(y) - 3
            sigma = float(np.sqrt(res @ res / dof))
            f = m.fits.add(policy=policy, n_input=len(runs), n_used=len(used),
                           n_zero_efficiency=len(runs) - len(used), degrees_of_freedom=dof,
                           r_squared=0.8, adjusted_r_squared=0.75, residual_std_error=sigma,
                           factor_levels=levels)
            for name, v in zip(("alpha", "beta", "delta"), coef):
                getattr(f, name).CopyFrom(apb.ParameterEstimate(value=v, lower=v - 0.5,
                                                                upper=v + 0.5, std_error=0.2))
            f.gamma.CopyFrom(apb.ParameterEstimate(value=np.exp(coef[2]),
                                                   lower=np.exp(coef[2] - 0.5),
                                                   upper=np.exp(coef[2] + 0.5), std_error=0.2))
            z = np.sort(res / sigma)
            n = len(z)
            a = 3 / 8 if n <= 10 else 0.5
            from statistics import NormalDist
            for i, sample in enumerate(z):
                f.qq.add(theoretical=NormalDist().inv_cdf((i + 1 - a) / (n + 1 - 2 * a)),
                         sample=float(sample))
            if req.include_points:
                for r, fv, e in zip(used, fitted, res):
                    f.points.add(run_id=r.id, density=r.density, group_size=r.group_size,
                                 efficiency=self.results[r.id].efficiency, fitted_ln=fv,
                                 residual=e, standardised_residual=e / sigma)

    def CompareGroups(self, req):
        self._foraging_only(req.experiment_id)
        if not req.comparisons:
            raise FakeRpcError(grpc.StatusCode.INVALID_ARGUMENT, "comparisons: empty")
        outs = []
        for i, c in enumerate(req.comparisons):
            if c.test == apb.STATISTICAL_TEST_UNSPECIFIED:
                raise FakeRpcError(grpc.StatusCode.INVALID_ARGUMENT,
                                   f"comparisons[{i}].test: unspecified")
            terms = ["group", "robot"] if c.test == apb.TWO_WAY_ANOVA else [""]
            for term in terms:
                o = apb.TestOutcome(label=c.label, test=apb.StatisticalTest.Name(c.test),
                                    method="exact", metric=apb.Metric.Name(c.metric or 1),
                                    term=term, statistic_name="S", statistic=3.0 + i,
                                    p_value_unadjusted=0.01 * (i + 1), n=10,
                                    alternative={0: "two.sided", 1: "two.sided", 2: "less",
                                                 3: "greater"}[c.alternative],
                                    effect_size=0.4, effect_size_name="r", pairs=5)
                for g in c.groups:
                    o.groups.add(label=g.policy or "any", n=5, median=0.01, mean=0.011)
                outs.append(o)
        m = len(outs)
        bonferroni = req.correction != req.NONE and (req.correction == req.BONFERRONI or m > 1)
        for o in outs:
            o.p_value = min(1.0, o.p_value_unadjusted * m) if bonferroni else o.p_value_unadjusted
        return apb.GroupComparisons(experiment_id=req.experiment_id, results=outs,
                                    correction=f"bonferroni (m = {m})" if bonferroni else "none")

    def GetDivisionOfLabour(self, req):
        self._foraging_only(req.experiment_id)
        times = list(req.times_s) or [300.0, DURATION_S]
        step = req.most_active_step_s if req.HasField("most_active_step_s") else 100.0
        width = req.tl_bin_s if req.HasField("tl_bin_s") else 100.0
        out = apb.DivisionOfLabour(experiment_id=req.experiment_id, loafer_below=0.007,
                                   forager_above=0.042, forager_tl_s=100, loafer_tl_s=300)
        if req.experiment_id == STATIC_ID:
            for g in (2, 4):
                c = out.cells.add(policy="VARIABLE_DELTA", group_size=g, density=0.04, runs=2,
                                  classified_by="P_L")
                for t in req.times_s or [DURATION_S]:
                    c.proportions.add(t_s=t, n=2 * g, foragers=2 * g, forager_fraction=1.0)
            return out
        for levels, level_runs in self._cells_of_levels(req):
            self._division_of_labour_cells(out, levels, level_runs, times, step, width)
        return out

    def _division_of_labour_cells(self, out, levels, level_runs, times, step, width):
        cells = {}
        for r in level_runs:
            cells.setdefault((r.policy, r.group_size, r.density), []).append(r)
        for (policy, g, d), runs in cells.items():
            pl = np.array([rob.final_pl for r in runs for rob in self.results[r.id].robots])
            rest = 1.0 / pl
            c = out.cells.add(policy=policy, group_size=g, density=d, runs=len(runs),
                              most_active_min_s=0, most_active_max_s=100, tl_bin_s=width,
                              classified_by="P_L", factor_levels=levels)
            for k, t in enumerate(times):
                # The end: the final classes; before: everyone undecided but the first robot.
                n = len(pl)
                if t >= DURATION_S:
                    f, lo = int((pl > 0.042).sum()), int((pl < 0.007).sum())
                else:
                    f, lo = 1, 0
                c.proportions.add(t_s=t, n=n, foragers=f, undecided=n - f - lo, loafers=lo,
                                  forager_fraction=f / n, undecided_fraction=(n - f - lo) / n,
                                  loafer_fraction=lo / n)
            for k in range(int(DURATION_S / step) + 1):
                # the sweep: every robot most active where it forages (P_l 0.05), none else
                share = min(1.0, k * step / 600) if not levels else float((pl > 0.042).mean())
                c.most_active.add(t_s=k * step, n=len(pl), fraction=share)
            counts = np.bincount(np.floor(rest / width).astype(int))
            c.tl_counts.extend(int(x) for x in counts)
            c.tl_fractions.extend(float(x) / len(rest) for x in counts)


class _Stub:
    def __init__(self, service, names):
        for n in names:
            fn = getattr(service, n)

            def wrapped(req, fn=fn, n=n):
                err = service.errors.get(n)
                if err is not None:
                    raise err
                return fn(req)

            setattr(self, n, _Method(service, n, wrapped))


def fake_client(service: FakeService | None = None, timeout: float = 5.0) -> Client:
    service = service or FakeService()
    exp = _Stub(service, ["SubmitExperiment", "GetExperiment", "ListRuns", "WatchExperiment"])
    tr = _Stub(service, ["GetRunResult", "GetPlTrace", "GetExperimentSummary",
                         "GetPlDistribution", "GetEntropyTrace", "GetTaskSnapshots",
                         "GetTaskDistribution"])
    an = _Stub(service, ["FitEfficiencyModel", "CompareGroups", "GetDivisionOfLabour"])
    c = Client("fake", timeout=timeout, stubs=(exp, tr, an))
    c.fake = service
    return c
