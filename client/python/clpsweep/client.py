"""The SweepService client: submit sweeps, follow them, read their results."""

import math
import os
from dataclasses import dataclass, field

try:
    import numpy as np
except ImportError as e:
    raise ImportError("clpsweep needs NumPy: apt-get install python3-numpy (with Debian's "
                      "/usr/bin/python3, or a virtual environment made with "
                      "--system-site-packages)") from e

from . import _proto
from .errors import ClpsweepError
from .spec import to_spec

grpc = _proto._need("grpc", "python3-grpcio")
pb2 = _proto.pb2()
pb2_grpc = _proto.pb2_grpc()

DEFAULT_SERVER = "127.0.0.1:7461"
TOKEN_ENV = "CLPSWEEP_CLIENT_TOKEN"
SERVER_ENV = "CLPSWEEP_SERVER"
FINAL_STATES = frozenset({"DONE", "CANCELLED", "FAILED"})


class SweepTimeout(ClpsweepError, TimeoutError):
    """wait() ran out of time before the sweep ended (code DEADLINE_EXCEEDED)."""


def _enum_name(enum, value, prefix):
    try:
        name = enum.Name(value)
    except ValueError:
        return str(value)
    return name[len(prefix):] if name.startswith(prefix) else name


def _state(value):
    return _enum_name(pb2.SweepState, value, "SWEEP_STATE_")


def status_dict(s):
    """A SweepStatus as the dict of ``clpsweep status --json``."""
    return {
        "sweep_id": s.sweep_id,
        "name": s.name,
        "state": _state(s.state),
        "points_total": s.points_total,
        "points_done": s.points_done,
        "points_failed": s.points_failed,
        "points_ok": max(0, s.points_done - s.points_failed - s.points_singular
                         - s.points_diverged - s.points_unreachable),
        "points_singular": s.points_singular,
        "points_diverged": s.points_diverged,
        "points_unreachable": s.points_unreachable,
        "points_cached": s.points_cached,
        "points_to_write": s.points_to_write,
        "jobs_total": s.jobs_total,
        "jobs_done": s.jobs_done,
        "jobs_cancelled": s.jobs_cancelled,
        "created_at": s.created_at,
        "updated_at": s.updated_at,
    }


def _f64(values):
    return np.asarray(values, dtype=np.float64)


def _joint_dict(j):
    out = {
        "drift": j.drift,
        "dc": j.dc,
        "dim_c": j.dim_c if j.HasField("dim_c") else None,
        "dim_c_r2": j.dim_c_r2 if j.HasField("dim_c_r2") else None,
        "dim_c_stderr": j.dim_c_stderr if j.HasField("dim_c_stderr") else None,
        "box_counts": {
            "j": np.asarray([b.j for b in j.box_counts], dtype=np.int64),
            "eps": _f64([b.eps for b in j.box_counts]),
            "count": np.asarray([b.count for b in j.box_counts], dtype=np.int64),
        },
        "spectrum": None,
        "phase_plane": None,
        "response": None,
        "fit": None,
    }
    if j.has_spectrum:
        out["spectrum"] = {"ratio": _f64(j.spectrum_ratio),
                           "magnitude": _f64(j.spectrum_magnitude),
                           "dc": j.spectrum_dc}
    if j.has_phase_plane:
        out["phase_plane"] = {"q": _f64(j.phase_q), "qd": _f64(j.phase_qd)}
    if j.has_response:
        out["response"] = {"w": _f64(j.response_w),
                           "g": _f64(j.response_re) + 1j * _f64(j.response_im),
                           "bins": np.asarray(j.response_bins, dtype=np.int64)}
        out["fit_error"] = j.fit_error
        if j.HasField("fit"):
            out["fit"] = {"k": j.fit.k, "a": j.fit.a, "b": j.fit.b, "alpha": j.fit.alpha,
                          "rms_db": j.fit.rms_db}
    return out


def _lyapunov_dict(l):
    """LYAPUNOV's spectrum: exponents per step, per second and per cycle,
    their block spreads per second, Kaplan-Yorke, and the convergence curve
    per second (one row of k per entry of ``convergence_steps``)."""
    per_step = _f64(l.exponents)
    k = len(per_step)
    steps = np.asarray(l.convergence_steps, dtype=np.int64)
    return {
        "per_step": per_step,
        "per_second": per_step / l.step_seconds,
        "per_cycle": per_step * l.steps_per_cycle,
        "block_std_per_second": _f64(l.block_std) / l.step_seconds,
        "kaplan_yorke": l.kaplan_yorke,
        "step_seconds": l.step_seconds,
        "steps_per_cycle": l.steps_per_cycle,
        "convergence_steps": steps,
        "convergence_per_second": _f64(l.convergence).reshape(len(steps), k) / l.step_seconds,
    }


# The axes a GridPlace (ExtendSweep's ``at``) may set.
_PLACE_KEYS = ("r", "rho", "w0", "dls_lambda", "gp_gain", "link_scale")


def point_dict(coordinates, result):
    """A point (its coordinates and result) as a plain dict with NumPy arrays."""
    c, r = coordinates, result
    out = {
        "index": c.index,
        "robot": c.robot,
        "resolver": _enum_name(pb2.Resolver, c.resolver, "RESOLVER_").lower(),
        "r": c.r,
        "rho": c.rho,
        "w0": c.w0,
        "robot_index": c.robot_index,
        "resolver_index": c.resolver_index,
        # The optional axes: link_scale 1 unless set; a DLS (GP) point's
        # lambda (gain), None for a point of another resolver.
        "link_scale": c.link_scale if c.HasField("link_scale") else 1.0,
        "dls_lambda": c.dls_lambda if c.HasField("dls_lambda") else None,
        "gp_gain": c.gp_gain if c.HasField("gp_gain") else None,
        "key": r.key,
        "status": _enum_name(pb2.PointStatus, r.status, "POINT_STATUS_"),
        "error": r.error,
    }
    if r.status in (pb2.POINT_STATUS_UNSPECIFIED, pb2.POINT_STATUS_PENDING):
        out["status"] = "PENDING"
        return out
    if r.status == pb2.POINT_STATUS_UNREACHABLE:
        return out  # a hole: never run, "error" says why
    out.update({
        "engine_version": r.engine_version,
        "stop_time": r.stop_time,
        "q0": _f64(r.q0),
        "tracking_error_max": r.tracking_error_max,
        "mu_min": r.mu_min,
        "mu_mean": r.mu_mean,
        "mu_max": r.mu_max,
        "drift_norm": r.drift_norm,
        "drift_cycles": r.drift_cycles,
        "lambda1": r.lambda1,
        "lambda2": r.lambda2,
        "dim_l": r.dim_l if r.HasField("dim_l") else None,
        "dim_l_reason": r.dim_l_reason,
        "dim_l_blocks": _f64(r.dim_l_blocks) if len(r.dim_l_blocks) else None,
        "dim_l_min": r.dim_l_min if r.HasField("dim_l_min") else None,
        "dim_l_max": r.dim_l_max if r.HasField("dim_l_max") else None,
        "dim_l_std": r.dim_l_std if r.HasField("dim_l_std") else None,
        "transient_cycles": r.transient_cycles,
        "settled": r.settled,
        "regime": _enum_name(pb2.Regime, r.regime, "REGIME_"),
        "settle_step": r.settle_step if r.HasField("settle_step") else None,
        "settle_steps": _f64(r.settle_steps),
        "joints": [_joint_dict(j) for j in r.joints],
        "lyapunov": _lyapunov_dict(r.lyapunov) if r.HasField("lyapunov") else None,
    })
    return out


@dataclass
class Series:
    """One curve (``y is None``) or sheet of a surface.

    ``values`` has shape ``(len(y), len(x))``, or ``(len(x),)`` for a curve,
    with NaN in the holes; ``done`` (same shape) is False there: a point not
    computed yet, or FAILED, SINGULAR or DIVERGED.
    """

    labels: dict
    x: np.ndarray
    y: "np.ndarray | None"
    values: np.ndarray
    done: np.ndarray
    # True where the cell has a point, done or not (scalar metrics; None for
    # the spectrum): a regime map's points are scattered over the plane.
    present: "np.ndarray | None" = None


@dataclass
class Surface:
    metric: str
    x_axis: str
    y_axis: str
    series: list = field(default_factory=list)

    def __iter__(self):
        return iter(self.series)

    def __len__(self):
        return len(self.series)

    def to_dataframe(self):
        """The surface as a pandas DataFrame, one row a cell: a column per
        label of the series (robot, rho, ...), the x axis, the y axis if
        any, the metric (NaN in the holes) and ``done``."""
        pd = _pandas()
        rows = []
        for s in self.series:
            ys = s.y if s.y is not None else [None]
            for iy, y in enumerate(ys):
                for ix, x in enumerate(s.x):
                    row = dict(s.labels)
                    row[self.x_axis] = x
                    if s.y is not None:
                        row[self.y_axis] = y
                    cell = (iy, ix) if s.y is not None else ix
                    row[self.metric] = s.values[cell]
                    row["done"] = bool(s.done[cell])
                    rows.append(row)
        return pd.DataFrame(rows)

    def find(self, **labels):
        """The one series whose labels include these (``find(robot="3")``)."""
        want = {k: str(v) for k, v in labels.items()}
        hits = [s for s in self.series if all(s.labels.get(k) == v for k, v in want.items())]
        if len(hits) != 1:
            raise KeyError(f"{len(hits)} series have labels {want}; the series: "
                           f"{[s.labels for s in self.series]}")
        return hits[0]


def _pandas():
    try:
        import pandas
    except ImportError as e:
        raise ImportError("clpsweep: a DataFrame needs pandas: apt-get install python3-pandas "
                          "(the NumPy arrays need nothing more)") from e
    return pandas


# The scalar fields of a point, the columns of export_dataframe.
_SCALARS = ("tracking_error_max", "mu_min", "mu_mean", "mu_max", "drift_norm", "lambda1",
            "lambda2", "dim_l", "dim_l_min", "dim_l_max", "dim_l_std", "transient_cycles",
            "settled", "regime", "settle_step")


def points_dataframe(points):
    """Points as point() and export() give them, as a pandas DataFrame: one
    row a point (index, robot, robot_index, resolver, r, rho, w0,
    link_scale, dls_lambda, gp_gain, status, error, the scalar metrics, and dim_c_J, dim_c_stderr_J, dc_J, drift_J for
    each joint J from 1), NaN or None where a point has no value."""
    pd = _pandas()
    rows = []
    for p in points:
        row = {k: p.get(k) for k in ("index", "robot", "robot_index", "resolver", "r", "rho",
                                     "w0", "link_scale", "dls_lambda", "gp_gain", "status",
                                     "error")}
        for k in _SCALARS:
            row[k] = p.get(k)
        for j, joint in enumerate(p.get("joints", []), start=1):
            for k in ("dim_c", "dim_c_stderr", "dc", "drift"):
                row[f"{k}_{j}"] = joint.get(k)
        rows.append(row)
    return pd.DataFrame(rows)


def _series(s):
    x = _f64(s.x)
    y = _f64(s.y) if len(s.y) else None
    shape = (len(y), len(x)) if y is not None else (len(x),)
    values = _f64(s.values)
    done = np.asarray(s.done, dtype=bool)
    n = math.prod(shape)
    if values.size != n or done.size != n:
        raise ClpsweepError(grpc.StatusCode.INTERNAL,
                            f"a series of {values.size} values and {done.size} flags does not "
                            f"fill its grid of {shape}")
    values = values.reshape(shape).copy()
    done = done.reshape(shape)
    values[~done] = np.nan
    present = np.asarray(s.present, dtype=bool).reshape(shape) if len(s.present) == n else None
    return Series(labels=dict(s.labels), x=x, y=y, values=values, done=done, present=present)


def _read_token(token, token_file):
    if token is not None:
        token, source = str(token).strip(), "the token argument"
    elif token_file is not None:
        with open(token_file, encoding="utf-8") as f:  # FileNotFoundError / PermissionError
            token, source = f.read().strip(), os.fspath(token_file)
    elif os.environ.get(TOKEN_ENV, "").strip():
        token, source = os.environ[TOKEN_ENV].strip(), f"${TOKEN_ENV}"
    else:
        raise ValueError(f"no client token: pass token= or token_file=, or set {TOKEN_ENV}")
    if len(token) < 16:
        raise ValueError(f"the token from {source} is shorter than 16 characters")
    if any(ord(ch) <= 32 or ord(ch) == 127 for ch in token):
        raise ValueError(f"the token from {source} holds whitespace or control characters")
    return token


def _where_value(v, axis=""):
    if isinstance(v, float):
        return repr(v)
    text = str(v)
    # Robots are named as in the C++ client: "3R" is the arms of 3 joints,
    # "#1" the second robot of the sweep (docs/SWEEP-FORMAT.md).
    if axis == "robot" and not text.startswith("#"):
        text = text.rstrip("rR") or text
    return text


class Client:
    """A connection to a clpsweep coordinator's SweepService.

    server: ``host:port``; default ``$CLPSWEEP_SERVER``, else 127.0.0.1:7461.
    token: the client bearer token, else read from ``token_file``, else
    ``$CLPSWEEP_CLIENT_TOKEN`` (ValueError when there is none or it is
    malformed; at least 16 characters, no whitespace).
    tls_ca: a PEM CA certificate file: connect with TLS and verify the server
    (``tls_server_name`` overrides the name checked).
    timeout: seconds for each unary call.

    Every failed call raises ClpsweepError with the gRPC status code.
    """

    def __init__(self, server=None, token=None, token_file=None, tls_ca=None,
                 tls_server_name=None, timeout=60.0):
        self.server = server or os.environ.get(SERVER_ENV) or DEFAULT_SERVER
        self._token = _read_token(token, token_file)
        self.timeout = timeout
        options = [("grpc.max_receive_message_length", 256 << 20),
                   ("grpc.max_send_message_length", 64 << 20)]
        if tls_ca is not None:
            with open(tls_ca, "rb") as f:
                credentials = grpc.ssl_channel_credentials(root_certificates=f.read())
            if tls_server_name:
                options.append(("grpc.ssl_target_name_override", tls_server_name))
            self._channel = grpc.secure_channel(self.server, credentials, options=options)
        else:
            self._channel = grpc.insecure_channel(self.server, options=options)
        self._stub = pb2_grpc.SweepServiceStub(self._channel)
        self._metadata = (("authorization", f"Bearer {self._token}"),)

    # ---- plumbing

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"Client({self.server!r})"

    def _error(self, e):
        code, details = e.code(), e.details() or ""
        if code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED):
            details = f"coordinator {self.server} unreachable: {details}"
        return ClpsweepError(code, details, self.server)

    def _call(self, method, request):
        try:
            return method(request, metadata=self._metadata, timeout=self.timeout)
        except grpc.RpcError as e:
            raise self._error(e) from None

    # ---- the service

    def submit(self, spec):
        """Submits a sweep, a dict in the JSON sweep format (docs/SWEEP-FORMAT.md),
        the path of such a file, or a clpsweep.v1.SweepSpec; returns its id.

        ValueError for a malformed sweep (before anything is sent);
        ClpsweepError INVALID_ARGUMENT for one the coordinator refuses."""
        request = pb2.SubmitSweepRequest(spec=to_spec(spec))
        return self._call(self._stub.SubmitSweep, request).sweep_id

    def status(self, sweep_id):
        """The sweep's status: a dict with state ("PENDING", "RUNNING", "DONE",
        "CANCELLED", "FAILED"), points_total, points_done, points_ok, points_singular,
        points_diverged, points_unreachable, points_failed, points_cached, jobs_total, jobs_done,
        jobs_cancelled, name, created_at, updated_at."""
        response = self._call(self._stub.GetSweep, pb2.GetSweepRequest(sweep_id=sweep_id))
        return status_dict(response.status)

    def spec(self, sweep_id):
        """The clpsweep.v1.SweepSpec the sweep was submitted with."""
        return self._call(self._stub.GetSweep, pb2.GetSweepRequest(sweep_id=sweep_id)).spec

    def sweeps(self, limit=100):
        """The status dicts of the newest sweeps, newest first."""
        response = self._call(self._stub.ListSweeps, pb2.ListSweepsRequest(limit=limit))
        return [status_dict(s) for s in response.sweeps]

    def cancel(self, sweep_id):
        """Cancels the sweep (results already stored stay); its status dict."""
        response = self._call(self._stub.CancelSweep, pb2.CancelSweepRequest(sweep_id=sweep_id))
        return status_dict(response.status)

    def wait(self, sweep_id, timeout=None, progress=None):
        """Follows the sweep (WatchSweep) until it is DONE, CANCELLED or FAILED and
        returns its final status dict. ``progress(status_dict)`` is called for
        every update. After ``timeout`` seconds, raises SweepTimeout (a
        ClpsweepError with code DEADLINE_EXCEEDED and a TimeoutError)."""
        request = pb2.WatchSweepRequest(sweep_id=sweep_id)
        stream = self._stub.WatchSweep(request, metadata=self._metadata, timeout=timeout)
        last = None
        try:
            for response in stream:
                last = status_dict(response.status)
                if progress is not None:
                    progress(last)
                if last["state"] in FINAL_STATES:
                    return last
        except grpc.RpcError as e:
            if e.code() == grpc.StatusCode.DEADLINE_EXCEEDED and timeout is not None:
                state = f" (last seen {last['state']} {last['points_done']}/" \
                        f"{last['points_total']} points)" if last else ""
                raise SweepTimeout(e.code(), f"sweep {sweep_id} did not end within "
                                             f"{timeout} s{state}", self.server) from None
            raise self._error(e) from None
        finally:
            stream.cancel()
        final = self.status(sweep_id)
        if final["state"] in FINAL_STATES:
            return final
        raise ClpsweepError(grpc.StatusCode.UNAVAILABLE,
                            f"the watch of sweep {sweep_id} ended before the sweep", self.server)

    def extend(self, sweep_id, r=None, at=None, robots=None):
        """Adds points to a sweep (ExtendSweep): at new ``r`` values (each with
        the sweep's rho and w0), or at places ``at``, a list of dicts with any
        of "r", "rho", "w0", "dls_lambda", "gp_gain", "link_scale" (the axes
        left out take the sweep's values; a place with dls_lambda or gp_gain
        has points for the DLS or GP resolver only), as a regime map adds
        them (``clpsweep map``). ``robots``: indexes into the
        sweep's robots (default all). Points the sweep has are skipped.
        Returns (status dict, points added).

        ValueError for r and at together or a place with another key (before
        anything is sent); ClpsweepError INVALID_ARGUMENT for what the
        coordinator refuses (an unreachable point, a place given twice)."""
        if (r is None) == (at is None):
            raise ValueError("give r or at, one of them")
        places = []
        for place in at or []:
            unknown = set(place) - set(_PLACE_KEYS)
            if unknown:
                raise ValueError(f"a place has the keys {', '.join(_PLACE_KEYS)}; "
                                 f"got {sorted(unknown)}")
            places.append(pb2.GridPlace(**{k: float(v) for k, v in place.items()}))
        request = pb2.ExtendSweepRequest(sweep_id=sweep_id, r=[float(v) for v in r or []],
                                         robot_indexes=list(robots or []), at=places)
        response = self._call(self._stub.ExtendSweep, request)
        return status_dict(response.status), response.points_added

    def surface(self, sweep_id, metric, x, y=None, joint=1, where=None):
        """A metric over one axis (``x``) or two (``x``, ``y``) as a Surface.

        metric: dim_c, dim_c_r2, dim_l, lambda1, lambda2, drift, drift_norm,
        dc, tracking_error_max, mu_min, mu_mean, mu_max or spectrum; x, y:
        robot, resolver, r, rho, w0, link_scale, dls_lambda, gp_gain (or
        w_over_w0 for spectrum); joint: from 1
        at the base; where: filters, e.g. {"robot": 3, "rho": 0.1}, a robot
        by its joints (3 or "3R") or by its place in the sweep from 0 ("#1"). The points are split
        into one Series per combination of the other axes on which they
        differ (its ``labels``)."""
        request = pb2.GetSurfaceRequest(
            sweep_id=sweep_id, metric=metric, joint=joint, x_axis=x, y_axis=y or "",
            where={str(k): _where_value(v, str(k)) for k, v in (where or {}).items()})
        s = self._call(self._stub.GetSurface, request).surface
        return Surface(metric=s.metric, x_axis=s.x_axis, y_axis=s.y_axis,
                       series=[_series(series) for series in s.series])

    def fit_table(self, sweep_id):
        """The fits (21) and (22) as a list of dicts."""
        rows = self._call(self._stub.GetFitTable, pb2.GetFitTableRequest(sweep_id=sweep_id)).rows
        return [{"robot": r.robot, "joint": r.joint, "rho": r.rho, "r": r.r, "kind": r.kind,
                 "params": dict(r.params), "error": r.error} for r in rows]

    def point(self, sweep_id, index):
        """One point by its index in the sweep: a dict of its coordinates and
        result (``status`` "PENDING" while not computed), arrays as NumPy."""
        response = self._call(self._stub.GetPoint,
                              pb2.GetPointRequest(sweep_id=sweep_id, index=index))
        return point_dict(response.coordinates, response.result)

    def export_dataframe(self, sweep_id):
        """Every point of the sweep as a pandas DataFrame (points_dataframe)."""
        return points_dataframe(self.export(sweep_id))

    def export(self, sweep_id):
        """Every point of the sweep, in index order, as point() gives them."""
        stream = self._stub.ExportSweep(pb2.ExportSweepRequest(sweep_id=sweep_id),
                                        metadata=self._metadata)
        try:
            return [point_dict(m.coordinates, m.result) for m in stream]
        except grpc.RpcError as e:
            raise self._error(e) from None
