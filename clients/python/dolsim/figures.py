"""The thesis's figures from the service's data, one function per figure type.

Each function takes a `Client` and an experiment id, or an `ExperimentData` (which caches what it
fetched, so several figures of one experiment query the service once), and returns a
matplotlib `Figure`. Figures are made without pyplot (no global state, no GUI backend): save
them with `fig.savefig("x.png")`; the size in pixels is figsize x dpi.

| function                     | thesis figure      | data                                        |
|------------------------------|--------------------|---------------------------------------------|
| efficiency_boxplots          | 4.7 (4.8, 4.9)     | GetRunResult of every run                   |
| efficiency_comparison        | 5.3 (5.4)          | GetRunResult of every run                   |
| efficiency_qq                | 4.10               | FitEfficiencyModel (Q-Q points)             |
| pl_heatmaps                  | 4.13, 4.14         | GetPlDistribution per cell                  |
| division_of_labour_bars      | 4.15               | GetExperimentSummary                        |
| division_of_labour_change    | 4.16               | GetDivisionOfLabour (or GetPlTrace)         |
| tl_distributions             | 5.8                | GetRunResult (final T_l of every robot)     |
| tl_dynamics                  | 5.10               | GetPlDistribution (MEAN_REST_S) per cell    |
| most_active_percentage       | 5.11               | GetDivisionOfLabour (or GetPlDistribution)  |
| entropy_boxplots             | 6.9                | GetEntropyTrace per run, summary bounds     |
| task_final_distributions     | 6.10-6.12          | GetTaskSnapshots (last snapshot) per run    |
| task_dynamics                | 6.13-6.15          | GetTaskDistribution per cell                |
| factor_sweep                 | (sweeps, issue 11) | GetRunResult of every run                   |

A spec's factors over override fields (ExperimentSpec.factors) are columns of the frames, named
by their paths (ExperimentData.run_results, .summary, ...); factor_sweep draws a measure against
every level of one of them. Every other figure keeps the levels apart: it draws its panels once
per combination of the levels (ExperimentData.level_blocks: a row of panels, or its rows, per
level, named in the titles or row labels, with shared axes so that levels compare at a glance).
`ExperimentData(client, id, at={path: level})` (or `data.at(...)`) draws one factor cell, and
by_level(figure, ...) gives one figure per combination of levels.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Iterable, Sequence

import grpc
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from dolsim.client import (TASKS, Client, DolsimError, level_texts, speed_factor_frame,
                           summary_frame)
from dolsim.v1 import spec_pb2

#: Policies whose P_l is fixed (not a learning rule): left out of the division-of-labour figures.
CONTROL_POLICIES = {"ALWAYS_OUT"}
#: Rules that adapt a rest time T_l rather than P_l; their natural value is MEAN_REST_S, and their
#: classes come from T_l (Sec. 5.7).
TIME_BASED_POLICIES = {"ALLIANCE", "LI"}


@dataclasses.dataclass(frozen=True)
class ClassThresholds:
    """The spec's classThresholds with spec.proto's defaults: classes by P_l for the probability
    rules (forager P_l > forager_pl, loafer P_l < loafer_pl; Sec. 4.9.2), by T_l for ALLIANCE and
    Li (forager T_l <= forager_tl_s, loafer T_l > loafer_tl_s; Sec. 5.7), and Fig. 5.11's most
    active robots: [0, most_active_max_s] s, ALLIANCE (alliance_most_active_min_s,
    alliance_most_active_max_s] s (Sec. 5.8)."""

    forager_pl: float = 0.042
    loafer_pl: float = 0.007
    forager_tl_s: float = 100.0
    loafer_tl_s: float = 300.0
    most_active_max_s: float = 100.0
    alliance_most_active_min_s: float = 200.0
    alliance_most_active_max_s: float = 300.0

    @classmethod
    def of(cls, message) -> "ClassThresholds":
        """From a dolsim.v1.ClassThresholds message (unset fields: the defaults)."""
        return cls(**{f.name: getattr(message, f.name) for f in dataclasses.fields(cls)
                      if message.HasField(f.name)})

    def most_active_interval(self, policy: str) -> tuple[float, float]:
        """(lo, hi): [lo, hi] s, or (lo, hi] for ALLIANCE."""
        if policy == "ALLIANCE":
            return self.alliance_most_active_min_s, self.alliance_most_active_max_s
        return 0.0, self.most_active_max_s

    def describe(self, policy: str) -> str:
        """The class definition of the policy, e.g. "forager P_l > 0.042, loafer P_l < 0.007"."""
        if policy in TIME_BASED_POLICIES:
            return f"forager T_l ≤ {self.forager_tl_s:g} s, loafer T_l > {self.loafer_tl_s:g} s"
        return f"forager P_l > {self.forager_pl:g}, loafer P_l < {self.loafer_pl:g}"

    def fractions(self, policy: str, pl: Iterable[float], tl_s: Iterable[float]) -> dict:
        """The class fractions of robots with these P_l and T_l (the policy's variable)."""
        if policy in TIME_BASED_POLICIES:
            return class_fractions_tl(tl_s, self.forager_tl_s, self.loafer_tl_s)
        return class_fractions(pl, self.forager_pl, self.loafer_pl)


#: Fig. 6.9's report times (s).
ENTROPY_TIMES_S = (120, 1200, 2400, 3600)
TASK_LABELS = {"T1_TEMPERATURE": "T1 temperature", "T2_SOUND": "T2 sound",
               "T3_VIDEO": "T3 video", "T4_HELP": "T4 help"}
DPI = 100


def _strip_kind(path: str) -> str:
    for prefix in ("foraging.", "sanet."):
        if path.startswith(prefix):
            return path[len(prefix):]
    return path


class ExperimentData:
    """One experiment's data, fetched from the service on first use and kept.

    at: a sweep's factor cell, {path: level} for some or all of the spec's factors (levels as
    numbers, bools or enum names): the runs and every frame, summary row, fit and division of
    labour are those at these levels, and the distributions are asked for them."""

    def __init__(self, client: Client, experiment_id: int, at=None):
        self.client = client
        self.id = int(experiment_id)
        self.levels = {_strip_kind(str(p)): v for p, v in dict(at or {}).items()}
        self._parent = None
        self._children = {}
        self._pl = {}
        self._pl_at = {}
        self._tasks = {}
        self._dol = {}

    def at(self, levels) -> "ExperimentData":
        """The same experiment at a factor cell (these levels added to this one's), made once
        per cell: the experiment, its runs, results and summary are fetched once for all cells
        and filtered."""
        root = self if self._parent is None else self._parent
        merged = {**self.levels, **{_strip_kind(str(p)): v for p, v in dict(levels).items()}}
        key = tuple(sorted((p, repr(v)) for p, v in merged.items()))
        child = root._children.get(key)
        if child is None:
            child = ExperimentData(self.client, self.id, merged)
            child._parent = root
            root._children[key] = child
        return child

    def factor_combinations(self, free_only: bool = False) -> list[dict]:
        """Every combination of the spec's factor levels ({path: level}, the last factor
        fastest, as runs are expanded); [{}] without factors. free_only: only the factors that
        this data's levels (at) do not fix."""
        combos = [{}]
        for f in self.spec.factors:
            path = _strip_kind(f.path)
            if free_only and path in self.levels:
                continue
            values = [v.string_value if v.HasField("string_value") else
                      v.bool_value if v.HasField("bool_value") else v.number_value
                      for v in f.values]
            combos = [{**c, path: v} for c in combos for v in values]
        return combos

    def level_blocks(self) -> list[tuple[str, "ExperimentData"]]:
        """What a figure draws: one (label, data at those levels) per combination of the levels
        of the factors this data does not fix, the label naming them ("delta = 0.005"); each
        becomes a row (or rows) of panels of its own, so that no panel pools the levels of a
        factor. [("", self)] for one factor cell (no factors, or every one fixed by at)."""
        combos = self.factor_combinations(free_only=True)
        if combos == [{}]:
            return [("", self)]
        names = _short_names([_strip_kind(f.path) for f in self.spec.factors])
        return [(", ".join(f"{names[p]} = {_level_text(v)}" for p, v in c.items()), self.at(c))
                for c in combos]

    def _level_number(self, path: str, value) -> float:
        """A level as the frames hold it (FactorLevel.number): the value, 1 / 0, the enum's
        number."""
        if isinstance(value, bool):
            return 1.0 if value else 0.0
        if isinstance(value, str):
            kind = getattr(self.spec, self.kind)
            desc, field = kind.DESCRIPTOR, None
            for part in path.split("."):
                field = next((f for f in desc.fields if f.json_name == part), None)
                if field is None:
                    raise ValueError(f"{path!r} is not a field of {self.kind}")
                desc = field.message_type or desc
            if field.enum_type is None or value not in field.enum_type.values_by_name:
                raise ValueError(f"{path}: {value!r} is not a value name")
            return float(field.enum_type.values_by_name[value].number)
        return float(value)

    def _at_levels(self, df: pd.DataFrame) -> pd.DataFrame:
        """The rows of a frame with factor columns at self.levels (an empty frame as it is)."""
        if df.empty:
            return df
        attrs = dict(df.attrs)
        for path, value in self.levels.items():
            if path not in df.columns:
                raise ValueError(f"{path!r} is not a factor of experiment {self.id}; factors: "
                                 f"{df.attrs.get('factors', [])}")
            df = df[df[path] == self._level_number(path, value)]
        df.attrs.update(attrs)
        return df

    @property
    def levels_label(self) -> str:
        """" at path=level, ..." ("" without levels), for titles."""
        if not self.levels:
            return ""
        return " at " + ", ".join(f"{p}={v}" for p, v in self.levels.items())

    def _request_levels(self):
        return level_texts(self.levels) if self.levels else None

    @functools.cached_property
    def experiment(self):
        if self._parent is not None:
            return self._parent.experiment
        return self.client.experiment(self.id)

    @property
    def spec(self) -> spec_pb2.ExperimentSpec:
        return self.experiment.spec

    @property
    def kind(self) -> str:
        """"foraging" or "sanet"."""
        return self.spec.WhichOneof("kind") or ""

    # Levels in the spec's order.
    @property
    def policies(self) -> list[str]:
        return [spec_pb2.RestPolicy.Name(p) for p in self.spec.foraging.policies]

    @property
    def adaptive_policies(self) -> list[str]:
        return [p for p in self.policies if p not in CONTROL_POLICIES]

    @property
    def group_sizes(self) -> list[int]:
        return sorted(self.spec.foraging.group_sizes)

    @property
    def densities(self) -> list[float]:
        return sorted(self.spec.foraging.densities)

    @property
    def density_changes(self) -> list[tuple[float, float]]:
        return [(c.at_s, c.density) for c in self.spec.foraging.density_changes]

    @property
    def duration_s(self) -> float:
        if self.kind == "sanet":
            s = self.spec.sanet
            return s.duration_s if s.HasField("duration_s") else 3600.0
        return self.spec.foraging.duration_s

    @property
    def sanet_robots(self) -> list[int]:
        """SANET robot levels; the defaults of spec.proto when the spec leaves them empty."""
        return sorted(self.spec.sanet.robots) or [4, 8, 12]

    @property
    def help_densities(self) -> list[float]:
        return sorted(self.spec.sanet.help_densities) or [12.5e-6, 25e-6, 50e-6]

    @property
    def snapshot_period_s(self) -> float:
        m = self.spec.sanet.measurement
        return m.snapshot_period_s if m.HasField("snapshot_period_s") else 60.0

    @property
    def entropy_method(self) -> str:
        """Column of entropy(): single_linkage or balch_cu (the spec's method)."""
        m = self.spec.sanet.measurement
        return "balch_cu" if m.entropy_method == spec_pb2.BALCH_CU else "single_linkage"

    @property
    def class_thresholds(self) -> ClassThresholds:
        """The spec's class thresholds (ClassThresholds, with the defaults)."""
        return ClassThresholds.of(self.spec.foraging.class_thresholds)

    @property
    def robot(self) -> str:
        """"SBOT" or "MINDSBOT"."""
        return spec_pb2.RobotModel.Name(self.spec.foraging.robot)

    def pl_at(self, t_s: float) -> pd.DataFrame:
        """Every robot's P_l (and T_l, NaN for probability rules) at t_s in every SUCCEEDED
        foraging run (one resampled GetPlTrace per run): run_id, policy, group_size, density,
        robot, pl, tl_s."""
        if t_s not in self._pl_at and self._parent is not None and self.levels:
            self._pl_at[t_s] = self._at_levels(self._parent.pl_at(t_s))
        if t_s not in self._pl_at:
            done = self.runs[self.runs.state == "SUCCEEDED"]
            factors = _factor_columns_of(done)
            frames = []
            for _, run in done.iterrows():
                tr = self.client.pl_trace(int(run.id), step=1.0, from_s=t_s, to_s=t_s)
                tr = tr[tr.t_s <= t_s + 1e-9].sort_values("t_s").groupby("robot").tail(1)
                frames.append(tr.assign(run_id=int(run.id), policy=run.policy,
                                        group_size=run.group_size, density=run.density,
                                        **{f: run[f] for f in factors}))
            cols = ["run_id", "policy", "group_size", "density", "robot", "pl", "tl_s"] + factors
            self._pl_at[t_s] = (pd.concat(frames, ignore_index=True)[cols] if frames
                                else pd.DataFrame(columns=cols))
        return self._pl_at[t_s]

    @functools.cached_property
    def runs(self) -> pd.DataFrame:
        runs = self._parent.runs if self._parent is not None else self.client.runs(self.id)
        if not self.levels:
            return runs
        out = self._at_levels(runs)
        out.attrs.update(runs.attrs)
        return out

    @functools.cached_property
    def _fit(self):
        try:
            return self.client.fit(self.id, factor_levels=self._request_levels()), None
        except DolsimError as e:
            return None, e

    @property
    def efficiency_fit(self):
        """Client.fit() of the experiment (every policy, the server's defaults), fetched once;
        raises its DolsimError (e.g. FAILED_PRECONDITION for a design that cannot be fitted)."""
        fit, error = self._fit
        if error is not None:
            raise error
        return fit

    def division_of_labour(self, most_active_step_s: float = 100.0,
                           times_s: Sequence[float] | None = None):
        """Client.division_of_labour() at times_s (default: each density change and the end),
        fetched once per grid step and times; None when the server has no AnalysisService
        (UNIMPLEMENTED), so that the figures fall back to the traces."""
        key = (float(most_active_step_s), tuple(times_s) if times_s else None)
        if key not in self._dol:
            try:
                self._dol[key] = self.client.division_of_labour(
                    self.id, times_s=list(times_s) if times_s else None,
                    most_active_step_s=key[0], factor_levels=self._request_levels())
            except DolsimError as e:
                if e.code != grpc.StatusCode.UNIMPLEMENTED:
                    raise
                self._dol[key] = None
        return self._dol[key]

    @property
    def fit_error(self) -> DolsimError | None:
        """Why the efficiency model could not be fitted, or None."""
        return self._fit[1]

    @functools.cached_property
    def _results(self):
        if self._parent is not None and self.levels:  # the whole experiment's, fetched once
            return tuple(self._at_levels(df) for df in self._parent._results)
        return self.client.results(self.id, self.runs)

    @property
    def run_results(self) -> pd.DataFrame:
        return self._results[0]

    @property
    def robot_results(self) -> pd.DataFrame:
        return self._results[1]

    @functools.cached_property
    def summary_proto(self):
        s = (self._parent.summary_proto if self._parent is not None
             else self.client.summary_proto(self.id))
        if not self.levels:
            return s
        def at(row):
            numbers = {l.path: l.number for l in row.factor_levels}
            return all(numbers.get(p) == self._level_number(p, v) for p, v in self.levels.items())
        out = type(s)()
        out.CopyFrom(s)
        for name in ("groups", "sanet_groups"):
            kept = [g for g in getattr(s, name) if at(g)]
            out.ClearField(name)
            getattr(out, name).extend(kept)
        return out

    @property
    def summary(self) -> pd.DataFrame:
        return summary_frame(self.summary_proto)

    @property
    def speed_factors(self) -> pd.DataFrame:
        return speed_factor_frame(self.summary_proto)

    def pl_distribution(self, policy, group_size, density, value="PL", time_bin_s=0.0,
                        value_bins=0, value_min=None, value_max=None):
        key = (policy, group_size, density, value, time_bin_s, value_bins, value_min, value_max)
        if key not in self._pl:
            self._pl[key] = self.client.pl_distribution(self.id, policy, group_size, density,
                                                        value, time_bin_s, value_bins, value_min,
                                                        value_max,
                                                        factor_levels=self._request_levels())
        return self._pl[key]

    def task_distribution(self, robots, help_density, agents="ALL", time_bin_s=0.0,
                          value_bins=0):
        key = (robots, help_density, agents, time_bin_s, value_bins)
        if key not in self._tasks:
            self._tasks[key] = self.client.task_distribution(
                self.id, robots, help_density, agents, time_bin_s, value_bins,
                factor_levels=self._request_levels())
        return self._tasks[key]

    @functools.cached_property
    def entropy_traces(self) -> pd.DataFrame:
        """Every SUCCEEDED run's entropy trace, with run_id, robots, help_density, instance and
        the factor columns."""
        if self._parent is not None and self.levels:  # the whole experiment's, fetched once
            return self._at_levels(self._parent.entropy_traces)
        done = self.runs[self.runs.state == "SUCCEEDED"]
        traces = self.client.entropies(done.id)
        return traces.merge(done[["id", "robots", "help_density", "instance",
                                  *_factor_columns_of(done)]]
                            .rename(columns={"id": "run_id"}), on="run_id")

    @functools.cached_property
    def final_task_snapshots(self) -> pd.DataFrame:
        """The last task snapshot of every agent of every SUCCEEDED run, with run_id, robots,
        help_density and the factor columns."""
        if self._parent is not None and self.levels:  # the whole experiment's, fetched once
            return self._at_levels(self._parent.final_task_snapshots)
        done = self.runs[self.runs.state == "SUCCEEDED"]
        factors = _factor_columns_of(done)
        frames = []
        from_s = max(0.0, self.duration_s - self.snapshot_period_s)
        for _, run in done.iterrows():
            snaps = self.client.task_snapshots(int(run.id), from_s=from_s)
            if len(snaps):
                snaps = snaps[snaps.t_s == snaps.t_s.max()]
                frames.append(snaps.assign(run_id=int(run.id), robots=run.robots,
                                           help_density=run.help_density,
                                           **{f: run[f] for f in factors}))
        if not frames:
            return pd.DataFrame(columns=["t_s", "agent", "kind", "x_m", "y_m", "p1", "p2", "p3",
                                         "p4", "run_id", "robots", "help_density", *factors])
        return pd.concat(frames, ignore_index=True)


def _factor_columns_of(runs: pd.DataFrame) -> list[str]:
    """The factor columns of a runs frame: named by their paths, which hold a '.'."""
    return [c for c in runs.columns if "." in c]


def _short_names(paths: Sequence[str]) -> dict:
    """{path: its last component ("delta")}, or the whole path where two share that name."""
    last = [p.split(".")[-1] for p in paths]
    return {p: (n if last.count(n) == 1 else p) for p, n in zip(paths, last)}


def _level_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return _fmt(value) if isinstance(value, (int, float)) else str(value)


def _rows_note(d: "ExperimentData", what: str = "a row of panels") -> str:
    """"\na row of panels per level of delta" when d.level_blocks() has several blocks."""
    free = [_strip_kind(f.path) for f in d.spec.factors if _strip_kind(f.path) not in d.levels]
    if not free:
        return ""
    names = _short_names([_strip_kind(f.path) for f in d.spec.factors])
    return f"\n{what} per level of " + ", ".join(names[p] for p in free)


def _with_level(text: str, label: str, sep: str = "\n") -> str:
    return f"{text}{sep}{label}" if label else text


def by_level(figure, source, experiment_id=None, **kwargs) -> dict:
    """One `figure` (any function of this module taking the data first) per combination of the
    spec's factor levels: {((path, level), ...): Figure}, the title naming the levels; one
    figure keyed () without factors. kwargs go to the figure."""
    d = _data(source, experiment_id)
    out = {}
    for levels in d.factor_combinations():
        cell = d.at(levels) if levels else d
        fig = figure(cell, **kwargs)
        title = fig._suptitle.get_text() if fig._suptitle is not None else ""
        if levels:
            fig.suptitle((title + cell.levels_label).strip(), fontsize="medium")
        out[tuple(levels.items())] = fig
    return out


def _data(source, experiment_id) -> ExperimentData:
    if isinstance(source, ExperimentData):
        return source
    if experiment_id is None:
        raise ValueError("experiment_id is required with a Client")
    return ExperimentData(source, experiment_id)


def _figure(ncols: int, nrows: int, panel_in=(3.2, 2.6), extra_w_in=0.0, extra_h_in=0.8,
            layout=None):
    """A Figure sized from its panel grid (inches, rounded up to 1/4 in), at DPI."""
    def quarter(x):  # multiples of 1/4 in are exact in binary: pixels = size x dpi exactly
        return math.ceil(x * 4) / 4

    return Figure(figsize=(quarter(max(6.0, ncols * panel_in[0] + extra_w_in)),
                           quarter(max(4.5, nrows * panel_in[1] + extra_h_in))), dpi=DPI,
                  layout=layout)


def _legend_below(fig: Figure, handles) -> Figure:
    """One legend in a row under the panels, then the layout (title on top)."""
    ncol = max(1, min(len(handles), int(fig.get_figwidth() // 1.7)))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize="small", frameon=False)
    rows = -(-len(handles) // ncol)
    bottom = (0.15 + 0.25 * rows) / fig.get_figheight()  # the legend's rows
    fig.tight_layout(rect=(0, bottom, 1, 1))  # tight_layout leaves room for the suptitle itself
    return fig


def _no_data(fig: Figure, text: str) -> Figure:
    ax = fig.add_subplot(1, 1, 1)
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", wrap=True)
    return fig


def _fmt(x: float) -> str:
    return f"{x:g}"


def _changes(d: "ExperimentData", density: float) -> list[tuple[float, float, float]]:
    """(density before, density after, time) of each change, starting from `density`."""
    out, prev = [], density
    for t, x in d.density_changes:
        out.append((prev, x, t))
        prev = x
    return out


def _change_text(before: float, after: float, at_s: float) -> str:
    return f"D: {_fmt(before)} → {_fmt(after)} at {_fmt(at_s)} s"


def _density_label(d: "ExperimentData", density: float) -> str:
    """A density level as an axis label: "0.01", or, in a dynamic environment, where it changed
    ("0.005\n→ 0.04 at 3600 s"): the runs of that level are not at one density throughout."""
    return "\n".join([_fmt(density)] + [f"→ {_fmt(after)} at {_fmt(t)} s"
                                         for _, after, t in _changes(d, density)])


def _mark_changes(ax, d: "ExperimentData", density: float, label: bool = True):
    """A vertical line at each density change, labelled "D: 0.005 → 0.04 at 3600 s"."""
    for before, after, t in _changes(d, density):
        ax.axvline(t, color="tab:red", linewidth=1.2, linestyle="--")
        if label:
            ax.text(t, 0.97, _change_text(before, after, t), transform=ax.get_xaxis_transform(),
                    rotation=90, ha="right", va="top", fontsize="x-small", color="tab:red",
                    bbox=dict(facecolor="white", alpha=0.8, edgecolor="none", pad=1.0))


def _log_axis(ax, axis: str = "y"):
    """A log axis with readable tick labels: plain numbers ("0.002", "0.005", "0.01") at 1-2-5
    steps (every 1-9 step when the data spans less than a decade, decades only beyond four),
    no minor-tick labels."""
    from matplotlib import ticker
    getattr(ax, f"set_{axis}scale")("log")
    lo, hi = ax.get_ylim() if axis == "y" else ax.get_xlim()
    decades = math.log10(hi / lo) if lo > 0 and hi > lo else 1.0
    subs = ((1.0, 2.0, 3.0, 5.0, 7.0) if decades < 1 else (1.0, 2.0, 5.0) if decades < 4
            else (1.0,))
    if decades < 1:  # fewer than two of those in range: every 1-9 step
        ticks = [m * 10.0 ** e for e in range(math.floor(math.log10(lo)),
                                               math.ceil(math.log10(hi)) + 1) for m in subs]
        if sum(lo <= t <= hi for t in ticks) < 2:
            subs = tuple(float(m) for m in range(1, 10))
    a = ax.yaxis if axis == "y" else ax.xaxis
    a.set_major_locator(ticker.LogLocator(base=10, subs=subs))
    a.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:.3g}"))
    a.set_minor_locator(ticker.LogLocator(base=10, subs=tuple(range(1, 10))))
    a.set_minor_formatter(ticker.NullFormatter())


GREYS = ["0.95", "0.75", "0.55", "0.35", "0.2", "0.05"]
HATCHES = ["", "//", "..", "xx", "\\\\", "oo"]
#: One light-enough grey per rule, so that the hatches stay visible (Figs. 5.3, 5.4).
RULE_GREYS = ["0.9", "0.65", "0.45", "0.8", "0.55"]
#: The y label of a run measure.
MEASURE_LABELS = {"efficiency": "efficiency ν (1/s)", "prey_retrieved": "retrieved prey",
                  "relative_performance": "retrieved / appeared"}


def _box(ax, vals, x: float, width: float, face: str, hatch: str):
    """One box of a run measure at x: open-circle fliers, a black median, face and hatch."""
    bp = ax.boxplot([vals], positions=[x], widths=width * 0.85, patch_artist=True,
                    manage_ticks=False,
                    flierprops=dict(marker="o", markersize=3, markerfacecolor="none"),
                    medianprops=dict(color="black"))
    for box in bp["boxes"]:
        box.set_facecolor(face)
        box.set_hatch(hatch)


# --- Fig. 4.7 ----------------------------------------------------------------------------------

def efficiency_boxplots(source, experiment_id=None, *, measure: str = "efficiency",
                        log: bool | None = None) -> Figure:
    """Fig. 4.7: per-run efficiency nu (Eq. 4.4) by prey density (x) and group size (boxes), one
    panel per learning rule. Diamonds: median of the always-out control group of the same cell;
    black line: median of one adapting robot (group size 1, when in the design).
    measure: "efficiency" (Fig. 4.7), "prey_retrieved" (4.8) or "relative_performance" (4.9).
    log: log y axis (default: all but relative_performance); runs at 0 are then left out and
    counted in the title. A sweep: a row of panels per level (ExperimentData.level_blocks)."""
    d = _data(source, experiment_id)
    log = (measure != "relative_performance") if log is None else log
    policies = d.adaptive_policies or d.policies
    blocks = d.level_blocks()
    fig = _figure(len(policies), len(blocks),
                  panel_in=(max(3.5, 1.2 * len(d.densities) + 1.5), 4.0), extra_h_in=1.2)
    if d.run_results.empty:
        return _no_data(fig, f"experiment {d.id}: no finished runs")
    sizes = [g for g in d.group_sizes if g != 1 or len(d.group_sizes) == 1]
    width = 0.8 / max(1, len(sizes))
    grid = fig.subplots(len(blocks), len(policies), sharey=True, squeeze=False)
    dropped = 0
    for b, (label, bd) in enumerate(blocks):
        rr = bd.run_results
        for ax, policy in zip(grid[b], policies):
            for i, density in enumerate(d.densities):
                cell = rr[(rr.policy == policy) & np.isclose(rr.density, density)]
                for j, g in enumerate(sizes):
                    x = i - 0.4 + width * (j + 0.5)
                    vals = cell[cell.group_size == g][measure].dropna().to_numpy(float)
                    if log:
                        dropped += int((vals <= 0).sum())
                        vals = vals[vals > 0]
                    if len(vals):
                        _box(ax, vals, x, width, GREYS[j % len(GREYS)],
                             HATCHES[j % len(HATCHES)])
                    if policy != "ALWAYS_OUT":
                        ctrl = rr[(rr.policy == "ALWAYS_OUT") & np.isclose(rr.density, density)
                                  & (rr.group_size == g)][measure].dropna()
                        if log:
                            ctrl = ctrl[ctrl > 0]
                        if len(ctrl):
                            ax.plot([x], [ctrl.median()], marker="D", color="black",
                                    markersize=5, markerfacecolor="white", linestyle="none")
                if 1 in d.group_sizes and sizes != [1]:
                    one = cell[cell.group_size == 1][measure].dropna()
                    if log:
                        one = one[one > 0]
                    if len(one):
                        ax.hlines(one.median(), i - 0.45, i + 0.45, colors="black",
                                  linewidth=1.5)
            ax.set_xticks(range(len(d.densities)), [_density_label(d, x) for x in d.densities])
            ax.set_xlim(-0.6, len(d.densities) - 0.4)
            if b == len(blocks) - 1:
                ax.set_xlabel("prey density D (1/s)")
            ax.set_title(_with_level(policy, label))
            ax.grid(axis="y", alpha=0.3)
        grid[b][0].set_ylabel(MEASURE_LABELS.get(measure, measure))
    if log:
        _log_axis(grid[0][0])  # shared y
    handles = [Patch(facecolor=GREYS[j % len(GREYS)], hatch=HATCHES[j % len(HATCHES)],
                     edgecolor="black", label=f"G = {g}") for j, g in enumerate(sizes)]
    if "ALWAYS_OUT" in d.policies and policies != ["ALWAYS_OUT"]:
        handles.append(grid[0][0].plot([], [], marker="D", color="black",
                                       markerfacecolor="white", linestyle="none",
                                       label="always-out (median)")[0])
    if 1 in d.group_sizes and sizes != [1]:
        handles.append(grid[0][0].plot([], [], color="black", label="one robot (median)")[0])
    title = f"Experiment {d.id}: {measure.replace('_', ' ')} by density and group size"
    if dropped:
        title += f" ({dropped} run{'s' if dropped != 1 else ''} at 0 not shown)"
    fig.suptitle(title + _rows_note(d), fontsize="medium")
    return _legend_below(fig, handles)


# --- Sweeps over an override field (issue 11 item 7) ---------------------------------------------

def factor_sweep(source, experiment_id=None, *, factor: str | None = None,
                 measure: str = "efficiency", log: bool | None = None) -> Figure:
    """A measure of every run against the levels of one factor of the spec (ExperimentSpec.factors;
    default the first): one panel per policy, at each level (x) one box per cell of the other
    factors (group size, density and the other factors' levels), each box over the cell's
    instances, which are paired across the levels. measure: a column of run_results (efficiency,
    prey_retrieved, relative_performance, group_duty_time_s; SANET: final_entropy,
    delivery_ratio). log: log y axis (default for efficiency and prey_retrieved); runs at 0 are
    then left out and counted in the title."""
    d = _data(source, experiment_id)
    rr = d.run_results
    factors = [c for c in rr.columns if "." in c]
    fig = _figure(1, 1, panel_in=(5.0, 4.0), extra_h_in=1.2)
    if rr.empty:
        return _no_data(fig, f"experiment {d.id}: no finished runs")
    if not factors:
        return _no_data(fig, f"experiment {d.id}: the spec has no factors")
    factor = factor or factors[0]
    if factor not in factors:
        raise ValueError(f"{factor!r} is not a factor of experiment {d.id}; factors: {factors}")
    log = (measure in ("efficiency", "prey_retrieved")) if log is None else log
    sanet = d.kind == "sanet"
    panels = ["SANET"] if sanet else list(dict.fromkeys(rr.policy))
    cell_cols = (["robots", "help_density"] if sanet else ["group_size", "density"]) + \
        [f for f in factors if f != factor]
    cells = list(dict.fromkeys(map(tuple, rr[cell_cols].to_numpy().tolist())))
    levels = sorted(set(rr[factor].dropna()))
    fig = _figure(len(panels), 1, panel_in=(max(3.5, 0.5 * len(levels) * len(cells) + 1.5), 4.0),
                  extra_h_in=1.2)
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    width = 0.8 / max(1, len(cells))
    dropped = 0
    for ax, panel in zip(axes, panels):
        sub = rr if sanet else rr[rr.policy == panel]
        for i, level in enumerate(levels):
            at = sub[np.isclose(sub[factor], level)]
            for j, cell in enumerate(cells):
                mask = np.ones(len(at), dtype=bool)
                for col, value in zip(cell_cols, cell):
                    mask &= (at[col] == value).to_numpy()
                vals = at[mask][measure].dropna().to_numpy(float)
                if log:
                    dropped += int((vals <= 0).sum())
                    vals = vals[vals > 0]
                if not len(vals):
                    continue
                _box(ax, vals, i - 0.4 + width * (j + 0.5), width, GREYS[j % len(GREYS)],
                     HATCHES[j % len(HATCHES)])
        ax.set_xticks(range(len(levels)), [_fmt(x) for x in levels])
        ax.set_xlim(-0.6, len(levels) - 0.4)
        ax.set_xlabel(factor)
        ax.set_title(panel)
        ax.grid(axis="y", alpha=0.3)
    if log:
        _log_axis(axes[0])
    axes[0].set_ylabel(measure.replace("_", " "))
    handles = [Patch(facecolor=GREYS[j % len(GREYS)], hatch=HATCHES[j % len(HATCHES)],
                     edgecolor="black",
                     label=", ".join(f"{c.split('.')[-1] if '.' in c else c} = "
                                     f"{_fmt(v) if isinstance(v, float) else v}"
                                     for c, v in zip(cell_cols, cell)))
               for j, cell in enumerate(cells)]
    title = f"Experiment {d.id}: {measure.replace('_', ' ')} by {factor}"
    if dropped:
        title += f" ({dropped} run{'s' if dropped != 1 else ''} at 0 not shown)"
    fig.suptitle(title, fontsize="medium")
    return _legend_below(fig, handles)


# --- Figs. 5.3, 5.4 ----------------------------------------------------------------------------

def efficiency_comparison(source, experiment_id=None, *, measure: str = "efficiency",
                          log: bool | None = None) -> Figure:
    """Fig. 5.3 (5.4 with measure="prey_retrieved"): per-run efficiency ν of the rules compared,
    one panel per group size; at each prey density (x) one box per rule, side by side.
    log: log y axis (default: all but relative_performance); runs at 0 are then left out and
    counted in the title. A sweep: a row of panels per level (ExperimentData.level_blocks)."""
    d = _data(source, experiment_id)
    log = (measure != "relative_performance") if log is None else log
    pols = d.policies
    sizes = d.group_sizes
    blocks = d.level_blocks()
    fig = _figure(len(sizes), len(blocks),
                  panel_in=(max(3.2, 0.35 * len(pols) * len(d.densities) + 1.2), 4.0),
                  extra_h_in=1.2)
    if d.run_results.empty:
        return _no_data(fig, f"experiment {d.id}: no finished runs")
    width = 0.8 / max(1, len(pols))
    grid = fig.subplots(len(blocks), len(sizes), sharey=True, squeeze=False)
    dropped = 0
    for b, (label, bd) in enumerate(blocks):
        rr = bd.run_results
        for ax, g in zip(grid[b], sizes):
            for i, density in enumerate(d.densities):
                cell = rr[(rr.group_size == g) & np.isclose(rr.density, density)]
                for k, policy in enumerate(pols):
                    vals = cell[cell.policy == policy][measure].dropna().to_numpy(float)
                    if log:
                        dropped += int((vals <= 0).sum())
                        vals = vals[vals > 0]
                    if not len(vals):
                        continue
                    _box(ax, vals, i - 0.4 + width * (k + 0.5), width,
                         RULE_GREYS[k % len(RULE_GREYS)], HATCHES[k % len(HATCHES)])
            ax.set_xticks(range(len(d.densities)), [_density_label(d, x) for x in d.densities])
            ax.set_xlim(-0.6, len(d.densities) - 0.4)
            if b == len(blocks) - 1:
                ax.set_xlabel("prey density D (1/s)")
            ax.set_title(_with_level(f"G = {g}", label))
            ax.grid(axis="y", alpha=0.3)
        grid[b][0].set_ylabel(MEASURE_LABELS.get(measure, measure))
    if log:
        _log_axis(grid[0][0])
    handles = [Patch(facecolor=RULE_GREYS[k % len(RULE_GREYS)], hatch=HATCHES[k % len(HATCHES)],
                     edgecolor="black", label=p) for k, p in enumerate(pols)]
    title = f"Experiment {d.id}: {measure.replace('_', ' ')} of the rules by density, per group size"
    if dropped:
        title += f" ({dropped} run{'s' if dropped != 1 else ''} at 0 not shown)"
    fig.suptitle(title + _rows_note(d), fontsize="medium")
    return _legend_below(fig, handles)


# --- Fig. 4.10 ---------------------------------------------------------------------------------

def efficiency_qq(source, experiment_id=None, *, policies: Sequence[str] | None = None) -> Figure:
    """Fig. 4.10: normal Q-Q plot of the residuals of the fitted efficiency model (Eq. 4.5), one
    panel per fitted policy: sorted internally studentised residuals against N(0, 1) quantiles
    (R's ppoints), with the line y = x. A sweep: the model is fitted per factor cell, a row of
    panels per level. Raises DolsimError when the model cannot be fitted."""
    d = _data(source, experiment_id)
    fit = d.efficiency_fit
    table = fit.table
    if policies is not None:
        table = table[table.policy.isin([p.upper() for p in policies])]
    pols = list(dict.fromkeys(table.policy))
    blocks = d.level_blocks()
    fig = _figure(len(pols) or 1, len(blocks), panel_in=(3.4, 3.4))
    if not pols:
        return _no_data(fig, f"experiment {d.id}: no fitted policy")
    grid = fig.subplots(len(blocks), len(pols), sharey=True, squeeze=False)
    for b, (label, bd) in enumerate(blocks):
        # The fit of the whole experiment has a row per policy and factor cell: this block's.
        rows, qq = (table, fit.qq) if bd is d else (bd._at_levels(table), bd._at_levels(fit.qq))
        for ax, policy in zip(grid[b], pols):
            row = rows[rows.policy == policy]
            if row.empty:
                ax.text(0.5, 0.5, "not fitted", ha="center", va="center", transform=ax.transAxes)
                ax.set_title(_with_level(policy, label), fontsize="small")
                continue
            row = row.iloc[0]
            q = qq[qq.policy == policy]
            ax.plot(q.theoretical, q["sample"], marker="o", markersize=3, linestyle="none",
                    color="black", markerfacecolor="none")
            lim = max([3.0, *np.abs(q.theoretical), *np.abs(q["sample"])]) if len(q) else 3.0
            ax.plot([-lim, lim], [-lim, lim], color="tab:red", linewidth=1)
            ax.set_xlim(-lim * 1.05, lim * 1.05)
            ax.set_title(_with_level(policy, label)
                         + f"\nn = {row.n_used}, R² = {row.r_squared:.3f}"
                         + (f", {row.n_outliers} outliers dropped" if row.n_outliers else ""),
                         fontsize="small")
            if b == len(blocks) - 1:
                ax.set_xlabel("theoretical quantiles N(0, 1)")
            ax.grid(alpha=0.3)
        grid[b][0].set_ylabel("studentised residuals of ln ν")
    fig.suptitle(f"Experiment {d.id}: normal Q-Q plot of the efficiency model's residuals"
                 + _rows_note(d), fontsize="medium")
    fig.tight_layout()  # room for the suptitle included
    return fig


# --- Figs. 4.13, 4.14, 5.10 --------------------------------------------------------------------

def _heatmap_grid(d: ExperimentData, cells, row_labels, col_labels, value, time_bin_s,
                  value_bins, title, value_max=None) -> Figure:
    """cells[r][c] = (data, policy, group_size, density) or None, data the ExperimentData of the
    row's factor cell (a level block). Each panel: the fraction of the cell's robot observations
    per time bin (columns sum to 1), darker = more."""
    nr, nc = len(row_labels), len(col_labels)
    fig = _figure(nc, nr, panel_in=(3.0, 2.2), extra_w_in=1.2, layout="constrained")
    axes = fig.subplots(nr, nc, sharex=True, sharey=True, squeeze=False)
    meshes = []
    for r in range(nr):
        for c in range(nc):
            ax = axes[r][c]
            if cells[r][c] is None:
                ax.set_axis_off()
                continue
            cd, policy, g, density = cells[r][c]
            dist = cd.pl_distribution(policy, g, density, value, time_bin_s, value_bins,
                                     0.0 if value == "MEAN_REST_S" else None, value_max)
            if dist.counts.size == 0:
                ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
                continue
            meshes.append(ax.pcolormesh(dist.time_edges_s, dist.value_edges, dist.fractions().T,
                                        cmap="Greys", shading="flat"))
            _mark_changes(ax, d, density)
            ax.text(0.02, 0.96, f"{dist.runs} runs", transform=ax.transAxes, fontsize="x-small",
                    va="top", color="tab:blue")
            if r == nr - 1:
                ax.set_xlabel(f"t (s)\n{col_labels[c]}")
            if c == 0:
                ax.set_ylabel(f"{row_labels[r]}\n" + ("P_l (1/s)" if value == "PL" else "T_l (s)"))
    _shared_colorbar(fig, axes, meshes, "fraction of robots in the time bin")
    fig.suptitle(title, fontsize="medium")
    return fig


def _shared_colorbar(fig, axes, meshes, label):
    """One grey scale for every panel, 0 .. the largest cell (darkness proportional to the
    count, as in Fig. 4.13)."""
    if not meshes:
        return
    top = max(float(np.nanmax(m.get_array())) for m in meshes) or 1.0
    for m in meshes:
        m.set_clim(0.0, top)
    fig.colorbar(meshes[0], ax=axes.ravel().tolist(), shrink=0.8, label=label)


def _value_for(policy: str) -> str:
    return "MEAN_REST_S" if policy in TIME_BASED_POLICIES else "PL"


def _block_rows(d: ExperimentData, row_levels, row_label, make_row):
    """The heat-map rows of every level block: (cells, labels), one row per (block, level of
    row_levels), labelled row_label(level) and the block's levels."""
    cells, labels = [], []
    for label, bd in d.level_blocks():
        for x in row_levels:
            cells.append(make_row(bd, x))
            labels.append(_with_level(row_label(x), label))
    return cells, labels


def pl_heatmaps(source, experiment_id=None, *, policy: str | None = None,
                value: str | None = None, time_bin_s: float = 100.0,
                value_bins: int = 20) -> Figure:
    """Figs. 4.13 (MindS-bots) and 4.14 (s-bots): the distribution of P_l over time, rows = group
    sizes, columns = prey densities, for one rule (default: the first learning rule of the
    spec). value: PL (default for VD and fixed delta) or MEAN_REST_S (default for ALLIANCE and
    Li: T_l). Density changes are marked and labelled. A sweep: the rows once per level."""
    d = _data(source, experiment_id)
    pols = d.adaptive_policies or d.policies
    policy = policy or pols[0]
    value = value or _value_for(policy)
    cells, labels = _block_rows(d, d.group_sizes, lambda g: f"G = {g}",
                                lambda bd, g: [(bd, policy, g, dens) for dens in d.densities])
    name = "P_l" if value == "PL" else _rest_name(policy)
    return _heatmap_grid(d, cells, labels,
                         [f"D = {_density_label(d, x)}" for x in d.densities], value, time_bin_s,
                         value_bins, f"Experiment {d.id}: distribution of {name} over time, "
                         f"{policy}" + _rows_note(d, "the rows once"))


def tl_dynamics(source, experiment_id=None, *, density: float | None = None,
                time_bin_s: float = 100.0, value_bins: int = 14) -> Figure:
    """Fig. 5.10: the distribution of T_l (1/P_l for VD) over time in a dynamic environment, rows
    = group sizes, columns = learning rules, at one initial density (default: the first). A
    dashed line marks each density change, labelled "D: 0.005 → 0.02 at 3600 s". A sweep: the
    rows once per level."""
    d = _data(source, experiment_id)
    density = d.densities[0] if density is None else density
    pols = d.adaptive_policies or d.policies
    cells, labels = _block_rows(d, d.group_sizes, lambda g: f"G = {g}",
                                lambda bd, g: [(bd, p, g, density) for p in pols])
    changes = "; ".join(_change_text(*c) for c in _changes(d, density))
    return _heatmap_grid(d, cells, labels, pols, "MEAN_REST_S",
                         time_bin_s, value_bins,
                         f"Experiment {d.id}: T_l (1/P_l for P_l rules) over time, D = "
                         f"{_fmt(density)}" + (f"\n{changes}" if changes else "")
                         + _rows_note(d, "the rows once"),
                         value_max=700.0)


# --- Fig. 4.15 ---------------------------------------------------------------------------------

CLASS_COLOURS = {"loafer": "0.15", "undecided": "0.6", "forager": "white"}


def _class_legend(fig: Figure) -> Figure:
    return _legend_below(fig, [Patch(facecolor=CLASS_COLOURS[k], edgecolor="black", label=lab)
                               for k, lab in [("forager", "foragers"), ("undecided", "undecided"),
                                              ("loafer", "loafers")]])


def _stacked_bar(ax, x, fractions: dict, width):
    """One bar of Figs. 4.15/4.16: loafers at the bottom, undecided, foragers on top."""
    bottom = 0.0
    for k in ("loafer", "undecided", "forager"):
        ax.bar(x, fractions[k], width, bottom=bottom, color=CLASS_COLOURS[k], edgecolor="black",
               linewidth=0.6)
        bottom += fractions[k]


def division_of_labour_bars(source, experiment_id=None) -> Figure:
    """Fig. 4.15: proportions of foragers (top), undecided and loafers (bottom) at the end of the
    runs, per prey density (groups of bars) and group size (bars), one panel per learning rule
    (GetExperimentSummary; classes by final P_l, by final T_l for ALLIANCE and Li, with the
    spec's thresholds, named in each panel's title). A sweep: a row of panels per level."""
    d = _data(source, experiment_id)
    pols = d.adaptive_policies or d.policies
    blocks = d.level_blocks()
    fig = _figure(len(pols), len(blocks),
                  panel_in=(max(3.5, 0.9 * len(d.densities) * len(d.group_sizes) / 2 + 2), 3.6))
    if d.summary.empty:
        return _no_data(fig, f"experiment {d.id}: no summary rows")
    grid = fig.subplots(len(blocks), len(pols), sharey=True, squeeze=False)
    n = len(d.group_sizes)
    width = 0.8 / max(1, n)
    t = d.class_thresholds
    for b, (label, bd) in enumerate(blocks):
        s = bd.summary
        for ax, policy in zip(grid[b], pols):
            for i, density in enumerate(d.densities):
                for j, g in enumerate(d.group_sizes):
                    row = s[(s.policy == policy) & (s.group_size == g)
                            & np.isclose(s.density, density)]
                    if row.empty:
                        continue
                    x = i - 0.4 + width * (j + 0.5)
                    _stacked_bar(ax, x, {k: float(row[f"{k}_fraction"].iloc[0])
                                         for k in CLASS_COLOURS}, width * 0.9)
                    ax.text(x, 1.01, str(g), ha="center", va="bottom", fontsize="x-small")
            ax.set_xticks(range(len(d.densities)), [_density_label(d, x) for x in d.densities])
            if b == len(blocks) - 1:
                ax.set_xlabel("prey density D (1/s)")
            ax.set_ylim(0, 1.08)
            ax.set_title(_with_level(f"{policy}\n{t.describe(policy)}", label),
                         fontsize="small")
        grid[b][0].set_ylabel("proportion of robots")
    fig.suptitle(f"Experiment {d.id}: division of labour at {_fmt(d.duration_s)} s "
                 "(numbers: group size)" + _rows_note(d), fontsize="medium")
    return _class_legend(fig)


# --- Fig. 4.16 ---------------------------------------------------------------------------------

def class_fractions(pl: Iterable[float], forager_pl: float, loafer_pl: float) -> dict:
    """Fractions of loafers (P_l < loafer_pl), undecided and foragers (P_l > forager_pl)."""
    v = np.asarray(list(pl), dtype=float)
    if not len(v):
        return {"loafer": 0.0, "undecided": 0.0, "forager": 0.0}
    return {"loafer": float((v < loafer_pl).mean()),
            "undecided": float(((v >= loafer_pl) & (v <= forager_pl)).mean()),
            "forager": float((v > forager_pl).mean())}


def class_fractions_tl(tl_s: Iterable[float], forager_tl_s: float, loafer_tl_s: float) -> dict:
    """Fractions of foragers (T_l <= forager_tl_s), undecided and loafers (T_l > loafer_tl_s):
    the classes of ALLIANCE and Li (Sec. 5.7)."""
    v = np.asarray(list(tl_s), dtype=float)
    if not len(v):
        return {"loafer": 0.0, "undecided": 0.0, "forager": 0.0}
    return {"loafer": float((v > loafer_tl_s).mean()),
            "undecided": float(((v > forager_tl_s) & (v <= loafer_tl_s)).mean()),
            "forager": float((v <= forager_tl_s).mean())}


def _class_bars_from_traces(d, policy, g, density, times) -> list:
    """Fig. 4.16's bars without GetDivisionOfLabour: P_l and T_l resampled from every run's trace
    at each time, the runs' final classes at the end."""
    bars = []
    rob = d.robot_results
    for t in times:
        if t >= d.duration_s - 1e-9:
            cell = rob[(rob.policy == policy) & (rob.group_size == g)
                       & np.isclose(rob.density, density)]
            n = max(1, len(cell))
            bars.append({k: float((cell.final_class == k.upper()).sum()) / n
                         for k in CLASS_COLOURS})
            continue
        at = d.pl_at(t)
        cell = at[(at.policy == policy) & (at.group_size == g) & np.isclose(at.density, density)]
        bars.append(d.class_thresholds.fractions(policy, cell.pl, cell.tl_s))
    return bars


def _class_bars(d, policy, g, density, times) -> list:
    """The class fractions of one cell at each time: GetDivisionOfLabour at the default times
    (each change and the end) when they are those, else at `times`; the traces on a server
    without it."""
    default = [t for t, _ in d.density_changes] + [d.duration_s]
    same = len(times) == len(default) and np.allclose(times, default)
    dol = d.division_of_labour() if same else d.division_of_labour(times_s=tuple(times))
    if dol is None:
        return _class_bars_from_traces(d, policy, g, density, times)
    p = dol.proportions
    p = p[(p.policy == policy) & (p.group_size == g) & np.isclose(p.density, density)]
    bars = []
    for t in times:
        row = p[np.isclose(p.t_s, t)]
        bars.append({k: float(row[f"{k}_fraction"].iloc[0]) if len(row) else 0.0
                     for k in CLASS_COLOURS})
    return bars


def static_time_s(dynamic: "ExperimentData", static: "ExperimentData") -> float:
    """Fig. 4.16's third bar is measured after as long at the final density as the dynamic
    group had after its last change (3600 s in Sec. 4.11), or at the static run's end if it is
    shorter."""
    at_s = dynamic.density_changes[-1][0] if dynamic.density_changes else 0.0
    return min(dynamic.duration_s - at_s, static.duration_s)


def check_static_pairing(dynamic: "ExperimentData", static: "ExperimentData") -> str | None:
    """Why `static` cannot give Fig. 4.16's third bar for `dynamic` (None when it can): it must
    be a prey-retrieval experiment of the same robot without density changes, with the dynamic
    experiment's final density among its densities."""
    if static.kind != "foraging":
        return f"experiment {static.id} is not a prey-retrieval experiment"
    if static.factor_combinations(free_only=True) != [{}]:
        return (f"experiment {static.id} is a sweep: pick one factor cell of it "
                f"(ExperimentData.at)")
    if static.density_changes:
        return f"experiment {static.id} changes the density (a static experiment must not)"
    if not dynamic.density_changes:
        return f"experiment {dynamic.id} has no density change"
    if static.robot != dynamic.robot:
        return (f"experiment {static.id} uses {static.robot}, experiment {dynamic.id} "
                f"{dynamic.robot}")
    final = dynamic.density_changes[-1][1]
    if not np.isclose(static.densities, final).any():
        return (f"experiment {static.id} has no density {_fmt(final)} (its densities: "
                f"{', '.join(_fmt(x) for x in static.densities)})")
    return None


def division_of_labour_change(source, experiment_id=None, *, policy: str | None = None,
                              density: float | None = None,
                              static: "ExperimentData | None" = None) -> Figure:
    """Fig. 4.16: the division of labour just before each density change and at the end of the
    runs, one panel per group size (bars as in Fig. 4.15), for one learning rule (default: the
    first) and initial density (default: the first). With `static` (an experiment at the final
    density from the start, check_static_pairing), a third bar: its classes after as long at
    that density (static_time_s), as in Sec. 4.11. The classes come from GetDivisionOfLabour
    (every robot's P_l, or T_l for ALLIANCE and Li, at each time); a server without it: the
    traces resampled at each change, the runs' final classes at the end."""
    d = _data(source, experiment_id)
    pols = d.adaptive_policies
    fig = _figure(len(d.group_sizes), 1, panel_in=(2.8 if static is None else 3.4, 3.6))
    if not d.density_changes or not pols:
        return _no_data(fig, f"experiment {d.id}: no density change or no learning rule")
    policy = policy or pols[0]
    density = d.densities[0] if density is None else density
    if static is not None:
        why = check_static_pairing(d, static)
        if why is not None:
            raise ValueError(f"--static: {why}")
    times = [t for t, _ in d.density_changes] + [d.duration_s]
    labels = [f"{_fmt(t)} s\n(before)" for t, _ in d.density_changes] + \
        [f"{_fmt(d.duration_s)} s\n(end)"]
    final = d.density_changes[-1][1]
    t_static = static_time_s(d, static) if static is not None else None
    if static is not None:
        labels.append(f"static\n{_fmt(t_static)} s")
    blocks = d.level_blocks()
    if len(blocks) > 1:
        fig = _figure(len(d.group_sizes), len(blocks),
                      panel_in=(2.8 if static is None else 3.4, 3.6))
    grid = fig.subplots(len(blocks), len(d.group_sizes), sharey=True, squeeze=False)
    for row, (label, bd) in enumerate(blocks):
        for ax, g in zip(grid[row], d.group_sizes):
            bars = _class_bars(bd, policy, g, density, times)
            if static is not None:
                if g in static.group_sizes and policy in static.policies:
                    bars += _class_bars(static, policy, g, final, [t_static])
                else:
                    bars.append({k: 0.0 for k in CLASS_COLOURS})
                    ax.text(len(bars) - 1, 0.5, "not in\nstatic", ha="center",
                            fontsize="x-small")
            for i, b in enumerate(bars):
                _stacked_bar(ax, i, b, 0.7)
            ax.set_xticks(range(len(bars)), labels, fontsize="x-small")
            ax.set_ylim(0, 1.05)
            ax.set_title(_with_level(f"G = {g}", label), fontsize="medium")
        grid[row][0].set_ylabel("proportion of robots")
    changes = "; ".join(_change_text(prev, x, t) for prev, x, t in _changes(d, density))
    title = (f"Experiment {d.id}: division of labour before the change and at the end, {policy}"
             f"\n{changes}; {d.class_thresholds.describe(policy)}")
    if static is not None:
        title += f"\nstatic: experiment {static.id}, D = {_fmt(final)} from the start"
    fig.suptitle(title + _rows_note(d), fontsize="small")
    return _class_legend(fig)


# --- Fig. 5.8 ----------------------------------------------------------------------------------

def tl_histogram(values: Iterable[float], bin_s: float = 100.0, bins: int = 7) -> np.ndarray:
    """Fraction of `values` per interval ((k-1) bin_s, k bin_s], k = 1..bins (Fig. 5.8); values
    above the last interval count in it."""
    v = np.asarray(list(values), dtype=float)
    v = v[~np.isnan(v)]
    if not len(v):
        return np.zeros(bins)
    idx = np.clip(np.ceil(v / bin_s).astype(int) - 1, 0, bins - 1)
    return np.bincount(idx, minlength=bins)[:bins] / len(v)


def tl_bin_labels(bin_s: float = 100.0, bins: int = 7) -> list[str]:
    """Fig. 5.8's interval labels: "0-100", ..., "500-600", and "> 600" for the last, which
    holds every value above (tl_histogram)."""
    return [f"{_fmt(bin_s * i)}-{_fmt(bin_s * (i + 1))}" for i in range(bins - 1)] + \
        [f"> {_fmt(bin_s * (bins - 1))}"]


def tl_distributions(source, experiment_id=None, *, bin_s: float = 100.0,
                     bins: int = 7) -> Figure:
    """Fig. 5.8: distribution of the final T_l (1/P_l for P_l rules) of every robot, rows = group
    sizes, columns = prey densities, one bar per learning rule in each 100 s interval. A sweep:
    the rows once per level."""
    d = _data(source, experiment_id)
    pols = d.adaptive_policies
    cells, labels = _block_rows(d, d.group_sizes, lambda g: f"G = {g}",
                                lambda bd, g: [(bd, g, density) for density in d.densities])
    nr, nc = len(cells), len(d.densities)
    fig = _figure(nc, nr, panel_in=(3.4, 2.3))
    if d.robot_results.empty or not pols:
        return _no_data(fig, f"experiment {d.id}: no finished runs of a learning rule")
    axes = fig.subplots(nr, nc, sharex=True, sharey=True, squeeze=False)
    width = 0.8 / len(pols)
    centres = np.arange(bins)
    for r, row in enumerate(cells):
        for c, (bd, g, density) in enumerate(row):
            ax = axes[r][c]
            rob = bd.robot_results
            for k, policy in enumerate(pols):
                cell = rob[(rob.policy == policy) & (rob.group_size == g)
                           & np.isclose(rob.density, density)]
                ax.bar(centres - 0.4 + width * (k + 0.5), tl_histogram(cell.final_mean_rest_s,
                                                                      bin_s, bins),
                       width * 0.9, color=RULE_GREYS[k % len(RULE_GREYS)], edgecolor="black",
                       hatch=HATCHES[k % len(HATCHES)], linewidth=0.5, label=policy)
            ax.set_xticks(centres, tl_bin_labels(bin_s, bins), fontsize="x-small", rotation=35,
                          ha="right", rotation_mode="anchor")  # seven labels side by side overlap
            if r == nr - 1:
                ax.set_xlabel(f"T_l interval (s), right-closed\nD = {_density_label(d, density)}")
            if c == 0:
                ax.set_ylabel(f"{labels[r]}\nratio of robots")
    axes[0][0].legend(fontsize="x-small")
    fig.suptitle(f"Experiment {d.id}: final T_l (1/P_l for P_l rules)\nper {_fmt(bin_s)} s "
                 f"interval; the last holds all above" + _rows_note(d, "the rows once"),
                 fontsize="medium")
    fig.tight_layout()  # room for the suptitle included
    return fig


# --- Fig. 5.11 ---------------------------------------------------------------------------------

def most_active_fraction(dist, lo_s: float, hi_s: float) -> np.ndarray:
    """Per time bin, the fraction of observations with T_l in the value bins that lie within
    [lo_s, hi_s] (the bins must align with the interval)."""
    lo_edges, hi_edges = dist.value_edges[:-1], dist.value_edges[1:]
    sel = (lo_edges >= lo_s - 1e-9) & (hi_edges <= hi_s + 1e-9)
    totals = dist.counts.sum(axis=1)
    return np.divide(dist.counts[:, sel].sum(axis=1), totals, out=np.zeros(len(totals)),
                     where=totals > 0)


def _rest_name(policy: str) -> str:
    """The mean rest time's name: T_l, or 1/P_l for the probability rules."""
    return "T_l" if policy in TIME_BASED_POLICIES else "1/P_l"


def _interval(policy: str, lo: float, hi: float) -> str:
    """Fig. 5.11's ranges: (lo, hi] s for ALLIANCE, [lo, hi] s for the others."""
    return f"{'(' if policy == 'ALLIANCE' else '['}{_fmt(lo)}, {_fmt(hi)}] s"


def most_active_percentage(source, experiment_id=None, *, density: float | None = None,
                           time_bin_s: float = 100.0) -> Figure:
    """Fig. 5.11: percentage of the most active robots over time, one panel per group size, one
    line per learning rule: T_l in [0, 100] s for VD and Li, (200, 300] s for ALLIANCE. From
    GetDivisionOfLabour (the share at every time_bin_s); a server without it: the share of the
    observations per time bin of GetPlDistribution. A sweep: a row of panels per level."""
    d = _data(source, experiment_id)
    density = d.densities[0] if density is None else density
    pols = d.adaptive_policies
    blocks = d.level_blocks()
    fig = _figure(len(d.group_sizes), len(blocks), panel_in=(3.4, 3.0))
    if not pols:
        return _no_data(fig, f"experiment {d.id}: no learning rule")
    grid = fig.subplots(len(blocks), len(d.group_sizes), sharey=True, squeeze=False)
    styles = ["-", "--", ":", "-."]
    for b, (label, bd) in enumerate(blocks):
        dol = bd.division_of_labour(time_bin_s)
        for ax, g in zip(grid[b], d.group_sizes):
            for k, policy in enumerate(pols):
                lo, hi = d.class_thresholds.most_active_interval(policy)
                if dol is not None:  # every robot's mean rest time at each grid time
                    m = dol.most_active
                    m = m[(m.policy == policy) & (m.group_size == g)
                          & np.isclose(m.density, density)]
                    if len(m):
                        lo, hi = float(m.min_s.iloc[0]), float(m.max_s.iloc[0])
                        ax.plot(m.t_s, 100 * m.fraction, color="black",
                                linestyle=styles[k % len(styles)],
                                label=f"{policy}: {_rest_name(policy)} in "
                                      f"{_interval(policy, lo, hi)}")
                    continue
                dist = bd.pl_distribution(policy, g, density, "MEAN_REST_S", time_bin_s, 7,
                                          0.0, 700.0)
                if dist.counts.size == 0:
                    continue
                ax.plot(dist.time_edges_s[:-1], 100 * most_active_fraction(dist, lo, hi),
                        color="black", linestyle=styles[k % len(styles)],
                        label=f"{policy}: {_rest_name(policy)} in {_interval(policy, lo, hi)}")
            _mark_changes(ax, d, density)
            ax.set_title(_with_level(f"G = {g}", label), fontsize="medium")
            if b == len(blocks) - 1:
                ax.set_xlabel("t (s)")
            ax.set_ylim(0, 105)
            ax.grid(alpha=0.3)
        grid[b][0].set_ylabel("most active robots (%)")
    changes = "; ".join(_change_text(*c) for c in _changes(d, density))
    fig.suptitle(f"Experiment {d.id}: most active robots, D = {_fmt(density)}"
                 + (f"\n{changes}" if changes else "") + _rows_note(d), fontsize="medium")
    handles, _ = grid[0][0].get_legend_handles_labels()
    return _legend_below(fig, handles) if handles else fig


# --- Fig. 6.9 ----------------------------------------------------------------------------------

def entropy_at(traces: pd.DataFrame, t_s: float, column: str) -> pd.DataFrame:
    """Per run, the entropy at t_s: the sample at t_s or the last one before it (as the summary
    defines it). Columns run_id, robots, help_density, entropy."""
    before = traces[traces.t_s <= t_s + 1e-9]
    if before.empty:
        return pd.DataFrame(columns=["run_id", "robots", "help_density", "entropy"])
    last = before.sort_values("t_s").groupby("run_id").tail(1)
    return last[["run_id", "robots", "help_density", column]].rename(columns={column: "entropy"})


def entropy_boxplots(source, experiment_id=None, *,
                     times: Sequence[float] = ENTROPY_TIMES_S) -> Figure:
    """Fig. 6.9: hierarchic social entropy S at each report time (panels), x = robots, one box per
    help density; the short lines above and below are the cell's (median) upper-bound estimate
    and lower bound. Uses the spec's entropy method. A sweep: a row of panels per level."""
    d = _data(source, experiment_id)
    times = [t for t in times if t <= d.duration_s + 1e-9] or [d.duration_s]
    blocks = d.level_blocks()
    fig = _figure(len(times), len(blocks), panel_in=(3.2, 3.4))
    if d.entropy_traces.empty:
        return _no_data(fig, f"experiment {d.id}: no entropy traces")
    grid = fig.subplots(len(blocks), len(times), sharey=True, squeeze=False)
    hds = d.help_densities
    width = 0.8 / len(hds)
    for b, (label, bd) in enumerate(blocks):
        traces = bd.entropy_traces
        bounds = bd.summary
        for ax, t in zip(grid[b], times):
            at = entropy_at(traces, t, d.entropy_method)
            for i, robots in enumerate(d.sanet_robots):
                for j, hd in enumerate(hds):
                    x = i - 0.4 + width * (j + 0.5)
                    vals = at[(at.robots == robots) & np.isclose(at.help_density, hd)].entropy
                    if len(vals):
                        bp = ax.boxplot([vals.to_numpy(float)], positions=[x],
                                        widths=width * 0.85, patch_artist=True,
                                        manage_ticks=False, medianprops=dict(color="black"),
                                        flierprops=dict(marker="o", markersize=3))
                        for box in bp["boxes"]:
                            box.set_facecolor(GREYS[j % len(GREYS)])
                    cell = bounds[(bounds.robots == robots)
                                  & np.isclose(bounds.help_density, hd)] \
                        if not bounds.empty else bounds
                    if len(cell):
                        for col in ("lower_bound", "upper_bound_estimate"):
                            ax.hlines(float(cell[col].iloc[0]), x - width / 2, x + width / 2,
                                      colors="black", linewidth=2)
            ax.set_xticks(range(len(d.sanet_robots)), [str(r) for r in d.sanet_robots])
            if b == len(blocks) - 1:
                ax.set_xlabel("robots")
            ax.set_title(_with_level(f"t = {_fmt(t)} s", label), fontsize="medium")
            ax.grid(axis="y", alpha=0.3)
        grid[b][0].set_ylabel(f"S ({d.entropy_method.replace('_', ' ')})")
    fig.suptitle(f"Experiment {d.id}: hierarchic social entropy (lines: bounds)" + _rows_note(d),
                 fontsize="medium")
    return _legend_below(fig, [Patch(facecolor=GREYS[j % len(GREYS)], edgecolor="black",
                                     label=f"help {hd * 1e6:g}e-6 /s")
                               for j, hd in enumerate(hds)])


# --- Figs. 6.10-6.15 ---------------------------------------------------------------------------

def task_final_distributions(source, experiment_id=None, *, robots: int | None = None,
                             agents: str = "ALL", value_bins: int = 10) -> Figure:
    """Figs. 6.10-6.12: the distribution of task probabilities at the end of the runs (the last
    snapshot of each agent), rows = help densities, columns = tasks, for one robot count
    (default: the first level). agents: ALL, MOTES or ROBOTS. A sweep: the rows once per
    level."""
    d = _data(source, experiment_id)
    robots = d.sanet_robots[0] if robots is None else robots

    def cell_snapshots(bd):
        snaps = bd.final_task_snapshots
        snaps = snaps[snaps.robots == robots]
        return snaps if agents == "ALL" else snaps[snaps.kind == agents.rstrip("S")]

    hds = d.help_densities
    cells, labels = _block_rows(d, hds, lambda hd: f"help {hd * 1e6:g}e-6 /s",
                                lambda bd, hd: (cell_snapshots(bd), hd))
    fig = _figure(4, len(cells), panel_in=(2.8, 2.0))
    if cell_snapshots(d).empty:
        return _no_data(fig, f"experiment {d.id}: no task snapshots for {robots} robots")
    axes = fig.subplots(len(cells), 4, sharex=True, squeeze=False)
    edges = np.linspace(0, 1, value_bins + 1)
    for r, (snaps, hd) in enumerate(cells):
        cell = snaps[np.isclose(snaps.help_density.astype(float), hd)]
        for c, task in enumerate(TASKS):
            ax = axes[r][c]
            vals = cell[f"p{c + 1}"].dropna().to_numpy(float)
            if len(vals):
                counts, _ = np.histogram(np.clip(vals, 0, 1), bins=edges)
                ax.bar(edges[:-1], counts / len(vals), width=np.diff(edges), align="edge",
                       color="0.6", edgecolor="black", linewidth=0.5)
            if r == 0:
                ax.set_title(TASK_LABELS[task], fontsize="small")
            if c == 0:
                ax.set_ylabel(f"{labels[r]}\nratio of agents", fontsize="small")
            if r == len(cells) - 1:
                ax.set_xlabel("P(task)")
    fig.suptitle(f"Experiment {d.id}: final task probabilities, {robots} robots "
                 f"({agents.lower()} agents, t = {_fmt(d.duration_s)} s)"
                 + _rows_note(d, "the rows once"), fontsize="medium")
    fig.tight_layout()  # room for the suptitle included
    return fig


def task_dynamics(source, experiment_id=None, *, robots: int | None = None, agents: str = "ALL",
                  time_bin_s: float | None = None, value_bins: int = 20) -> Figure:
    """Figs. 6.13-6.15: the distribution of task probabilities over time (as Fig. 4.13), rows =
    help densities, columns = tasks, for one robot count (default: the first level).
    time_bin_s default: about 30 bins, a multiple of the snapshot period. A sweep: the rows once
    per level."""
    d = _data(source, experiment_id)
    robots = d.sanet_robots[0] if robots is None else robots
    if time_bin_s is None:
        p = d.snapshot_period_s
        time_bin_s = max(1, round(d.duration_s / 30 / p)) * p
    cells, labels = _block_rows(d, d.help_densities, lambda hd: f"help {hd * 1e6:g}e-6 /s",
                                lambda bd, hd: (bd, hd))
    fig = _figure(4, len(cells), panel_in=(2.8, 2.0), extra_w_in=1.0, layout="constrained")
    axes = fig.subplots(len(cells), 4, sharex=True, sharey=True, squeeze=False)
    meshes = []
    for r, (bd, hd) in enumerate(cells):
        dist = bd.task_distribution(robots, hd, agents, time_bin_s, value_bins)
        for c, task in enumerate(TASKS):
            ax = axes[r][c]
            t = dist.tasks.get(task)
            if t is not None and t.counts.size:
                meshes.append(ax.pcolormesh(t.time_edges_s, t.value_edges, t.fractions().T,
                                            cmap="Greys", shading="flat"))
            if r == 0:
                ax.set_title(TASK_LABELS[task], fontsize="small")
            if c == 0:
                ax.set_ylabel(f"{labels[r]}\nP(task)", fontsize="small")
            if r == len(cells) - 1:
                ax.set_xlabel("t (s)")
    _shared_colorbar(fig, axes, meshes, "fraction of agents in the time bin")
    fig.suptitle(f"Experiment {d.id}: task probabilities over time, {robots} robots "
                 f"({agents.lower()} agents)" + _rows_note(d, "the rows once"),
                 fontsize="medium")
    return fig
