"""Client.export(): an experiment's data as files, the same layout as `dolsim export ID --out DIR`
(server/export/experiment_export.cc, which REST GET /v1/experiments/{id}:export also streams; the
column lists below copy those of server/export/run_metrics.cc and experiment_export.cc):

    README.md        every file and every column, with its unit
    spec.json        the spec (dolsim submit / Client.submit take it back)
    experiment.json  the experiment: state, counts, times
    summary.json     the per-cell summary (GetExperimentSummary, proto field names)
    runs.csv         one line a run: factors and, for SUCCEEDED runs, the metrics
    robots.csv       prey retrieval: one line per robot of each SUCCEEDED run
    pl.csv, transitions.csv   prey retrieval: P_l change points, state transitions
    entropy.csv, tasks.csv    SANET: entropy traces, task-probability snapshots

Trace files hold the ExportTrace CSV of every SUCCEEDED run, each line prefixed with its run_id.
"""

from __future__ import annotations

import csv
import io
import os

from google.protobuf import json_format

from .v1 import service_pb2

# (name, unit, what) of runs.csv.
RUN_COLUMNS = [
    ("run_id", "", "the run's id"),
    ("run_index", "", "position in the experiment's expansion, from 0"),
    ("state", "", "QUEUED, RUNNING, SUCCEEDED, FAILED or CANCELLED"),
    ("kind", "", "foraging (prey retrieval, Ch. 4-5) or sanet (Ch. 6)"),
    ("policy", "", "rest policy (prey retrieval)"),
    ("robot", "", "robot model (prey retrieval): SBOT or MINDSBOT"),
    ("physics", "", "physics fidelity (prey retrieval): PLANAR or WHEELED"),
    ("group_size", "robots", "robots in the group (prey retrieval)"),
    ("density", "1/s", "initial prey density D: probability per second that a prey appears"),
    ("robots", "robots", "robots in the network (SANET)"),
    ("help_density", "1/s", "help requests per mote per second (SANET)"),
    ("instance", "", "instance number; runs of the same instance share the arena's random streams"),
    ("speed_factors", "", "heterogeneous groups: the robots' speed factors, separated by ';'"),
    ("simulated_s", "s", "simulated time reached"),
    ("wall_s", "s", "wall-clock time the run took"),
    ("prey_appeared", "prey", "prey that appeared in the arena"),
    ("prey_retrieved", "prey", "performance: prey retrieved to the nest"),
    ("relative_performance", "", "prey retrieved / prey appeared (empty when none appeared)"),
    ("group_duty_time_s", "s", "sum over robots of the time spent out of the nest"),
    ("efficiency", "1/s", "nu = prey retrieved / group duty time (Eq. 4.4)"),
    ("foragers", "robots", "robots whose final class is FORAGER (spec classThresholds)"),
    ("undecided", "robots", "robots whose final class is UNDECIDED"),
    ("loafers", "robots", "robots whose final class is LOAFER"),
    ("final_entropy", "bits", "SANET: hierarchic social entropy at the end (spec's method)"),
    ("entropy_lower_bound", "bits", "SANET: entropy with uniform task probabilities (t = 0)"),
    ("entropy_upper_bound_estimate", "bits", "SANET: median of the upper-bound search's local maxima"),
    ("delivery_ratio", "", "SANET: data packets delivered to the base / originated"),
    ("help_raised", "requests", "SANET: help requests raised by motes"),
    ("help_served", "requests", "SANET: help requests a robot arrived for"),
    ("error", "", "why the run failed, if it did"),
]
ROBOT_COLUMNS = [
    ("run_id", "", "the run's id (runs.csv)"),
    ("robot", "", "robot index in the group, from 0"),
    ("speed_factor", "", "multiplier of the robot's maximum speed (1 in homogeneous groups)"),
    ("retrieved", "prey", "prey this robot retrieved"),
    ("failures", "trips", "searches that ended without a prey (give-ups)"),
    ("duty_time_s", "s", "time this robot spent out of the nest"),
    ("final_pl", "1/s", "P_l at the end: probability per second of leaving the nest"),
    ("final_mean_rest_s", "s", "mean rest time at the end: T_l (ALLIANCE, Li) or 1 / P_l"),
    ("final_class", "", "FORAGER, UNDECIDED or LOAFER (spec classThresholds)"),
]
# file, ExportTrace kind, SANET?, columns after run_id, what.
TRACE_FILES = [
    ("pl.csv", "PL", False,
     [("robot", "", "robot index in the group, from 0"),
      ("t_s", "s", "simulated time of the change"),
      ("pl", "1/s", "P_l from t_s on: probability per second of leaving the nest"),
      ("tl_s", "s", "T_l from t_s on (ALLIANCE, Li); empty for the probability rules")],
     "Every robot's P_l (and T_l) change points: a value holds from its t_s until that robot's "
     "next line, and to the end of the run after the last."),
    ("transitions.csv", "TRANSITIONS", False,
     [("robot", "", "robot index in the group, from 0"),
      ("seq", "", "emission order within the run: of two transitions at the same t_s, the later "
                  "has the larger seq"),
      ("t_s", "s", "simulated time of the transition"),
      ("from_state", "", "REST, SEARCH, RETRIEVE, DEPOSIT or GIVE_UP (Fig. 4.2)"),
      ("to_state", "", "the state entered")],
     "Every robot's controller state transitions."),
    ("entropy.csv", "ENTROPY", True,
     [("t_s", "s", "simulated time of the sample"),
      ("single_linkage", "bits x m", "hierarchic social entropy S, single-linkage clustering"),
      ("balch_cu", "bits x m", "S by Balch's U-diametric clustering")],
     "The hierarchic social entropy of each run over time (Sec. 6.8.1)."),
    ("tasks.csv", "TASKS", True,
     [("t_s", "s", "simulated time of the snapshot"),
      ("agent", "", "agent id: motes 0..motes-1, then the robots"),
      ("kind", "", "MOTE or ROBOT"),
      ("x_m", "m", "position, x"), ("y_m", "m", "position, y"),
      ("p1", "", "probability of task T1 (temperature), Eq. 6.1"),
      ("p2", "", "probability of task T2 (sound)"),
      ("p3", "", "probability of task T3 (video)"),
      ("p4", "", "probability of task T4 (help)")],
     "Every agent's task probabilities and position at each snapshot."),
]


def _num(v) -> str:
    """Shortest text that reads back as the same number (whole floats without ".0")."""
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def run_row(run, result) -> list:
    """The runs.csv values of one run (`result`: its RunResult, or None)."""
    foraging = run.kind != "sanet"
    fr = result is not None and foraging
    sr = result is not None and not foraging

    def classes(name):
        return sum(1 for b in result.robots if b.final_class == name)
    s = result.sanet if sr else None
    return [
        run.id, run.run_index, service_pb2.JobState.Name(run.state), run.kind, run.policy,
        run.robot, run.physics,
        run.group_size if foraging else "", _num(run.density) if foraging else "",
        "" if foraging else run.robots, "" if foraging else _num(run.help_density),
        run.instance, ";".join(_num(f) for f in run.speed_factors),
        _num(run.simulated_s), _num(run.wall_seconds),
        result.prey_appeared if fr else "", result.prey_retrieved if fr else "",
        _num(result.prey_retrieved / result.prey_appeared) if fr and result.prey_appeared else "",
        _num(result.group_duty_time_s) if fr else "", _num(result.efficiency) if fr else "",
        classes("FORAGER") if fr else "", classes("UNDECIDED") if fr else "",
        classes("LOAFER") if fr else "",
        _num(s.final_entropy) if sr else "", _num(s.lower_bound) if sr else "",
        _num(s.upper_bound_estimate) if sr else "", _num(s.delivery_ratio) if sr else "",
        s.help_raised if sr else "", s.help_served if sr else "", run.error,
    ]


def _columns_table(columns, with_run_id) -> str:
    out = "| column | unit | what |\n| --- | --- | --- |\n"
    if with_run_id:
        out += "| run_id |  | the run (runs.csv) |\n"
    return out + "".join(f"| {n} | {u} | {w} |\n" for n, u, w in columns)


def _csv_text(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def export(client, experiment_id: int, out_dir: str, force: bool = False) -> list[str]:
    """Writes the experiment's files into out_dir (created); returns their paths. A non-empty
    out_dir raises FileExistsError unless force."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise NotADirectoryError(out_dir)
    if os.path.isdir(out_dir) and os.listdir(out_dir) and not force:
        raise FileExistsError(f"{out_dir} is not empty; force=True overwrites its files")
    exp = client.experiment(experiment_id)
    runs = client._list_all(
        "ListRuns", service_pb2.ListRunsRequest(experiment_id=experiment_id, page_size=10000),
        "runs")
    done = [r for r in runs if r.state == service_pb2.SUCCEEDED]
    answers = dict(zip((r.id for r in done), client._unary_many(
        client._traces, "GetRunResult",
        [service_pb2.GetRunResultRequest(run_id=r.id) for r in done])))
    summary = client.summary_proto(experiment_id)
    os.makedirs(out_dir, exist_ok=True)
    written = []

    def write(name, text):
        path = os.path.join(out_dir, name)
        with open(path, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        written.append(path)

    sanet = exp.spec.WhichOneof("kind") == "sanet"
    write("spec.json", json_format.MessageToJson(exp.spec) + "\n")
    write("experiment.json", json_format.MessageToJson(exp) + "\n")
    write("summary.json", json_format.MessageToJson(summary, preserving_proto_field_name=True) + "\n")
    write("runs.csv", _csv_text([c[0] for c in RUN_COLUMNS],
                                [run_row(r, answers.get(r.id)) for r in runs]))
    if not sanet:
        rows = [[r.id, b.robot, _num(b.speed_factor), b.retrieved, b.failures, _num(b.duty_time_s),
                 _num(b.final_pl), _num(b.final_mean_rest_s), b.final_class]
                for r in done for b in answers[r.id].robots]
        write("robots.csv", _csv_text([c[0] for c in ROBOT_COLUMNS], rows))
    readme = (f"# Experiment {exp.id}: {exp.name}\n\nExported by the Python client "
              f"(Client.export): state {service_pb2.JobState.Name(exp.state)}, {len(runs)} runs, "
              f"{len(done)} succeeded. CSV files have a header line; an empty field means the "
              "column does not apply to that line.\n\n| file | what |\n| --- | --- |\n"
              "| spec.json | the spec as submitted |\n| experiment.json | the experiment |\n"
              "| summary.json | the per-cell summary |\n"
              "| runs.csv | one line a run: its factors and, for SUCCEEDED runs, its metrics |\n")
    if not sanet:
        readme += "| robots.csv | one line per robot of each SUCCEEDED run |\n"
    traces = [t for t in TRACE_FILES if t[2] == sanet]
    readme += "".join(f"| {f} | {about} |\n" for f, _, _, _, about in traces)
    readme += "\n## runs.csv\n\n" + _columns_table(RUN_COLUMNS, False)
    if not sanet:
        readme += "\n## robots.csv\n\n" + _columns_table(ROBOT_COLUMNS, False)
    for name, kind, _, columns, about in traces:
        lines = ["run_id," + ",".join(c[0] for c in columns) + "\n"]
        for r in done:
            text = client.export_trace(r.id, kind)
            body = text.split("\n", 1)[1] if "\n" in text else ""
            lines.extend(f"{r.id},{line}\n" for line in body.splitlines())
        write(name, "".join(lines))
        readme += f"\n## {name}\n\n{about}\n\n" + _columns_table(columns, True)
    write("README.md", readme)
    return written
