"""`Client`: dolsimd's gRPC API (proto/dolsim/v1/service.proto) as Python calls.

Single objects come back as the protobuf messages of `dolsim.v1` (typed, documented in the
.proto files); tables come back as pandas DataFrames; 2-D histograms as `Distribution`.
Every call has a deadline (`Client(timeout=...)`, per call or per page of a stream); a failed call
raises `DolsimError` with the gRPC code and the server's message. Thread-safe (one gRPC channel).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import sys
import time
from typing import Any, Iterable, Mapping, Sequence

import grpc
import numpy as np
import pandas as pd
from google.protobuf import json_format

try:
    from dolsim.v1 import (analysis_service_pb2, analysis_service_pb2_grpc, service_pb2,
                           service_pb2_grpc, spec_pb2, summary_pb2)
except ImportError as e:  # the package is used from the source tree, not build/python
    raise ImportError(
        "dolsim.v1 (the generated stubs) is missing: build the `dolsim_python` target "
        "(cmake --build BUILD --target dolsim_python) and put BUILD/python on PYTHONPATH"
    ) from e

#: Deadline of every unary call and of each page of a stream (s), unless Client(timeout=...).
DEFAULT_TIMEOUT_S = 30.0
#: One WatchExperiment stream lasts at most this long, then is reopened (as the CLI does): long
#: experiments are watched to the end and a dead server is still noticed.
WATCH_STREAM_S = 600.0
#: Unary calls issued at once when fetching one result per run.
_MAX_IN_FLIGHT = 32
_TERMINAL = {service_pb2.SUCCEEDED, service_pb2.FAILED, service_pb2.CANCELLED}


class DolsimError(Exception):
    """A failed RPC: `code` is the grpc.StatusCode, `details` the server's message."""

    def __init__(self, method: str, code: grpc.StatusCode, details: str):
        self.method = method
        self.code = code
        self.details = details or ""
        super().__init__(f"{method}: {code.name}: {self.details}")


class ExperimentNotSucceeded(RuntimeError):
    """`Client.wait(check=True)`: the experiment ended FAILED or CANCELLED (`.experiment`)."""

    def __init__(self, experiment: "service_pb2.Experiment"):
        self.experiment = experiment
        state = service_pb2.JobState.Name(experiment.state)
        super().__init__(
            f"experiment {experiment.id} ended {state}: {experiment.runs_succeeded} succeeded, "
            f"{experiment.runs_failed} failed, {experiment.runs_cancelled} cancelled "
            f"of {experiment.runs_total} runs")


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A 2-D histogram over time bins x value bins (GetPlDistribution, one task of
    GetTaskDistribution). counts[t, v] = observations in time bin t with value in bin v."""

    time_edges_s: np.ndarray  # time_bins + 1
    value_edges: np.ndarray   # value_bins + 1
    counts: np.ndarray        # (time_bins, value_bins), int64
    runs: int

    def fractions(self) -> np.ndarray:
        """counts divided by each time bin's total (rows with no observation stay 0)."""
        totals = self.counts.sum(axis=1, keepdims=True)
        return np.divide(self.counts, totals, out=np.zeros(self.counts.shape), where=totals > 0)

    def frame(self) -> pd.DataFrame:
        """Long form: one row per (time bin, value bin)."""
        nt, nv = self.counts.shape
        return pd.DataFrame({
            "t_from_s": np.repeat(self.time_edges_s[:-1], nv),
            "t_to_s": np.repeat(self.time_edges_s[1:], nv),
            "value_from": np.tile(self.value_edges[:-1], nt),
            "value_to": np.tile(self.value_edges[1:], nt),
            "count": self.counts.reshape(-1),
        })


@dataclasses.dataclass(frozen=True)
class TaskDistribution:
    """GetTaskDistribution: one `Distribution` per task, in the proto's order (T1..T4)."""

    tasks: dict  # task name (e.g. "T1_TEMPERATURE") -> Distribution
    runs: int


def _distribution(time_edges, value_edges, rows, runs) -> Distribution:
    t = np.asarray(list(time_edges), dtype=float)
    v = np.asarray(list(value_edges), dtype=float)
    counts = np.zeros((max(len(t) - 1, 0), max(len(v) - 1, 0)), dtype=np.int64)
    for i, row in enumerate(rows):
        if i < counts.shape[0]:
            c = list(row.counts)[: counts.shape[1]]
            counts[i, : len(c)] = c
    return Distribution(t, v, counts, int(runs))


def parse_spec(spec: Any) -> "spec_pb2.ExperimentSpec":
    """An ExperimentSpec from a message, a dict, a JSON string or a path to a JSON file (protobuf's
    JSON mapping, unknown fields refused). Raises ValueError naming what is wrong."""
    if isinstance(spec, spec_pb2.ExperimentSpec):
        return spec
    msg = spec_pb2.ExperimentSpec()
    try:
        if isinstance(spec, Mapping):
            return json_format.ParseDict(spec, msg)
        if isinstance(spec, (str, os.PathLike)) and not str(spec).lstrip().startswith("{"):
            with open(spec, encoding="utf-8") as f:
                return json_format.Parse(f.read(), msg)
        if isinstance(spec, (str, bytes)):
            return json_format.Parse(spec, msg)
    except json_format.ParseError as e:
        raise ValueError(f"bad experiment spec: {e}") from None
    raise TypeError(f"spec must be an ExperimentSpec, dict, JSON text or path, not {type(spec)}")


def _opt(msg, field: str) -> float:
    """An optional scalar field, NaN when absent."""
    return getattr(msg, field) if msg.HasField(field) else math.nan


def _enum_value(enum, value, what: str) -> int:
    if isinstance(value, int):
        return value
    try:
        return enum.Value(str(value).upper())
    except ValueError:
        raise ValueError(f"{what}: unknown value {value!r}; allowed {list(enum.keys())}") from None


class _CallDetails(collections.namedtuple(
        "_CallDetails", ("method", "timeout", "metadata", "credentials", "wait_for_ready",
                         "compression")), grpc.ClientCallDetails):
    pass


class _BearerToken(grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor):
    """Adds `authorization: Bearer <token>` to every call (dolsimd --auth-tokens). Metadata, not
    call credentials: gRPC sends call credentials only over TLS, and dolsimd on loopback may be
    plaintext."""

    def __init__(self, token: str):
        self._pair = ("authorization", "Bearer " + token)

    def _details(self, d):
        metadata = list(d.metadata or []) + [self._pair]
        return _CallDetails(d.method, d.timeout, metadata, d.credentials,
                            getattr(d, "wait_for_ready", None), getattr(d, "compression", None))

    def intercept_unary_unary(self, continuation, client_call_details, request):
        return continuation(self._details(client_call_details), request)

    def intercept_unary_stream(self, continuation, client_call_details, request):
        return continuation(self._details(client_call_details), request)


def _read_pem(path: str, what: str) -> bytes:
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ValueError(f"{what}: cannot read {path!r}: {e.strerror}") from None
    if b"-----BEGIN " not in data:
        raise ValueError(f"{what}: {path!r} is not a PEM file (no -----BEGIN line)")
    return data


class Client:
    """Talks to one dolsimd over gRPC: plaintext, or TLS with `tls_ca` (or `tls=True`).

    address: "host:port" of dolsimd's gRPC listener. timeout: deadline in seconds of every unary
    call and of each page of a streamed answer. token: the bearer token of dolsimd --auth-tokens
    (default $DOLSIM_TOKEN; None or "" sends none). tls_ca: PEM file of the CAs to trust (default
    $DOLSIM_TLS_CA), tls=True: TLS with gRPC's default roots; tls_cert/tls_key: a client
    certificate for mutual TLS (defaults $DOLSIM_TLS_CERT, $DOLSIM_TLS_KEY). For tests,
    `stubs=(experiment_stub, trace_stub)` or `(experiment_stub, trace_stub, analysis_stub)`
    replaces the channel.
    """

    def __init__(self, address: str = "127.0.0.1:50051", *, timeout: float = DEFAULT_TIMEOUT_S,
                 channel: grpc.Channel | None = None, stubs: tuple | None = None,
                 token: str | None = None, tls: bool = False, tls_ca: str | None = None,
                 tls_cert: str | None = None, tls_key: str | None = None):
        self.address = address
        self.timeout = float(timeout)
        self._channel = None
        if stubs is not None:
            self._experiments, self._traces = stubs[0], stubs[1]
            self._analysis = stubs[2] if len(stubs) > 2 else None
            return
        if token is None:
            token = os.environ.get("DOLSIM_TOKEN", "")
        if token and not all(0x21 <= ord(c) <= 0x7e for c in token):
            raise ValueError("token: a token is printable ASCII without spaces")
        tls_ca = tls_ca if tls_ca is not None else os.environ.get("DOLSIM_TLS_CA") or None
        tls_cert = tls_cert if tls_cert is not None else os.environ.get("DOLSIM_TLS_CERT") or None
        tls_key = tls_key if tls_key is not None else os.environ.get("DOLSIM_TLS_KEY") or None
        if (tls_cert is None) != (tls_key is None):
            raise ValueError("tls_cert and tls_key go together: give both or neither")
        options = [("grpc.max_receive_message_length", 256 << 20)]
        if channel is None:
            if tls or tls_ca or tls_cert:
                creds = grpc.ssl_channel_credentials(
                    root_certificates=_read_pem(tls_ca, "tls_ca") if tls_ca else None,
                    private_key=_read_pem(tls_key, "tls_key") if tls_key else None,
                    certificate_chain=_read_pem(tls_cert, "tls_cert") if tls_cert else None)
                channel = grpc.secure_channel(address, creds, options=options)
            else:
                channel = grpc.insecure_channel(address, options=options)
        self._raw_channel = channel
        self._channel = grpc.intercept_channel(channel, _BearerToken(token)) if token else channel
        self._experiments = service_pb2_grpc.ExperimentServiceStub(self._channel)
        self._traces = service_pb2_grpc.TraceServiceStub(self._channel)
        self._analysis = analysis_service_pb2_grpc.AnalysisServiceStub(self._channel)

    def close(self) -> None:
        if self._channel is not None:
            self._raw_channel.close()
            self._channel = None

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- plumbing -----------------------------------------------------------------------------

    def _unary(self, stub, method: str, request, timeout: float | None = None):
        try:
            return getattr(stub, method)(request, timeout=timeout or self.timeout)
        except grpc.RpcError as e:
            raise DolsimError(method, e.code(), e.details()) from None

    def _unary_many(self, stub, method: str, requests: Sequence) -> list:
        """The same unary call for many requests, at most _MAX_IN_FLIGHT at a time; answers in
        request order."""
        call = getattr(stub, method)
        out = []
        for start in range(0, len(requests), _MAX_IN_FLIGHT):
            futures = [call.future(r, timeout=self.timeout)
                       for r in requests[start:start + _MAX_IN_FLIGHT]]
            for f in futures:
                try:
                    out.append(f.result())
                except grpc.RpcError as e:
                    raise DolsimError(method, e.code(), e.details()) from None
        return out

    def _stream(self, stub, method: str, request, timeout: float | None = None):
        try:
            yield from getattr(stub, method)(request, timeout=timeout or self.timeout)
        except grpc.RpcError as e:
            raise DolsimError(method, e.code(), e.details()) from None

    def _list_all(self, method: str, request, items: str) -> list:
        """Every page of an AIP-158 list."""
        out = []
        while True:
            page = self._unary(self._experiments, method, request)
            out.extend(getattr(page, items))
            if not page.next_page_token:
                return out
            request.page_token = page.next_page_token

    # --- experiments --------------------------------------------------------------------------

    def submit(self, spec: Any, request_id: str | None = None,
               instances: int | None = None) -> int:
        """Submits an experiment and returns its id. spec: an ExperimentSpec, a dict, JSON text or
        a JSON file's path. instances: replaces the spec's instance count (instances per factor
        cell; the server checks it, [1, 100000]). The same request_id with the same spec returns
        the same experiment (ALREADY_EXISTS with another spec)."""
        parsed = parse_spec(spec)
        if instances is not None:
            parsed.instances = int(instances)
        request = service_pb2.SubmitExperimentRequest(spec=parsed, request_id=request_id or "")
        return self._unary(self._experiments, "SubmitExperiment", request).id

    def experiment(self, experiment_id: int) -> "service_pb2.Experiment":
        return self._unary(self._experiments, "GetExperiment",
                           service_pb2.GetExperimentRequest(id=experiment_id))

    def cancel(self, experiment_id: int) -> "service_pb2.Experiment":
        return self._unary(self._experiments, "CancelExperiment",
                           service_pb2.CancelExperimentRequest(id=experiment_id))

    def experiments(self) -> pd.DataFrame:
        """Every experiment: id, name, state, runs_total .. runs_running, progress, times, owner
        (the submitting principal with dolsimd --auth-tokens, else ""), queue_position (QUEUED
        experiments: the runs the server's fair order claims before their first, 0 = next;
        missing (<NA>) otherwise)."""
        exps = self._list_all("ListExperiments", service_pb2.ListExperimentsRequest(page_size=1000),
                              "experiments")
        cols = ["id", "name", "state", "runs_total", "runs_succeeded", "runs_failed",
                "runs_cancelled", "runs_running", "progress", "created_at_ms", "finished_at_ms",
                "owner", "queue_position"]
        frame = pd.DataFrame(
            [[e.id, e.name, service_pb2.JobState.Name(e.state), e.runs_total, e.runs_succeeded,
              e.runs_failed, e.runs_cancelled, e.runs_running, e.progress, e.created_at_ms,
              e.finished_at_ms, e.owner, queue_position(e)] for e in exps], columns=cols)
        frame["queue_position"] = frame["queue_position"].astype("Int64")
        return frame

    def wait(self, experiment_id: int, progress: bool = True, timeout: float | None = None,
             check: bool = True) -> "service_pb2.Experiment":
        """Follows WatchExperiment until the experiment ends and returns its final state.

        progress: a progress line on stderr. timeout: overall limit in seconds (None: none; each
        stream still has a WATCH_STREAM_S deadline and is reopened). check: raise
        ExperimentNotSucceeded unless it SUCCEEDED. Raises DolsimError if the server goes away,
        TimeoutError when `timeout` passes first."""
        deadline = None if timeout is None else time.monotonic() + timeout
        printer = _ProgressPrinter(experiment_id) if progress else None
        last = None
        request = service_pb2.WatchExperimentRequest(id=experiment_id)
        try:
            while last is None or last.state not in _TERMINAL:
                left = WATCH_STREAM_S if deadline is None else deadline - time.monotonic()
                if left <= 0:
                    state = service_pb2.JobState.Name(last.state) if last else "unseen"
                    raise TimeoutError(f"experiment {experiment_id} still {state} after "
                                       f"{timeout} s")
                got_event = False
                try:
                    for event in self._experiments.WatchExperiment(
                            request, timeout=min(left, WATCH_STREAM_S)):
                        got_event = True
                        last = event.experiment
                        if printer:
                            printer.update(last, event.eta_s)
                except grpc.RpcError as e:
                    # Our own stream deadline while the experiment goes on: watch again.
                    if e.code() != grpc.StatusCode.DEADLINE_EXCEEDED or not got_event:
                        raise DolsimError("WatchExperiment", e.code(), e.details()) from None
                    continue
                if last is None or last.state not in _TERMINAL:
                    # The stream ended without a terminal event (dolsimd shutting down).
                    raise DolsimError("WatchExperiment", grpc.StatusCode.UNAVAILABLE,
                                      f"the server ended the watch of experiment {experiment_id} "
                                      "before it finished")
        finally:
            if printer:
                printer.finish()
        if check and last.state != service_pb2.SUCCEEDED:
            raise ExperimentNotSucceeded(last)
        return last

    def runs(self, experiment_id: int) -> pd.DataFrame:
        """The experiment's runs in run_index order, one row each: id, run_index, state, kind, the
        foraging factors (policy, robot, physics, group_size, density, speed_factors), the SANET
        factors (robots, help_density), instance, simulated_s, wall_seconds, error."""
        runs = self._list_all(
            "ListRuns", service_pb2.ListRunsRequest(experiment_id=experiment_id, page_size=1000),
            "runs")
        return runs_frame(runs)

    # --- results and summaries ----------------------------------------------------------------

    def run_result(self, run_id: int) -> "service_pb2.RunResult":
        """One SUCCEEDED run's result (FAILED_PRECONDITION for a run that has not succeeded)."""
        return self._unary(self._traces, "GetRunResult",
                           service_pb2.GetRunResultRequest(run_id=run_id))

    def results(self, experiment_id: int, runs: pd.DataFrame | None = None):
        """(per-run DataFrame, per-robot DataFrame) of every SUCCEEDED run; one GetRunResult per
        run. See run_results_frame / robot_results_frame for the columns."""
        runs = self.runs(experiment_id) if runs is None else runs
        done = runs[runs.state == "SUCCEEDED"]
        answers = self._unary_many(
            self._traces, "GetRunResult",
            [service_pb2.GetRunResultRequest(run_id=int(r)) for r in done.id])
        return run_results_frame(done, answers), robot_results_frame(done, answers)

    def summary_proto(self, experiment_id: int) -> "summary_pb2.ExperimentSummary":
        return self._unary(self._traces, "GetExperimentSummary",
                           service_pb2.GetExperimentSummaryRequest(experiment_id=experiment_id))

    def summary(self, experiment_id: int) -> pd.DataFrame:
        """GetExperimentSummary as one row per factor cell (see summary_frame); the experiment-wide
        figures (runs, wall_seconds, simulated_seconds, name, kind) are in `.attrs`."""
        return summary_frame(self.summary_proto(experiment_id))

    # --- traces -------------------------------------------------------------------------------

    def pl_trace(self, run_id: int, robot: int | None = None, step: float | None = None,
                 from_s: float | None = None, to_s: float | None = None,
                 page_size: int = 0) -> pd.DataFrame:
        """A run's P_l trace: columns robot, t_s, pl, tl_s (NaN for rules without T_l).
        step > 0: resampled on the grid from_s + k step (the server's SQL); otherwise the change
        points. Follows next_page_token until the end (the server caps points per response)."""
        request = service_pb2.GetPlTraceRequest(run_id=run_id, step_s=step or 0.0,
                                                page_size=page_size)
        if robot is not None:
            request.robot = robot
        if from_s is not None:
            request.from_s = from_s
        if to_s is not None:
            request.to_s = to_s
        points = []
        while True:
            token = ""
            for chunk in self._stream(self._traces, "GetPlTrace", request):
                points.extend(chunk.points)
                token = chunk.next_page_token or token
            if not token:
                break
            request.page_token = token
        return pl_points_frame(points)

    def pl_distribution(self, experiment_id: int, policy: str, group_size: int, density: float,
                        value: str = "PL", time_bin_s: float = 0.0, value_bins: int = 0,
                        value_min: float | None = None,
                        value_max: float | None = None, factor_levels=None) -> Distribution:
        """GetPlDistribution of one factor cell: value "PL" (P_l) or "MEAN_REST_S" (1/P_l, T_l for
        ALLIANCE and Li). 0 / None: the server's defaults (100 s bins, 20 value bins, the rule's
        range or 0..700 s). factor_levels: a sweep's cell, one level of every factor, as
        {path: value} or ["path=value", ...] (default: every level's runs)."""
        request = service_pb2.GetPlDistributionRequest(
            experiment_id=experiment_id, policy=policy, group_size=int(group_size),
            density=float(density),
            value=_enum_value(service_pb2.GetPlDistributionRequest.Value, value, "value"),
            time_bin_s=time_bin_s, value_bins=value_bins,
            factor_levels=level_texts(factor_levels))
        if value_min is not None:
            request.value_min = value_min
        if value_max is not None:
            request.value_max = value_max
        d = self._unary(self._traces, "GetPlDistribution", request)
        return _distribution(d.time_edges_s, d.value_edges, d.counts, d.runs)

    def export_trace(self, run_id: int, kind: str = "PL") -> str:
        """ExportTrace as CSV text: PL, TRANSITIONS, ENTROPY or TASKS."""
        request = service_pb2.ExportTraceRequest(
            run_id=run_id, kind=_enum_value(service_pb2.ExportTraceRequest.Kind, kind, "kind"))
        return b"".join(c.csv for c in self._stream(self._traces, "ExportTrace", request)).decode()

    def export(self, experiment_id: int, out_dir: str, force: bool = False) -> list[str]:
        """Writes the experiment's spec, experiment, summary, runs.csv, robots.csv, the traces of
        its SUCCEEDED runs and a README naming every column with its unit into out_dir, as
        `dolsim export` does (dolsim.export); returns the paths. A non-empty out_dir raises
        FileExistsError unless force."""
        from . import export as _export
        return _export.export(self, experiment_id, out_dir, force)

    # --- SANET (Ch. 6) ------------------------------------------------------------------------

    def entropy(self, run_id: int, from_s: float | None = None,
                to_s: float | None = None) -> pd.DataFrame:
        """A SANET run's hierarchic social entropy: columns t_s, single_linkage, balch_cu."""
        return entropy_frame(self._unary(self._traces, "GetEntropyTrace",
                                         _entropy_request(run_id, from_s, to_s)))

    def entropies(self, run_ids: Iterable[int], from_s: float | None = None,
                  to_s: float | None = None) -> pd.DataFrame:
        """entropy() of many runs at once, with a run_id column."""
        run_ids = [int(r) for r in run_ids]
        answers = self._unary_many(self._traces, "GetEntropyTrace",
                                   [_entropy_request(r, from_s, to_s) for r in run_ids])
        frames = [entropy_frame(a).assign(run_id=r) for r, a in zip(run_ids, answers)]
        if not frames:
            return entropy_frame(service_pb2.EntropyTrace()).assign(run_id=pd.Series(dtype="int64"))
        return pd.concat(frames, ignore_index=True)

    def task_snapshots(self, run_id: int, agent: int | None = None, from_s: float | None = None,
                       to_s: float | None = None, page_size: int = 0) -> pd.DataFrame:
        """A SANET run's task-probability snapshots: t_s, agent, kind (MOTE/ROBOT), x_m, y_m,
        p1..p4 (T1 temperature, T2 sound, T3 video, T4 help). Follows next_page_token."""
        request = service_pb2.GetTaskSnapshotsRequest(run_id=run_id, page_size=page_size)
        if agent is not None:
            request.agent = agent
        if from_s is not None:
            request.from_s = from_s
        if to_s is not None:
            request.to_s = to_s
        snaps = []
        while True:
            page = self._unary(self._traces, "GetTaskSnapshots", request)
            snaps.extend(page.snapshots)
            if not page.next_page_token:
                break
            request.page_token = page.next_page_token
        return task_snapshots_frame(snaps)

    def task_distribution(self, experiment_id: int, robots: int, help_density: float,
                          agents: str = "ALL", time_bin_s: float = 0.0, value_bins: int = 0,
                          value_min: float | None = None,
                          value_max: float | None = None, factor_levels=None) -> TaskDistribution:
        """GetTaskDistribution of one SANET cell (Figs. 6.10-6.15); agents ALL, MOTES or ROBOTS.
        0 / None: the server's defaults (600 s bins, 20 bins over 0..1). factor_levels: a
        sweep's cell, as in pl_distribution()."""
        request = service_pb2.GetTaskDistributionRequest(
            experiment_id=experiment_id, robots=int(robots), help_density=float(help_density),
            agents=_enum_value(service_pb2.GetTaskDistributionRequest.Agents, agents, "agents"),
            time_bin_s=time_bin_s, value_bins=value_bins,
            factor_levels=level_texts(factor_levels))
        if value_min is not None:
            request.value_min = value_min
        if value_max is not None:
            request.value_max = value_max
        d = self._unary(self._traces, "GetTaskDistribution", request)
        return TaskDistribution(
            {t.task: _distribution(d.time_edges_s, d.value_edges, t.counts, d.runs)
             for t in d.tasks}, int(d.runs))

    # --- analysis (issue 5, server side: proto/dolsim/v1/analysis_service.proto) ------------

    def _analysis_call(self, method: str, request):
        if self._analysis is None:
            raise DolsimError(method, grpc.StatusCode.UNIMPLEMENTED,
                              "this Client has no AnalysisService stub")
        return self._unary(self._analysis, method, request)

    def fit_proto(self, experiment_id: int, *, policies: Sequence[str] | None = None,
                  confidence: float | None = None, outlier_threshold: float | None = None,
                  outlier_passes: int | None = None, crossover: Sequence[str] | None = None,
                  include_points: bool = True,
                  factor_levels=None) -> "analysis_service_pb2.EfficiencyModel":
        """FitEfficiencyModel as the message (see fit())."""
        request = analysis_service_pb2.FitEfficiencyModelRequest(
            experiment_id=int(experiment_id), policies=_names(policies, "policies"),
            crossover=_names(crossover, "crossover"), include_points=bool(include_points),
            factor_levels=level_texts(factor_levels))
        if crossover is not None and len(request.crossover) != 2:
            raise ValueError(f"crossover: name two policies (A, B), not {list(crossover)!r}")
        if confidence is not None:
            request.confidence = float(confidence)
        if outlier_threshold is not None:
            request.outlier_threshold = float(outlier_threshold)
        if outlier_passes is not None:
            request.outlier_passes = int(outlier_passes)
        return self._analysis_call("FitEfficiencyModel", request)

    def fit(self, experiment_id: int, *, policies: Sequence[str] | None = None,
            confidence: float | None = None, outlier_threshold: float | None = None,
            outlier_passes: int | None = None, crossover: Sequence[str] | None = None,
            include_points: bool = True, factor_levels=None) -> "EfficiencyFit":
        """FitEfficiencyModel: ln nu = alpha ln D - beta ln G + delta per policy (Sec. 4.8.4,
        Eq. 4.5), gamma = e^delta, over the experiment's SUCCEEDED runs.

        policies: RestPolicy names (default every policy of the spec); confidence: two-sided
        level of the intervals (server default 0.95); outlier_threshold / outlier_passes: the
        rejection rule (default |studentised residual| > 3.5, one pass); crossover: (A, B) for
        Eq. 4.6 (default: the learning rule against ALWAYS_OUT when exactly those two are
        fitted); include_points: also every used run with its fitted value and residual.
        A sweep (ExperimentSpec.factors) gets one fit per policy and factor cell (a column per
        factor); factor_levels ({path: value} or ["path=value", ...]) fits only the cells at
        those levels. None: the server's default. Returns an EfficiencyFit (tables per policy
        and cell, Q-Q points, crossovers). Raises DolsimError FAILED_PRECONDITION when a policy
        cannot be fitted (the design needs >= 2 densities, >= 2 group sizes and >= 4 runs with
        nu > 0, in every factor cell)."""
        return efficiency_fit(self.fit_proto(
            experiment_id, policies=policies, confidence=confidence,
            outlier_threshold=outlier_threshold, outlier_passes=outlier_passes,
            crossover=crossover, include_points=include_points, factor_levels=factor_levels))

    def compare_proto(self, experiment_id: int, comparisons, correction=None,
                      permutations: int = 0, seed: int = 0
                      ) -> "analysis_service_pb2.GroupComparisons":
        """CompareGroups as the message (see compare())."""
        if isinstance(comparisons, (Mapping, analysis_service_pb2.Comparison)):
            comparisons = [comparisons]
        request = analysis_service_pb2.CompareGroupsRequest(
            experiment_id=int(experiment_id),
            comparisons=[parse_comparison(c, f"comparisons[{i}]")
                         for i, c in enumerate(comparisons)],
            correction=_correction(correction), permutations=int(permutations),
            seed=int(seed))
        if not request.comparisons:
            raise ValueError("comparisons: give at least one")
        return self._analysis_call("CompareGroups", request)

    def compare(self, experiment_id: int, comparisons, correction=None,
                permutations: int = 0, seed: int = 0) -> pd.DataFrame:
        """CompareGroups: the thesis's statistical tests, one row per result (an ANOVA gives two).

        comparisons: a list of `Comparison` messages or dicts (one dict alone is accepted), e.g.
        {"test": "wilcoxon_signed_rank", "metric": "efficiency", "alternative": "greater",
         "groups": ["VARIABLE_DELTA", {"policy": "ALWAYS_OUT", "group_size": 4}]}:
        enum names in any case, a group as a policy name or a GroupSelector dict (a sweep's
        levels as "factor_levels": {path: value} or ["path=value", ...]; "experiment_id": a group
        of another experiment run with the same seed and instances); other keys (paired,
        median, at_s, forager_above, label) as in the proto. correction: None (the
        server's default: Bonferroni when several p-values), "bonferroni", "none", or True /
        False. permutations, seed: the PERMUTATION test (0: server defaults 10000 and 1).
        Columns: COMPARISON_COLUMNS; attrs: experiment_id, correction."""
        return comparisons_frame(self.compare_proto(experiment_id, comparisons, correction,
                                                    permutations, seed))

    def division_of_labour_proto(self, experiment_id: int, *,
                                 times_s: Sequence[float] | None = None,
                                 loafer_below: float | None = None,
                                 forager_above: float | None = None,
                                 most_active_step_s: float | None = None,
                                 table_forager_above: float | None = None,
                                 tl_bin_s: float | None = None,
                                 forager_tl_s: float | None = None,
                                 loafer_tl_s: float | None = None, factor_levels=None
                                 ) -> "analysis_service_pb2.DivisionOfLabour":
        """GetDivisionOfLabour as the message (see division_of_labour())."""
        request = analysis_service_pb2.GetDivisionOfLabourRequest(
            experiment_id=int(experiment_id),
            times_s=[float(t) for t in (times_s if times_s is not None else [])],
            factor_levels=level_texts(factor_levels))
        for field, value in (("loafer_below", loafer_below), ("forager_above", forager_above),
                             ("most_active_step_s", most_active_step_s),
                             ("table_forager_above", table_forager_above),
                             ("tl_bin_s", tl_bin_s), ("forager_tl_s", forager_tl_s),
                             ("loafer_tl_s", loafer_tl_s)):
            if value is not None:
                setattr(request, field, float(value))
        return self._analysis_call("GetDivisionOfLabour", request)

    def division_of_labour(self, experiment_id: int, *, times_s: Sequence[float] | None = None,
                           loafer_below: float | None = None, forager_above: float | None = None,
                           most_active_step_s: float | None = None,
                           table_forager_above: float | None = None,
                           tl_bin_s: float | None = None, forager_tl_s: float | None = None,
                           loafer_tl_s: float | None = None,
                           factor_levels=None) -> "DivisionOfLabour":
        """GetDivisionOfLabour: per factor cell, the forager / undecided / loafer proportions at
        times_s (default: each density change and the end; Figs. 4.15, 4.16), the share of most
        active robots on a grid of most_active_step_s (default 100 s; Fig. 5.11), the final T_l
        histogram in tl_bin_s bins (default 100 s; Fig. 5.8) and, for heterogeneous groups,
        Table 4.6 with its chi-squared and ANOVA. Classes: by P_l (loafer_below, forager_above)
        for the probability rules, by T_l (forager_tl_s, loafer_tl_s) for ALLIANCE and Li; the
        thresholds default to the spec's. A sweep's cells differ by their factor levels too (a
        column per factor); factor_levels ({path: value} or ["path=value", ...]) keeps the
        cells at those levels. None: the server's default. Returns a DivisionOfLabour of
        DataFrames."""
        return division_of_labour_result(self.division_of_labour_proto(
            experiment_id, times_s=times_s, loafer_below=loafer_below,
            forager_above=forager_above, most_active_step_s=most_active_step_s,
            table_forager_above=table_forager_above, tl_bin_s=tl_bin_s,
            forager_tl_s=forager_tl_s, loafer_tl_s=loafer_tl_s, factor_levels=factor_levels))


def queue_position(e) -> int | None:
    """A QUEUED experiment's position in the server's queue: how many runs its fair order claims
    before the experiment's first (0: next); None when the server sent none (not QUEUED)."""
    return e.queue_position if e.HasField("queue_position") else None


def _entropy_request(run_id, from_s, to_s):
    request = service_pb2.GetEntropyTraceRequest(run_id=int(run_id))
    if from_s is not None:
        request.from_s = from_s
    if to_s is not None:
        request.to_s = to_s
    return request


# --- protos -> DataFrames (pure; tested with hand-made messages) ------------------------------

RUN_COLUMNS = ["id", "experiment_id", "run_index", "state", "kind", "policy", "robot", "physics",
               "group_size", "density", "instance", "speed_factors", "robots", "help_density",
               "simulated_s", "wall_seconds", "error"]


def level_texts(levels) -> list[str]:
    """A request's factor levels as the service takes them, "path=value" each, from None, a
    {path: value} mapping or a sequence of "path=value" texts (bools as true / false)."""
    if levels is None:
        return []
    if isinstance(levels, str):
        levels = [levels]
    if isinstance(levels, Mapping):
        out = []
        for path, value in levels.items():
            if isinstance(value, bool):
                value = "true" if value else "false"
            elif isinstance(value, float):
                value = repr(value)
            out.append(f"{path}={value}")
        return out
    return [str(v) for v in levels]


def levels_label(levels) -> str:
    """"path=value, ..." of a message's factor_levels ("" without)."""
    return ", ".join(f"{l.path}={l.value}" for l in levels)


def factor_paths(items: Iterable) -> list[str]:
    """The factor paths (ExperimentSpec.factors) of messages with `factor_levels`, in order of
    first appearance."""
    paths: list[str] = []
    for item in items:
        for level in item.factor_levels:
            if level.path not in paths:
                paths.append(level.path)
    return paths


def _with_factors(df: pd.DataFrame, items: Sequence, paths: list[str] | None = None,
                  repeat: Sequence[int] | None = None) -> pd.DataFrame:
    """df plus one column per factor path (named by the path, e.g.
    "policyOverrides.variableDelta.delta") holding each row's level as a number (FactorLevel's
    number: the value, 1 / 0 for bools, the enum's number; NaN where a row has none). Row i of df
    belongs to items[i], or with `repeat`, the rows come repeat[j] at a time for items[j]."""
    items = list(items)
    paths = factor_paths(items) if paths is None else paths
    if not paths:
        return df
    per_item = [{l.path: l.number for l in item.factor_levels} for item in items]
    if repeat is not None:
        per_row = [levels for levels, n in zip(per_item, repeat) for _ in range(n)]
    else:
        per_row = per_item
    for path in paths:
        df[path] = [levels.get(path, math.nan) for levels in per_row]
    df.attrs["factors"] = paths
    return df


def runs_frame(runs: Iterable) -> pd.DataFrame:
    """One row per run (RUN_COLUMNS), then one column per factor of the spec (factor_paths),
    holding the run's level as a number."""
    runs = list(runs)
    rows = [[r.id, r.experiment_id, r.run_index, service_pb2.JobState.Name(r.state), r.kind,
             r.policy, r.robot, r.physics, r.group_size, r.density, r.instance,
             tuple(r.speed_factors), r.robots, r.help_density, r.simulated_s, r.wall_seconds,
             r.error] for r in runs]
    return _with_factors(pd.DataFrame(rows, columns=RUN_COLUMNS), runs)


_FACTORS = ["kind", "policy", "robot", "physics", "group_size", "density", "instance",
            "speed_factors", "robots", "help_density"]


def run_results_frame(runs: pd.DataFrame, results: Sequence) -> pd.DataFrame:
    """One row per run: run_id, the run's factors, prey_appeared, prey_retrieved,
    group_duty_time_s, efficiency (nu, Eq. 4.4), relative_performance (NaN when no prey appeared),
    simulated_s and, for SANET runs, the SanetRunResult scalars (sanet_ prefix where ambiguous)."""
    rows = []
    levels = _factor_columns(runs)
    for (_, run), res in zip(runs.iterrows(), results):
        row = {"run_id": int(run.id), **{k: run[k] for k in _FACTORS},
               **{k: run[k] for k in levels}}
        row.update(prey_appeared=res.prey_appeared, prey_retrieved=res.prey_retrieved,
                   group_duty_time_s=res.group_duty_time_s, efficiency=res.efficiency,
                   relative_performance=(res.prey_retrieved / res.prey_appeared
                                         if res.prey_appeared else math.nan),
                   simulated_s=res.simulated_s)
        if res.HasField("sanet"):
            s = res.sanet
            row.update(motes=s.motes, events=s.events, entropy_method=s.entropy_method,
                       lower_bound=s.lower_bound, upper_bound_estimate=s.upper_bound_estimate,
                       final_entropy=s.final_entropy, delivery_ratio=s.delivery_ratio,
                       help_raised=s.help_raised, help_served=s.help_served,
                       help_served_ratio=s.help_served_ratio,
                       median_time_to_serve_s=_opt(s, "median_time_to_serve_s"))
        rows.append(row)
    cols = ["run_id", *_FACTORS, *levels, "prey_appeared", "prey_retrieved",
            "group_duty_time_s", "efficiency", "relative_performance", "simulated_s"]
    df = pd.DataFrame(rows, columns=None if rows else cols)
    if levels:
        df.attrs["factors"] = levels
    return df


def _factor_columns(runs: pd.DataFrame) -> list[str]:
    """The factor columns of a runs frame (named by their paths, which always hold a '.')."""
    return [c for c in runs.columns if "." in c]


ROBOT_RESULT_COLUMNS = ["run_id", "policy", "robot_model", "group_size", "density", "instance",
                        "robot", "speed_factor", "retrieved", "failures", "duty_time_s",
                        "final_pl", "final_mean_rest_s", "final_class"]


def robot_results_frame(runs: pd.DataFrame, results: Sequence) -> pd.DataFrame:
    """One row per robot of every foraging run. `robot` is the robot's index in its group and
    `robot_model` the run's robot model (SBOT, MINDSBOT); final_mean_rest_s is 1/P_l, or T_l for
    ALLIANCE and Li (Fig. 5.8); final_class FORAGER, UNDECIDED or LOAFER."""
    rows = []
    levels = _factor_columns(runs)
    for (_, run), res in zip(runs.iterrows(), results):
        for r in res.robots:
            rows.append([int(run.id), run.policy, run.robot, run.group_size, run.density,
                         run.instance, r.robot, r.speed_factor, r.retrieved, r.failures,
                         r.duty_time_s, r.final_pl, r.final_mean_rest_s, r.final_class,
                         *[run[k] for k in levels]])
    df = pd.DataFrame(rows, columns=ROBOT_RESULT_COLUMNS + levels)
    if levels:
        df.attrs["factors"] = levels
    return df


def pl_points_frame(points: Sequence) -> pd.DataFrame:
    return pd.DataFrame({
        "robot": np.fromiter((p.robot for p in points), dtype=np.int32, count=len(points)),
        "t_s": np.fromiter((p.t_s for p in points), dtype=float, count=len(points)),
        "pl": np.fromiter((p.pl for p in points), dtype=float, count=len(points)),
        "tl_s": np.fromiter((p.tl_s if p.HasField("tl_s") else math.nan for p in points),
                            dtype=float, count=len(points)),
    })


def entropy_frame(trace) -> pd.DataFrame:
    pts = list(trace.points)
    return pd.DataFrame({"t_s": [p.t_s for p in pts],
                         "single_linkage": [p.single_linkage for p in pts],
                         "balch_cu": [p.balch_cu for p in pts]}, dtype=float)


TASKS = ["T1_TEMPERATURE", "T2_SOUND", "T3_VIDEO", "T4_HELP"]


def task_snapshots_frame(snaps: Sequence) -> pd.DataFrame:
    rows = []
    for s in snaps:
        p = list(s.p) + [math.nan] * (4 - len(s.p))
        rows.append([s.t_s, s.agent, s.kind, s.x_m, s.y_m, *p[:4]])
    return pd.DataFrame(rows, columns=["t_s", "agent", "kind", "x_m", "y_m",
                                       "p1", "p2", "p3", "p4"])


GROUP_COLUMNS = ["policy", "robot", "group_size", "density", "runs", "median_efficiency",
                 "median_performance", "median_relative_performance", "classified_by",
                 "forager_fraction", "undecided_fraction", "loafer_fraction",
                 "most_active_fraction"]
SANET_GROUP_COLUMNS = ["robots", "help_density", "runs", "lower_bound", "upper_bound_estimate",
                       "delivery_ratio", "help_served_ratio"]


def summary_frame(s) -> pd.DataFrame:
    """One row per factor cell. Prey retrieval: GROUP_COLUMNS (median_relative_performance NaN
    when absent). SANET: SANET_GROUP_COLUMNS plus `entropy_<T>s` per report time T (the median
    entropy, ascending T). attrs: experiment_id, name, kind, runs, wall_seconds,
    simulated_seconds; `by_speed_factor` (heterogeneous groups) is speed_factor_frame()."""
    if len(s.sanet_groups):
        times = sorted({t for g in s.sanet_groups for t in g.median_entropy})
        rows = [[g.robots, g.help_density, g.runs, g.lower_bound, g.upper_bound_estimate,
                 g.delivery_ratio, _opt(g, "help_served_ratio"),
                 *[g.median_entropy.get(t, math.nan) for t in times]] for g in s.sanet_groups]
        df = pd.DataFrame(rows, columns=SANET_GROUP_COLUMNS + [f"entropy_{t}s" for t in times])
        df = _with_factors(df, s.sanet_groups)
        kind = "sanet"
    else:
        rows = [[g.policy, g.robot, g.group_size, g.density, g.runs, g.median_efficiency,
                 g.median_performance, _opt(g, "median_relative_performance"),
                 g.classified_by, g.forager_fraction, g.undecided_fraction, g.loafer_fraction,
                 g.most_active_fraction] for g in s.groups]
        df = _with_factors(pd.DataFrame(rows, columns=GROUP_COLUMNS), s.groups)
        kind = "foraging" if rows else ""
    df.attrs.update(experiment_id=s.experiment_id, name=s.name, kind=kind, runs=s.runs,
                    wall_seconds=s.wall_seconds, simulated_seconds=s.simulated_seconds)
    return df


def speed_factor_frame(s) -> pd.DataFrame:
    """Heterogeneous groups (Sec. 4.10): one row per (cell, speed factor); a sweep's cells differ
    by their factor levels too (a column per factor, as in summary_frame)."""
    rows = [[g.policy, g.robot, g.group_size, g.density, b.speed_factor, b.forager_fraction,
             b.robots] for g in s.groups for b in g.by_speed_factor]
    df = pd.DataFrame(rows, columns=["policy", "robot", "group_size", "density", "speed_factor",
                                     "forager_fraction", "robots"])
    return _with_factors(df, s.groups, repeat=[len(g.by_speed_factor) for g in s.groups])


# --- analysis: requests and results ----------------------------------------------------------

def _names(values, what: str) -> list[str]:
    """RestPolicy names (upper-cased; enum numbers accepted) of a policies / crossover option."""
    if values is None:
        return []
    if isinstance(values, (str, int)):
        values = [values]
    out = []
    for v in values:
        out.append(spec_pb2.RestPolicy.Name(v) if isinstance(v, int) else str(v).upper())
    return out


_CORRECTIONS = {None: "CORRECTION_UNSPECIFIED", True: "BONFERRONI", False: "NONE"}


def _correction(value) -> int:
    C = analysis_service_pb2.CompareGroupsRequest.Correction
    if isinstance(value, bool) or value is None:
        return C.Value(_CORRECTIONS[value])
    return _enum_value(C, value, "correction")


def parse_comparison(c, what: str = "comparison") -> "analysis_service_pb2.Comparison":
    """A Comparison from a message or a dict (proto field names or their JSON camelCase, enum
    names in any case, a group as a policy name or a GroupSelector dict). Unknown keys and
    values raise ValueError naming them."""
    if isinstance(c, analysis_service_pb2.Comparison):
        return c
    if not isinstance(c, Mapping):
        raise TypeError(f"{what}: a Comparison or a dict, not {type(c).__name__}")
    d = dict(c)
    for key, enum in (("test", analysis_service_pb2.StatisticalTest),
                      ("metric", analysis_service_pb2.Metric),
                      ("alternative", analysis_service_pb2.TestAlternative)):
        if key in d and d[key] is not None:
            name = d[key].replace(".", "_") if isinstance(d[key], str) else d[key]
            d[key] = _enum_value(enum, name, f"{what}.{key}")
    groups = []
    for i, g in enumerate(d.pop("groups", []) or []):
        if isinstance(g, analysis_service_pb2.GroupSelector):
            g = json_format.MessageToDict(g, preserving_proto_field_name=True)
        elif isinstance(g, (str, int)):
            g = {"policy": g}
        elif not isinstance(g, Mapping):
            raise TypeError(f"{what}.groups[{i}]: a policy name, a dict or a GroupSelector")
        g = dict(g)
        if "policy" in g:
            g["policy"] = _names(g["policy"], "policy")[0]
        for key in ("factor_levels", "factorLevels"):
            if key in g:
                g[key] = level_texts(g[key])
        groups.append(g)
    d["groups"] = groups
    d = {k: v for k, v in d.items() if v is not None}
    try:
        return json_format.ParseDict(d, analysis_service_pb2.Comparison())
    except json_format.ParseError as e:
        raise ValueError(f"{what}: {e}") from None


FIT_COLUMNS = [
    "policy",
    "alpha", "alpha_lower", "alpha_upper", "alpha_se",
    "beta", "beta_lower", "beta_upper", "beta_se",
    "gamma", "gamma_lower", "gamma_upper",
    "delta", "delta_lower", "delta_upper", "delta_se",
    "n_input", "n_used", "n_zero_efficiency", "n_invalid", "n_outliers",
    "degrees_of_freedom", "r_squared", "adjusted_r_squared", "residual_std_error"]
FIT_POINT_COLUMNS = ["policy", "run_id", "density", "group_size", "efficiency", "fitted_ln",
                     "residual", "standardised_residual", "outlier"]


@dataclasses.dataclass(frozen=True)
class EfficiencyFit:
    """FitEfficiencyModel's answer (Eq. 4.5, Tables 4.4 / 5.5).

    table: one row per policy (FIT_COLUMNS): alpha, beta, gamma, delta = ln gamma with their
    confidence interval (_lower, _upper) and standard error (_se; gamma's is delta's), the run
    counts (n_input = n_used + n_zero_efficiency + n_invalid + n_outliers), R^2, adjusted R^2,
    residual standard error. qq: policy, theoretical, sample (Fig. 4.10). points: the used runs
    (with include_points) and the dropped outliers (outlier=True), FIT_POINT_COLUMNS.
    crossover: None or dict policy_a, policy_b, c, k, a_better_below, description (Eq. 4.6),
    for an experiment with one factor cell. Sweeps (ExperimentSpec.factors): one table row per
    policy and factor cell, and table, qq, points and crossovers get one column per factor
    (named by its path, the level as a number; attrs["factors"]). crossovers: one row per factor
    cell (CROSSOVER_COLUMNS and the factor columns)."""

    experiment_id: int
    confidence: float
    outlier_threshold: float
    outlier_passes: int
    outlier_rule: str
    table: pd.DataFrame
    qq: pd.DataFrame
    points: pd.DataFrame
    crossover: dict | None
    crossovers: pd.DataFrame
    proto: Any = dataclasses.field(repr=False, compare=False)

    def fit_of(self, policy: str, at: Mapping | None = None) -> pd.Series:
        """The table's row of one policy; in a sweep, of the factor cell `at` ({path: level}
        for the factors to match; default the first cell)."""
        rows = self.table[self.table.policy == policy.upper()]
        for path, value in (at or {}).items():
            if path not in rows.columns:
                raise KeyError(f"{path!r} is not a factor; factors: "
                               f"{self.table.attrs.get('factors', [])}")
            rows = rows[rows[path] == float(value)]
        if rows.empty:
            where = f" at {dict(at)}" if at else ""
            raise KeyError(f"{policy!r} was not fitted{where}; fitted: {list(self.table.policy)}")
        return rows.iloc[0]


CROSSOVER_COLUMNS = ["policy_a", "policy_b", "c", "k", "a_better_below", "description"]


def _point_row(policy, p, outlier):
    return [policy, p.run_id, p.density, p.group_size, p.efficiency,
            math.nan if outlier else p.fitted_ln, p.residual, p.standardised_residual, outlier]


def efficiency_fit(m) -> EfficiencyFit:
    """An EfficiencyModel message as an EfficiencyFit."""
    rows, qq, points, qq_n, points_n = [], [], [], [], []
    for f in m.fits:
        row = [f.policy]
        for name in ("alpha", "beta"):
            e = getattr(f, name)
            row += [e.value, e.lower, e.upper, e.std_error]
        row += [f.gamma.value, f.gamma.lower, f.gamma.upper]
        row += [f.delta.value, f.delta.lower, f.delta.upper, f.delta.std_error]
        row += [f.n_input, f.n_used, f.n_zero_efficiency, f.n_invalid, f.n_outliers,
                f.degrees_of_freedom, f.r_squared, f.adjusted_r_squared, f.residual_std_error]
        rows.append(row)
        qq += [[f.policy, q.theoretical, q.sample] for q in f.qq]
        points += [_point_row(f.policy, p, False) for p in f.points]
        points += [_point_row(f.policy, p, True) for p in f.outliers]
        qq_n.append(len(f.qq))
        points_n.append(len(f.points) + len(f.outliers))
    crossover = None
    if m.HasField("crossover"):
        x = m.crossover
        crossover = dict(policy_a=x.policy_a, policy_b=x.policy_b, c=x.c, k=x.k,
                         a_better_below=x.a_better_below, description=x.description)
    paths = factor_paths(list(m.fits) + list(m.crossovers))
    table = _with_factors(pd.DataFrame(rows, columns=FIT_COLUMNS), m.fits, paths)
    table.attrs.update(experiment_id=m.experiment_id, confidence=m.confidence,
                       outlier_rule=m.outlier_rule)
    crossovers = _with_factors(
        pd.DataFrame([[x.policy_a, x.policy_b, x.c, x.k, x.a_better_below, x.description]
                      for x in m.crossovers], columns=CROSSOVER_COLUMNS), m.crossovers, paths)
    return EfficiencyFit(
        experiment_id=m.experiment_id, confidence=m.confidence,
        outlier_threshold=m.outlier_threshold, outlier_passes=m.outlier_passes,
        outlier_rule=m.outlier_rule, table=table,
        qq=_with_factors(pd.DataFrame(qq, columns=["policy", "theoretical", "sample"]), m.fits,
                         paths, qq_n),
        points=_with_factors(pd.DataFrame(points, columns=FIT_POINT_COLUMNS), m.fits, paths,
                             points_n),
        crossover=crossover, crossovers=crossovers, proto=m)


COMPARISON_COLUMNS = ["label", "test", "method", "metric", "term", "alternative", "n", "pairs",
                      "statistic_name", "statistic", "df", "df2", "p_value",
                      "p_value_unadjusted", "effect_size_name", "effect_size", "groups",
                      "group_n", "group_median", "group_mean", "group_levels",
                      "group_experiments"]


def outcome_row(t) -> list:
    """One TestOutcome as a row of COMPARISON_COLUMNS (groups: tuples in the groups' order;
    group_levels: the swept levels each group fixes, "path=value, ..."; group_experiments: the
    experiment of each group's runs)."""
    gs = list(t.groups)
    return [t.label, t.test, t.method, t.metric, t.term, t.alternative, t.n, t.pairs,
            t.statistic_name, t.statistic, t.df, t.df2, t.p_value, t.p_value_unadjusted,
            t.effect_size_name, t.effect_size, tuple(g.label for g in gs),
            tuple(g.n for g in gs), tuple(g.median for g in gs), tuple(g.mean for g in gs),
            tuple(levels_label(g.factor_levels) for g in gs),
            tuple(g.experiment_id for g in gs)]


def comparisons_frame(m) -> pd.DataFrame:
    """GroupComparisons: one row per TestOutcome (COMPARISON_COLUMNS), in request order;
    attrs experiment_id and correction ("bonferroni (m = 3)" or "none")."""
    df = pd.DataFrame([outcome_row(t) for t in m.results], columns=COMPARISON_COLUMNS)
    df.attrs.update(experiment_id=m.experiment_id, correction=m.correction)
    return df


_CELL = ["policy", "group_size", "density"]
PROPORTION_COLUMNS = _CELL + ["runs", "classified_by", "t_s", "n", "foragers", "undecided",
                              "loafers", "forager_fraction", "undecided_fraction",
                              "loafer_fraction"]
MOST_ACTIVE_COLUMNS = _CELL + ["t_s", "n", "fraction", "min_s", "max_s"]
TL_BIN_COLUMNS = _CELL + ["from_s", "to_s", "count", "fraction"]


@dataclasses.dataclass(frozen=True)
class DivisionOfLabour:
    """GetDivisionOfLabour's answer as DataFrames, one row per (cell, ...):

    proportions (PROPORTION_COLUMNS): forager / undecided / loafer counts and fractions of the
    cell's robot-runs at each requested time (Figs. 4.15, 4.16), classified_by "P_L" (thresholds
    loafer_below, forager_above) or, for ALLIANCE and Li, "T_L" (forager_tl_s, loafer_tl_s). most_active
    (MOST_ACTIVE_COLUMNS): the fraction of robot-runs whose mean rest time is in the policy's
    range [min_s, max_s] ((min_s, max_s] for ALLIANCE) at each grid time (Fig. 5.11). tl
    (TL_BIN_COLUMNS): final mean rest time (T_l, 1/P_l) per bin (from_s, to_s], the first
    [0, to_s] (Fig. 5.8).
    forager_tables: policy -> ForagerTable message (Table 4.6, heterogeneous groups only; see
    forager_table()); in a sweep, one per policy and factor cell, keyed "POLICY at path=value".
    Sweeps: proportions, most_active and tl get one column per factor (named by its path, the
    level as a number; attrs["factors"])."""

    experiment_id: int
    loafer_below: float
    forager_above: float
    forager_tl_s: float
    loafer_tl_s: float
    proportions: pd.DataFrame
    most_active: pd.DataFrame
    tl: pd.DataFrame
    forager_tables: dict
    proto: Any = dataclasses.field(repr=False, compare=False)

    def forager_table(self, policy: str) -> pd.DataFrame:
        """Table 4.6 for one policy: index the groups (speed-factor combinations), columns the
        robots' speed factors, values "foragers/trials" or "-" (robot not in the group)."""
        key = policy if policy in self.forager_tables else policy.upper()
        t = self.forager_tables[key]
        rows = [["-" if f < 0 else f"{f}/{n}" for f, n in zip(r.foragers, r.trials)]
                for r in t.rows]
        return pd.DataFrame(rows, index=list(t.groups), columns=[f"{x:g}" for x in t.robots])

    def forager_tests(self) -> pd.DataFrame:
        """The chi-squared and ANOVA results of every forager table (COMPARISON_COLUMNS plus
        policy)."""
        rows = []
        for policy, t in self.forager_tables.items():
            outs = ([t.chi_squared] if t.HasField("chi_squared") else []) + list(t.anova)
            rows += [[policy, *outcome_row(o)] for o in outs]
        return pd.DataFrame(rows, columns=["policy", *COMPARISON_COLUMNS])


def division_of_labour_result(m) -> DivisionOfLabour:
    """A DivisionOfLabour message as DataFrames."""
    props, active, tl, props_n, active_n, tl_n = [], [], [], [], [], []
    for c in m.cells:
        key = [c.policy, c.group_size, c.density]
        props += [key + [c.runs, c.classified_by, p.t_s, p.n, p.foragers, p.undecided,
                         p.loafers,
                         p.forager_fraction, p.undecided_fraction, p.loafer_fraction]
                  for p in c.proportions]
        active += [key + [a.t_s, a.n, a.fraction, c.most_active_min_s, c.most_active_max_s]
                   for a in c.most_active]
        fr = list(c.tl_fractions)
        tl += [key + [i * c.tl_bin_s, (i + 1) * c.tl_bin_s, n,
                      fr[i] if i < len(fr) else math.nan]
               for i, n in enumerate(c.tl_counts)]
        props_n.append(len(c.proportions))
        active_n.append(len(c.most_active))
        tl_n.append(len(c.tl_counts))
    paths = factor_paths(m.cells)
    return DivisionOfLabour(
        experiment_id=m.experiment_id, loafer_below=m.loafer_below,
        forager_above=m.forager_above, forager_tl_s=m.forager_tl_s, loafer_tl_s=m.loafer_tl_s,
        proportions=_with_factors(pd.DataFrame(props, columns=PROPORTION_COLUMNS), m.cells, paths,
                                  props_n),
        most_active=_with_factors(pd.DataFrame(active, columns=MOST_ACTIVE_COLUMNS), m.cells,
                                  paths, active_n),
        tl=_with_factors(pd.DataFrame(tl, columns=TL_BIN_COLUMNS), m.cells, paths, tl_n),
        forager_tables={(t.policy if not t.factor_levels
                         else f"{t.policy} at {levels_label(t.factor_levels)}"): t
                        for t in m.forager_tables}, proto=m)


class _ProgressPrinter:
    """`wait`'s progress on stderr: one rewritten line on a terminal, otherwise a line every 10 %
    or 30 s."""

    def __init__(self, experiment_id: int, stream=None):
        self.id = experiment_id
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.last_print = 0.0
        self.last_fraction = -1.0
        self.line_open = False

    def update(self, e, eta_s: float) -> None:
        now = time.monotonic()
        fraction = 1.0 if e.state in _TERMINAL else e.progress
        done = e.runs_succeeded + e.runs_failed + e.runs_cancelled
        if self.tty:
            due = now - self.last_print >= 0.2 or e.state in _TERMINAL
        else:
            due = (fraction - self.last_fraction >= 0.1 or now - self.last_print >= 30
                   or e.state in _TERMINAL)
        if not due or (fraction == self.last_fraction and e.state not in _TERMINAL
                       and now - self.last_print < 30):
            return
        bar = "#" * int(fraction * 20)
        eta = f"  ETA {_hms(eta_s)}" if eta_s > 0 and e.state not in _TERMINAL else ""
        ahead = queue_position(e)
        if ahead is not None:
            eta = f"  {ahead} runs ahead in the queue" if ahead else "  next in the queue"
        line = (f"experiment {self.id} {service_pb2.JobState.Name(e.state):<9} "
                f"[{bar:<20}] {100 * fraction:5.1f}%  {done}/{e.runs_total} runs{eta}")
        if self.tty:
            self.stream.write("\r" + line + "\033[K")
            self.line_open = True
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self.last_print, self.last_fraction = now, fraction

    def finish(self) -> None:
        if self.line_open:
            self.stream.write("\n")
            self.stream.flush()
            self.line_open = False


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
