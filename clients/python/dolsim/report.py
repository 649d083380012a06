"""python3 -m dolsim.report ID --server HOST:PORT --out DIR [--static ID2]

Writes every thesis figure that fits experiment ID as a PNG in DIR, and DIR/index.html showing
them beside the summary tables:

- prey retrieval: Fig. 4.7 (efficiency), 4.8 (retrieved prey) - or, when several learning rules
  are compared, Fig. 5.3 and 5.4 (one panel per group size, the rules side by side) -, 4.13
  (MindS-bots) or 4.14 (s-bots) (P_l, or T_l for ALLIANCE and Li, over time, one per learning
  rule), 4.15 (foragers / undecided / loafers: by P_l, by T_l for ALLIANCE and Li), 5.8 (final
  T_l); with density changes also 4.16 (classes before the change and at the end, and with
  `--static ID` a third bar: a group at the final density from the start, Sec. 4.11), 5.10 (T_l
  over time) and 5.11 (most active robots); heterogeneous groups add the forager share per speed
  factor table. The fitted efficiency model (Eq. 4.5: <alpha, beta,
  gamma> per policy with intervals, beside the thesis's Table 4.4 or 5.5) and its Q-Q plot
  (Fig. 4.10); a design the server cannot fit (FAILED_PRECONDITION: fewer than 2 densities or
  group sizes) gets a note instead, not a failure.
- SANET: Fig. 6.9 (entropy at 120/1200/2400/3600 s), and per robot count 6.10-6.12 (final task
  probabilities) and 6.13-6.15 (task probabilities over time).
- Sweeps (ExperimentSpec.factors): each figure once per combination of the factors' levels.

Exit status: 0 when every figure was written, 1 when some failed (index.html still lists them
with the error), 2 for bad arguments, an unknown experiment or a --static experiment that does not
pair with ID, 4 when the server is unreachable.
"""

from __future__ import annotations

import argparse
import html
import os
import sys
import time
from typing import Callable

import grpc
import pandas as pd
from google.protobuf import json_format

from dolsim import figures as F
from dolsim.client import Client, DolsimError
from dolsim.v1 import service_pb2


def _changes_text(d: F.ExperimentData, density: float) -> str:
    return "; ".join(F._change_text(*c) for c in F._changes(d, density))


def planned_figures(d: F.ExperimentData, static: F.ExperimentData | None = None
                    ) -> list[tuple[str, str, Callable]]:
    """(file stem, caption, function returning a Figure) for the experiment's kind and design.
    static: an experiment at the final density from the start, for Fig. 4.16's third bar.
    A sweep (ExperimentSpec.factors) gets every figure once per combination of levels (the stem
    ends with the levels, "-delta0.005", the caption names them)."""
    combos = d.factor_combinations()
    if combos == [{}] or d.levels:
        return _planned_figures(d, static)
    out = []
    for levels in combos:
        cell = d.at(levels)
        tag = "-".join(f"{p.split('.')[-1]}{v}" for p, v in levels.items())
        tag = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in tag)
        out += [(f"{stem}-{tag}", caption + cell.levels_label, make)
                for stem, caption, make in _planned_figures(cell, static)]
    return out


def _planned_figures(d: F.ExperimentData, static: F.ExperimentData | None
                     ) -> list[tuple[str, str, Callable]]:
    out = []
    if d.kind == "foraging":
        t = d.class_thresholds
        if len(d.adaptive_policies) > 1:  # Chapter 5: the rules compared
            out.append(("fig5-3-efficiency",
                        "Fig. 5.3: efficiency ν of the rules by prey density, one panel per group "
                        "size (boxes: rules side by side)", lambda: F.efficiency_comparison(d)))
            out.append(("fig5-4-performance",
                        "Fig. 5.4: retrieved prey of the rules by prey density, one panel per "
                        "group size", lambda: F.efficiency_comparison(d, measure="prey_retrieved")))
        else:
            extras = []
            if "ALWAYS_OUT" in d.policies and d.adaptive_policies:
                extras.append("diamonds: always-out median")
            if 1 in d.group_sizes and len(d.group_sizes) > 1:
                extras.append("line: one robot's median")
            more = f" ({'; '.join(extras)})" if extras else ""
            out.append(("fig4-7-efficiency",
                        f"Fig. 4.7: efficiency ν by prey density and group size{more}",
                        lambda: F.efficiency_boxplots(d)))
            out.append(("fig4-8-performance", f"Fig. 4.8: retrieved prey by prey density and "
                        f"group size{more}", lambda: F.efficiency_boxplots(d, measure="prey_retrieved")))
        if d.fit_error is None:
            out.append(("fig4-10-qq" if len(d.adaptive_policies) <= 1 else "fig5-7-qq",
                        f"Fig. {'4.10' if len(d.adaptive_policies) <= 1 else '5.7'}: normal Q-Q "
                        "plot of the residuals of the efficiency model (Eq. 4.5)",
                        lambda: F.efficiency_qq(d)))
        # Fig. 4.13 shows the MindS-bots, Fig. 4.14 the s-bots (Sec. 4.9).
        fig_no, who = ("4.13", "MindS-bots") if d.robot == "MINDSBOT" else ("4.14", "s-bots")
        for p in d.adaptive_policies:
            var = "T_l" if p in F.TIME_BASED_POLICIES else "P_l"
            marks = "; dashed lines: density changes" if d.density_changes else ""
            out.append((f"fig{fig_no.replace('.', '-')}-{var.lower().replace('_', '')}-{p.lower()}",
                        f"Fig. {fig_no} ({who}): distribution of {var} over time, {p} (rows: "
                        f"group size; columns: prey density; darker: more robots{marks})",
                        lambda p=p: F.pl_heatmaps(d, policy=p)))
        if d.adaptive_policies:
            classes = "; ".join(f"{p}: {t.describe(p)}" for p in d.adaptive_policies)
            out.append(("fig4-15-division-of-labour",
                        f"Fig. 4.15: foragers (top), undecided and loafers (bottom) at "
                        f"{d.duration_s:g} s, per prey density and group size ({classes})",
                        lambda: F.division_of_labour_bars(d)))
            out.append(("fig5-8-tl-distribution",
                        "Fig. 5.8: final T_l (1/P_l for P_l rules) per 100 s interval (0, 100], "
                        "(100, 200], ..., (500, 600], and all above 600 s in the last",
                        lambda: F.tl_distributions(d)))
        if d.density_changes and d.adaptive_policies:
            for dens in d.densities:
                tag = f"{dens:g}".replace(".", "_")
                changes = _changes_text(d, dens)
                for p in d.adaptive_policies:
                    third = ""
                    if static is not None:
                        third = (f", and experiment {static.id} at D = "
                                 f"{d.density_changes[-1][1]:g} from the start after "
                                 f"{F.static_time_s(d, static):g} s (static)")
                    out.append((f"fig4-16-change-{p.lower()}-d{tag}",
                                f"Fig. 4.16: division of labour of {p} just before the density "
                                f"change and at the end{third} (initial D = {dens:g}; {changes}; "
                                f"{t.describe(p)})",
                                lambda p=p, dens=dens: F.division_of_labour_change(
                                    d, policy=p, density=dens, static=static)))
                out.append((f"fig5-10-tl-dynamics-d{tag}",
                            f"Fig. 5.10: T_l (1/P_l for P_l rules) over time in the dynamic "
                            f"environment (initial D = {dens:g}; dashed line: {changes})",
                            lambda dens=dens: F.tl_dynamics(d, density=dens)))
                ranges = ", ".join(f"{p}: {F._rest_name(p)} in "
                                   f"{F._interval(p, *t.most_active_interval(p))}"
                                   for p in d.adaptive_policies)
                out.append((f"fig5-11-most-active-d{tag}",
                            f"Fig. 5.11: percentage of most active robots ({ranges}; "
                            f"initial D = {dens:g}; dashed line: {changes})",
                            lambda dens=dens: F.most_active_percentage(d, density=dens)))
    elif d.kind == "sanet":
        out.append(("fig6-9-entropy", "Fig. 6.9: hierarchic social entropy at 120, 1200, 2400 "
                    "and 3600 s (lines: lower bound and upper-bound estimate)",
                    lambda: F.entropy_boxplots(d)))
        for r in d.sanet_robots:
            out.append((f"fig6-10-final-tasks-{r}robots",
                        f"Figs. 6.10-6.12: final task probabilities, {r} robots",
                        lambda r=r: F.task_final_distributions(d, robots=r)))
            out.append((f"fig6-13-task-dynamics-{r}robots",
                        f"Figs. 6.13-6.15: task probabilities over time, {r} robots",
                        lambda r=r: F.task_dynamics(d, robots=r)))
    return out


# The thesis's fits (value, lower, upper of the 95 % interval), as clients/cli/report_command.cc.
THESIS_FITS = {
    "4.4": ("simulated s-bots, Sec. 4.8.4", {
        "VARIABLE_DELTA": ((0.65, 0.63, 0.66), (0.78, 0.76, 0.81), (0.33, 0.30, 0.36)),
        "ALWAYS_OUT": ((0.97, 0.95, 0.98), (0.95, 0.93, 0.98), (0.85, 0.79, 0.92))}),
    "5.5": ("simulated MindS-bots, Sec. 5.6", {
        "VARIABLE_DELTA": ((0.70, 0.66, 0.74), (0.58, 0.52, 0.63), (0.16, 0.13, 0.20)),
        "ALLIANCE": ((0.60, 0.55, 0.65), (0.52, 0.46, 0.58), (0.13, 0.01, 0.16)),
        "LI": ((0.69, 0.65, 0.72), (0.55, 0.50, 0.60), (0.15, 0.13, 0.19))}),
}


def _iv(v, lo, hi, digits=3) -> str:
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def fit_section(d: F.ExperimentData) -> tuple[str, bool]:
    """The fit table's HTML and whether it failed (a design that cannot be fitted, or a server
    without FitEfficiencyModel, is a note, not a failure)."""
    err = d.fit_error
    if err is not None:
        note = err.code in (grpc.StatusCode.FAILED_PRECONDITION, grpc.StatusCode.UNIMPLEMENTED)
        cls = "note" if note else "err"
        return (f"<h2>Efficiency model (Eq. 4.5)</h2><p class={cls}>Not fitted: "
                f"{html.escape(err.details or str(err))}</p>", not note)
    fit = d.efficiency_fit
    table_no = "5.5" if d.spec.foraging.robot == 2 or "ALLIANCE" in d.policies else "4.4"
    what, thesis = THESIS_FITS[table_no]
    rows = []
    factors = fit.table.attrs.get("factors", [])  # a sweep: a row per policy and factor cell
    for _, r in fit.table.iterrows():
        t = thesis.get(r.policy)
        rows.append({
            "policy": r.policy,
            **{path: r[path] for path in factors},
            "α": _iv(r.alpha, r.alpha_lower, r.alpha_upper),
            "β": _iv(r.beta, r.beta_lower, r.beta_upper),
            "γ": _iv(r.gamma, r.gamma_lower, r.gamma_upper),
            f"thesis α (Table {table_no})": _iv(*t[0], digits=2) if t else "–",
            f"thesis β": _iv(*t[1], digits=2) if t else "–",
            f"thesis γ": _iv(*t[2], digits=2) if t else "–",
            "runs used / input": f"{r.n_used} / {r.n_input}",
            "ν = 0": r.n_zero_efficiency, "outliers": r.n_outliers,
            "R²": r.r_squared, "adj. R²": r.adjusted_r_squared,
        })
    parts = [f"<h2>Efficiency model (Eq. 4.5): ln ν = α ln D − β ln G + ln γ</h2>",
             _table(pd.DataFrame(rows)),
             f"<p>{100 * fit.confidence:g} % confidence intervals; thesis values: Table "
             f"{table_no} ({html.escape(what)}). Outliers: {html.escape(fit.outlier_rule)}.</p>"]
    if fit.crossover:
        parts.append(f"<p>Crossover (Eq. 4.6): {html.escape(fit.crossover['description'])}</p>")
    return "".join(parts), False


def _table(df, floatfmt="{:.4g}") -> str:
    if df is None or df.empty:
        return "<p><em>none</em></p>"
    return df.to_html(index=False, border=0, classes="t", na_rep="–",
                      float_format=lambda x: floatfmt.format(x))


class StaticPairingError(ValueError):
    """--static names an experiment that cannot give Fig. 4.16's third bar."""


def write_report(client: Client, experiment_id: int, out_dir: str, log=sys.stderr,
                 static_id: int | None = None) -> int:
    """Writes the figures and index.html into out_dir (created). Returns the number of figures
    that failed. static_id: a static experiment (the dynamic one's final density from the start)
    for Fig. 4.16's third bar. Raises DolsimError when an experiment cannot be read and
    StaticPairingError when static_id does not fit."""
    d = F.ExperimentData(client, experiment_id)
    exp = d.experiment  # NOT_FOUND etc. raise here
    static = None
    if static_id is not None:
        static = F.ExperimentData(client, static_id)
        static.experiment  # noqa: B018  NOT_FOUND raises here
        why = F.check_static_pairing(d, static)
        if why is not None:
            raise StaticPairingError(f"--static {static_id}: {why}")
    os.makedirs(out_dir, exist_ok=True)
    state = service_pb2.JobState.Name(exp.state)
    if state != "SUCCEEDED":
        print(f"dolsim.report: experiment {experiment_id} is {state}; the report covers its "
              "finished runs", file=log)
    written, failed = [], []
    for stem, caption, make in planned_figures(d, static):
        t0 = time.monotonic()
        try:
            fig = make()
            path = os.path.join(out_dir, stem + ".png")
            fig.savefig(path, dpi=fig.dpi)
            written.append((stem + ".png", caption))
            print(f"dolsim.report: {path} ({time.monotonic() - t0:.1f} s)", file=log)
        except Exception as e:  # noqa: BLE001  one figure's failure must not stop the others
            failed.append((stem, caption, f"{type(e).__name__}: {e}" if not isinstance(
                e, DolsimError) else str(e)))
            print(f"dolsim.report: {stem} failed: {e}", file=log)

    parts = []
    try:
        summary = d.summary
        parts.append("<h2>Summary</h2>" + _table(summary))
        parts.append(f"<p>{summary.attrs.get('runs', 0)} runs summarised; "
                     f"{summary.attrs.get('simulated_seconds', 0):.6g} simulated s in "
                     f"{summary.attrs.get('wall_seconds', 0):.4g} wall s.</p>")
        if d.kind == "foraging" and not d.speed_factors.empty:
            parts.append("<h2>Forager share per speed factor (Sec. 4.10)</h2>"
                         + _table(d.speed_factors))
    except DolsimError as e:
        parts.append(f"<h2>Summary</h2><p class=err>{html.escape(str(e))}</p>")
    if d.kind == "foraging":
        section, fit_failed = fit_section(d)
        parts.append(section)
        if fit_failed:
            failed.append(("efficiency-model", "Efficiency model (Eq. 4.5)", str(d.fit_error)))
    try:
        counts = d.runs.groupby("state").size().rename("runs").reset_index()
        parts.append("<h2>Runs</h2>" + _table(counts))
    except DolsimError as e:
        parts.append(f"<p class=err>{html.escape(str(e))}</p>")
    parts.append("<h2>Figures</h2>")
    for name, caption in written:
        parts.append(f'<figure><img src="{html.escape(name)}" alt="{html.escape(caption)}">'
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    for stem, caption, err in failed:
        parts.append(f"<p class=err><b>{html.escape(caption)}</b>: not drawn: "
                     f"{html.escape(err)}</p>")
    spec_json = json_format.MessageToJson(exp.spec, indent=2)
    title = f"dolsim experiment {exp.id}: {exp.name}"
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1400px; }}
table.t {{ border-collapse: collapse; font-size: 90%; }}
table.t th, table.t td {{ padding: 2px 8px; border-bottom: 1px solid #ddd; text-align: right; }}
figure {{ margin: 1.5em 0; }} figure img {{ max-width: 100%; border: 1px solid #eee; }}
figcaption {{ color: #444; }} .err {{ color: #a00; }} .note {{ color: #555; font-style: italic; }} pre {{ background: #f6f6f6; padding: 1em; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p>State {state}: {exp.runs_succeeded} succeeded, {exp.runs_failed} failed,
{exp.runs_cancelled} cancelled of {exp.runs_total} runs ({html.escape(d.kind)}).</p>
<details><summary>Spec</summary><pre>{html.escape(spec_json)}</pre></details>
{''.join(parts)}
</body></html>
"""
    with open(os.path.join(out_dir, "index.html"), "w", encoding="utf-8") as f:
        f.write(page)
    print(f"dolsim.report: {os.path.join(out_dir, 'index.html')}: {len(written)} figures"
          + (f", {len(failed)} failed" if failed else ""), file=log)
    return len(failed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m dolsim.report",
                                 description="Thesis figures and summary tables of one experiment")
    ap.add_argument("experiment_id", type=int)
    ap.add_argument("--server", default=os.environ.get("DOLSIM_SERVER", "127.0.0.1:50051"),
                    help="dolsimd gRPC address (default $DOLSIM_SERVER or 127.0.0.1:50051)")
    ap.add_argument("--out", required=True, help="output directory (created)")
    ap.add_argument("--token", default=None,
                    help="bearer token for dolsimd --auth-tokens (default $DOLSIM_TOKEN)")
    ap.add_argument("--tls-ca", default=None,
                    help="connect with TLS trusting this CA file (default $DOLSIM_TLS_CA)")
    ap.add_argument("--tls-cert", default=None, help="client certificate for mutual TLS")
    ap.add_argument("--tls-key", default=None, help="its private key")
    ap.add_argument("--timeout", type=float, default=60.0, help="deadline per call (s)")
    ap.add_argument("--static", type=int, default=None, metavar="ID",
                    help="a static experiment (the final density of ID's density change from "
                         "the start, same robot) for the third bar of Fig. 4.16 (Sec. 4.11)")
    args = ap.parse_args(argv)
    try:
        client = Client(args.server, timeout=args.timeout, token=args.token, tls_ca=args.tls_ca,
                        tls_cert=args.tls_cert, tls_key=args.tls_key)
    except ValueError as e:
        print(f"dolsim.report: {e}", file=sys.stderr)
        return 2
    with client:
        try:
            failed = write_report(client, args.experiment_id, args.out, static_id=args.static)
        except StaticPairingError as e:
            print(f"dolsim.report: {e}", file=sys.stderr)
            return 2
        except DolsimError as e:
            print(f"dolsim.report: {e}", file=sys.stderr)
            if e.code == grpc.StatusCode.UNAVAILABLE:
                return 4
            return 2 if e.code in (grpc.StatusCode.NOT_FOUND,
                                   grpc.StatusCode.INVALID_ARGUMENT) else 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
