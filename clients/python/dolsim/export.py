"""Client.export(): an experiment's data as files, the same layout as `dolsim export ID --out DIR`
(server/export/experiment_export.cc, which REST GET /v1/experiments/{id}:export also streams; the
column lists are the server's, generated into dolsim/export_columns.py at build time):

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

# The column lists are the server's (server/export/run_metrics.cc, experiment_export.cc),
# generated into this package at build time (dolsim/export_columns.py, see
# server/export/export_columns_py.cc): RUN_COLUMNS, ROBOT_COLUMNS, TRACE_FILES. The values below
# are keyed by column name, so a column the server adds and this client does not fill fails
# loudly (KeyError) instead of shifting the others.
from .export_columns import ROBOT_COLUMNS, RUN_COLUMNS, TRACE_FILES  # noqa: E402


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
    values = {
        "run_id": run.id, "run_index": run.run_index,
        "state": service_pb2.JobState.Name(run.state), "kind": run.kind, "policy": run.policy,
        "robot": run.robot, "physics": run.physics,
        "group_size": run.group_size if foraging else "",
        "density": _num(run.density) if foraging else "",
        "robots": "" if foraging else run.robots,
        "help_density": "" if foraging else _num(run.help_density),
        "instance": run.instance, "speed_factors": ";".join(_num(f) for f in run.speed_factors),
        "factor_levels": ";".join(f"{lv.path}={lv.value}" for lv in run.factor_levels),
        "simulated_s": _num(run.simulated_s), "wall_s": _num(run.wall_seconds),
        "prey_appeared": result.prey_appeared if fr else "",
        "prey_retrieved": result.prey_retrieved if fr else "",
        "relative_performance": (_num(result.prey_retrieved / result.prey_appeared)
                                 if fr and result.prey_appeared else ""),
        "group_duty_time_s": _num(result.group_duty_time_s) if fr else "",
        "efficiency": _num(result.efficiency) if fr else "",
        "foragers": classes("FORAGER") if fr else "",
        "undecided": classes("UNDECIDED") if fr else "",
        "loafers": classes("LOAFER") if fr else "",
        "final_entropy": _num(s.final_entropy) if sr else "",
        "entropy_lower_bound": _num(s.lower_bound) if sr else "",
        "entropy_upper_bound_estimate": _num(s.upper_bound_estimate) if sr else "",
        "delivery_ratio": _num(s.delivery_ratio) if sr else "",
        "help_raised": s.help_raised if sr else "", "help_served": s.help_served if sr else "",
        "error": run.error,
    }
    return [values[name] for name, _, _ in RUN_COLUMNS]


def robot_row(run, b) -> list:
    """The robots.csv values of one robot `b` (a RobotResult) of a SUCCEEDED run."""
    values = {
        "run_id": run.id, "robot": b.robot, "speed_factor": _num(b.speed_factor),
        "retrieved": b.retrieved, "failures": b.failures, "duty_time_s": _num(b.duty_time_s),
        "final_pl": _num(b.final_pl), "final_mean_rest_s": _num(b.final_mean_rest_s),
        "final_class": b.final_class,
    }
    return [values[name] for name, _, _ in ROBOT_COLUMNS]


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
        rows = [robot_row(r, b) for r in done for b in answers[r.id].robots]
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
