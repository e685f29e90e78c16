"""The JSON sweep format of docs/SWEEP-FORMAT.md, read into clpsweep.v1.SweepSpec.

``spec_from_dict(d)`` converts a dict (as ``json.load`` gives it) and
``load_spec(path)`` reads a file (with the format's ``//`` and ``/* */``
comments and an optional byte-order mark). Like the C++ client
(client/sweep_file.cc), structure and types are checked here, every key
included: an unknown key, a wrong type or a malformed axis is an error, and
every problem is reported at once, each starting with its JSON path, joined by
``"; "`` in one ``ValueError``. Whether the values make a sweep that can run
(rho > 0, a reachable circle, step > 0...) is the coordinator's to check on
submission.
"""

import json
import math
import os

from . import _proto

TOP_KEYS = ("name", "robots", "resolver", "resolvers", "r", "rho", "w0", "dls_lambda",
            "gp_gain", "link_scale", "dt", "cycles",
            "transient", "transient_cycles", "settle_tol", "settle_cycles",
            "max_transient_cycles", "stall_cycles", "analyses", "options", "q0",
            "points_per_job", "unreachable")
OPTION_KEYS = ("j_min", "j_max", "f_max", "decimation", "phase_plane_points", "channel",
               "amplitude", "sigma", "seed", "bands", "w_max", "w_min", "estimator",
               "dc_scale", "dim_l_blocks", "response_cycles", "lyapunov_every",
               "lyapunov_blocks", "lyapunov_points")
ROBOT_KEYS = ("joints", "links", "masses")
RESOLVER_KEYS = ("kind", "dls_lambda", "gp_gain")
AXIS_KEYS = ("values", "start", "stop", "step", "count")
_TOP_ALIASES = {"nc": "cycles", "nt": "transient_cycles", "omega0": "w0"}

RESOLVERS = ("CLP", "OLP", "DLS", "GP")
ANALYSES = ("DIMENSIONS", "SPECTRUM", "PHASE_PLANE", "DOUBLET", "NOISE", "LYAPUNOV")
CHANNELS = ("x", "y")
TRANSIENTS = ("settle", "fixed")
UNREACHABLE = ("refuse", "skip")
ESTIMATORS = ("H1", "POWER_RATIO")
DC_SCALES = ("MEAN", "INTEGRAL")

_INT32 = (-(2**31), 2**31 - 1)
_INT64 = (-(2**63), 2**63 - 1)
_UINT64 = (0, 2**64 - 1)
_MAX_EXACT = 2.0**53
_MAX_LISTED = 20


class _Problems:
    def __init__(self):
        self.list = []

    def add(self, path, reason):
        self.list.append(f"{path or 'top level'}: {reason}")

    def raise_if_any(self, prefix=""):
        if not self.list:
            return
        listed = self.list[:_MAX_LISTED]
        text = "; ".join(listed)
        if len(self.list) > _MAX_LISTED:
            text += f"; and {len(self.list) - _MAX_LISTED} more problems"
        raise ValueError(prefix + text)


def _field(path, key):
    name = key if key.isidentifier() else json.dumps(key)
    return f"{path}.{name}" if path else name


def _describe(v):
    if v is None:
        return "null"
    if isinstance(v, bool):
        return f"boolean {'true' if v else 'false'}"
    if isinstance(v, (int, float)):
        return f"number {v!r}"
    if isinstance(v, str):
        s = v if len(v) <= 24 else v[:24] + "..."
        return f"string {json.dumps(s)}"
    if isinstance(v, (list, tuple)):
        return "array"
    if isinstance(v, dict):
        return "object"
    return type(v).__name__


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _edit_distance(a, b):
    """Optimal string alignment distance, ignoring case ("cylces" is 1 from "cycles")."""
    a, b = a.lower(), b.lower()
    d = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i in range(len(a) + 1):
        d[i][0] = i
    for j in range(len(b) + 1):
        d[0][j] = j
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[len(a)][len(b)]


def _closest(word, candidates):
    """What a typo most likely meant, as the C++ client finds it: the closest
    candidate within one edit (two for words of 4 letters or more), else the only
    candidate containing the word; "" when none."""
    if not word:
        return ""
    limit = 2 if len(word) >= 4 else 1
    best, best_name = limit + 1, ""
    for c in candidates:
        d = _edit_distance(word, c)
        if d < best:
            best, best_name = d, c
    if best_name or len(word) < 4:
        return best_name
    hits = [c for c in candidates if word.lower() in c.lower()]
    return hits[0] if len(hits) == 1 else ""


class _Parser:
    def __init__(self, pb2, problems):
        self.pb2 = pb2
        self.p = problems

    # ---- scalars

    def expected(self, path, what, v):
        self.p.add(path, f"expected {what}, got {_describe(v)}")

    def string(self, v, path):
        if isinstance(v, str):
            return v
        self.expected(path, "a string", v)
        return None

    def double(self, v, path):
        if not _is_number(v):
            self.expected(path, "a number", v)
            return None
        try:
            x = float(v)
        except OverflowError:
            x = math.inf
        if not math.isfinite(x):
            self.p.add(path, f"expected a finite number, got {v!r}")
            return None
        return x

    def integer(self, v, path, lo_hi, what="an integer"):
        lo, hi = lo_hi
        if not _is_number(v):
            self.expected(path, what, v)
            return None
        if isinstance(v, float):
            if not math.isfinite(v) or v != math.floor(v):
                self.expected(path, what, v)
                return None
            if lo <= v <= hi and abs(v) > _MAX_EXACT:
                self.p.add(path, f"number {v!r} is too large to be exact as a float "
                                 "(write the integer in digits)")
                return None
            n = int(v)
        else:
            n = int(v)
        if n < lo and lo == 0:
            self.expected(path, what, v)
            return None
        if not lo <= n <= hi:
            self.p.add(path, f"number {v!r} is out of range ({lo} to {hi})")
            return None
        return n

    def doubles(self, v, path, allow_empty, out):
        if not isinstance(v, (list, tuple)):
            self.expected(path, "an array of numbers", v)
            return
        if not v and not allow_empty:
            self.p.add(path, "expected at least one number")
        for i, x in enumerate(v):
            d = self.double(x, f"{path}[{i}]")
            if d is not None:
                out.append(d)

    def enum(self, v, path, what, prefix, names):
        choices = ", ".join(names)
        if not isinstance(v, str):
            self.expected(path, f"a {what} name ({choices})", v)
            return None
        name = v
        if name.upper().startswith(prefix):
            name = name[len(prefix):]
        for n in names:
            if name.lower() == n.lower():
                return n
        reason = f"unknown {what} {json.dumps(v)} ("
        near = _closest(name, names)
        if near:
            reason += f'did you mean "{near}"? '
        self.p.add(path, reason + f"one of {choices})")
        return None

    def unknown_key(self, path, key, known, hint=""):
        if hint:
            reason = f"unknown key ({hint})"
        else:
            near = _closest(key, known) if isinstance(key, str) else ""
            if near:
                reason = f'unknown key (did you mean "{near}"?)'
            else:
                reason = "unknown key (known keys: " + ", ".join(f'"{k}"' for k in known) + ")"
        self.p.add(path, reason)

    def expect_object(self, v, path, what):
        if isinstance(v, dict):
            return True
        self.expected(path, what, v)
        return False

    # ---- the sweep

    def sweep(self, top):
        pb2 = self.pb2
        spec = pb2.SweepSpec()
        if not isinstance(top, dict):
            self.expected("", "an object of sweep keys", top)
            return spec
        for key, v in top.items():
            path = _field("", str(key))
            if key == "name":
                s = self.string(v, path)
                if s is not None:
                    spec.name = s
            elif key == "robots":
                self.robots(v, path, spec)
            elif key == "resolver":
                if isinstance(v, (list, tuple)):
                    self.p.add(path, "expected one resolver (a name or an object), got array "
                                     '(use "resolvers" for a list)')
                else:
                    self.resolver(v, path, spec.resolvers.add())
            elif key == "resolvers":
                if not isinstance(v, (list, tuple)):
                    self.p.add(path, f"expected an array of resolvers, got {_describe(v)} "
                                     '(use "resolver" for one)')
                elif not v:
                    self.p.add(path, "expected at least one resolver (leave the key out for CLP)")
                else:
                    for i, x in enumerate(v):
                        self.resolver(x, f"{path}[{i}]", spec.resolvers.add())
            elif key in ("r", "rho", "w0", "dls_lambda", "gp_gain", "link_scale"):
                self.axis(v, path, getattr(spec, key))
            elif key == "dt":
                x = self.double(v, path)
                if x is not None:
                    spec.dt = x
            elif key in ("cycles", "transient_cycles", "points_per_job", "settle_cycles",
                         "max_transient_cycles", "stall_cycles"):
                n = self.integer(v, path, _INT32)
                if n is not None:
                    setattr(spec, key, n)
            elif key == "settle_tol":
                x = self.double(v, path)
                if x is not None:
                    spec.settle_tol = x
            elif key == "transient":
                if _is_number(v):
                    self.p.add(path, "expected a transient mode name (settle, fixed), got "
                                     f"{_describe(v)} (a count of cycles goes in "
                                     '"transient_cycles")')
                    continue
                m = self.enum(v, path, "transient mode", "TRANSIENT_MODE_", TRANSIENTS)
                if m:
                    spec.transient = self.pb2.TransientMode.Value("TRANSIENT_MODE_" + m.upper())
            elif key == "unreachable":
                m = self.enum(v, path, "policy", "UNREACHABLE_POINTS_",
                              UNREACHABLE)
                if m:
                    spec.unreachable = self.pb2.UnreachablePoints.Value(
                        "UNREACHABLE_POINTS_" + m.upper())
            elif key == "analyses":
                self.analyses(v, path, spec)
            elif key == "options":
                self.options(v, path, spec)
            elif key == "q0":
                values = []
                self.doubles(v, path, True, values)
                spec.q0.extend(values)
            else:
                self.unknown_top_key(key, path)
        if "resolver" in top and "resolvers" in top:
            self.p.add("resolver", 'give either "resolver" or "resolvers", not both')
        if "robots" not in top:
            self.p.add("robots", "missing: the arms to simulate, e.g. [3, 4] (required)")
        if "r" not in top:
            self.p.add("r", "missing: the distance of the circle's centre, m (required)")
        if "rho" not in top:
            self.p.add("rho", "missing: the radius of the circle, m (required)")
        return spec

    def unknown_top_key(self, key, path):
        if not isinstance(key, str):
            self.p.add(path, f"keys must be strings, got {_describe(key)}")
            return
        alias = _TOP_ALIASES.get(key.lower())
        if alias:
            return self.unknown_key(path, key, TOP_KEYS, f'did you mean "{alias}"?')
        if key in OPTION_KEYS:
            return self.unknown_key(path, key, TOP_KEYS, 'it belongs in "options"')
        self.unknown_key(path, key, TOP_KEYS)

    def robots(self, v, path, spec):
        if not isinstance(v, (list, tuple)):
            self.expected(path, "an array of robots (e.g. [3, 4])", v)
            return
        if not v:
            self.p.add(path, "expected at least one robot")
        for i, x in enumerate(v):
            self.robot(x, f"{path}[{i}]", spec.robots.add())

    def robot(self, v, path, robot):
        if _is_number(v):
            k = self.integer(v, path, _INT32)
            if k is not None:
                robot.joints = k
            return
        if not self.expect_object(
                v, path, 'a robot: a number of joints, {"joints": k} or {"links": [...]}'):
            return
        unknown = False
        for key, x in v.items():
            field = _field(path, str(key))
            if key == "joints":
                k = self.integer(x, field, _INT32)
                if k is not None:
                    robot.joints = k
            elif key == "links":
                values = []
                self.doubles(x, field, False, values)
                robot.links.extend(values)
            elif key == "masses":
                values = []
                self.doubles(x, field, True, values)
                robot.masses.extend(values)
            else:
                self.unknown_key(field, key, ROBOT_KEYS)
                unknown = True
        if not unknown and "joints" not in v and "links" not in v:
            self.p.add(path, 'a robot needs "joints" or "links"')

    def resolver(self, v, path, resolver):
        pb2 = self.pb2
        if isinstance(v, str):
            kind = self.enum(v, path, "resolver", "RESOLVER_", RESOLVERS)
            if kind:
                resolver.kind = pb2.Resolver.Value("RESOLVER_" + kind)
            return
        if not self.expect_object(
                v, path, 'a resolver: a name (CLP, OLP, DLS, GP) or {"kind": ...}'):
            return
        kind = None
        unknown = False
        for key, x in v.items():
            field = _field(path, str(key))
            if key == "kind":
                kind = self.enum(x, field, "resolver", "RESOLVER_", RESOLVERS)
                if kind:
                    resolver.kind = pb2.Resolver.Value("RESOLVER_" + kind)
            elif key in ("dls_lambda", "gp_gain"):
                d = self.double(x, field)
                if d is not None:
                    setattr(resolver, key, d)
            else:
                self.unknown_key(field, key, RESOLVER_KEYS)
                unknown = True
        if not unknown and "kind" not in v:
            self.p.add(path, 'a resolver object needs "kind" (CLP, OLP, DLS or GP)')
        if kind and kind != "DLS" and "dls_lambda" in v:
            self.p.add(_field(path, "dls_lambda"), "only a DLS resolver takes dls_lambda")
        if kind and kind != "GP" and "gp_gain" in v:
            self.p.add(_field(path, "gp_gain"), "only a GP resolver takes gp_gain")

    def axis(self, v, path, axis):
        if _is_number(v):
            x = self.double(v, path)
            if x is not None:
                axis.values.append(x)
            return
        if isinstance(v, (list, tuple)):
            if not v:
                self.p.add(path, "expected at least one value")
            values = []
            self.doubles(v, path, True, values)
            axis.values.extend(values)
            return
        if not self.expect_object(
                v, path, 'an axis: a number, an array of numbers, {"values": [...]} or '
                         '{"start", "stop", "step" or "count"}'):
            return
        unknown = False
        for key, x in v.items():
            field = _field(path, str(key))
            if key == "values":
                values = []
                self.doubles(x, field, False, values)
                axis.values.extend(values)
            elif key in ("start", "stop", "step"):
                d = self.double(x, field)
                if d is not None:
                    setattr(axis, key, d)
            elif key == "count":
                n = self.integer(x, field, _INT64)
                if n is not None:
                    axis.count = n
            else:
                self.unknown_key(field, key, AXIS_KEYS)
                unknown = True
        has = {k: k in v for k in AXIS_KEYS}
        if has["values"]:
            if has["start"] or has["stop"] or has["step"] or has["count"]:
                self.p.add(path, 'give either "values" or "start"/"stop" with "step" or '
                                 '"count", not both')
            return
        if unknown:
            return
        if not (has["start"] or has["stop"] or has["step"] or has["count"]):
            self.p.add(path, 'expected "values", or "start" and "stop" with "step" or "count"')
            return
        if not (has["start"] and has["stop"]):
            self.p.add(path, 'a range needs both "start" and "stop"')
        if has["step"] and has["count"]:
            self.p.add(path, 'give either "step" or "count", not both')
        elif not has["step"] and not has["count"]:
            self.p.add(path, 'a range needs "step" or "count"')

    def analyses(self, v, path, spec):
        pb2 = self.pb2
        if not isinstance(v, (list, tuple)):
            self.expected(path, 'an array of analyses (e.g. ["DIMENSIONS"])', v)
            return
        if not v:
            self.p.add(path, "expected at least one analysis (leave the key out for "
                             "DIMENSIONS, SPECTRUM)")
        seen = set()
        for i, x in enumerate(v):
            field = f"{path}[{i}]"
            a = self.enum(x, field, "analysis", "ANALYSIS_", ANALYSES)
            if not a:
                continue
            if a in seen:
                self.p.add(field, f"{a} is listed twice")
                continue
            seen.add(a)
            spec.analyses.append(pb2.Analysis.Value("ANALYSIS_" + a))

    def options(self, v, path, spec):
        pb2 = self.pb2
        if not self.expect_object(v, path, "an object of analysis options"):
            return
        options = pb2.AnalysisOptions()
        for key, x in v.items():
            field = _field(path, str(key))
            if key in ("j_min", "j_max", "decimation", "bands", "dim_l_blocks",
                       "response_cycles", "lyapunov_every", "lyapunov_blocks",
                       "lyapunov_points"):
                n = self.integer(x, field, _INT32)
                if n is not None:
                    setattr(options, key, n)
            elif key == "phase_plane_points":
                n = self.integer(x, field, _INT64)
                if n is not None:
                    options.phase_plane_points = n
            elif key == "seed":
                n = self.integer(x, field, _UINT64, "a non-negative integer")
                if n is not None:
                    options.seed = n
            elif key in ("f_max", "amplitude", "sigma", "w_max", "w_min"):
                d = self.double(x, field)
                if d is not None:
                    setattr(options, key, d)
            elif key == "channel":
                c = self.enum(x, field, "channel", "CHANNEL_", CHANNELS)
                if c:
                    options.channel = pb2.Channel.Value("CHANNEL_" + c.upper())
            elif key == "estimator":
                e = self.enum(x, field, "estimator", "RESPONSE_ESTIMATOR_", ESTIMATORS)
                if e:
                    options.estimator = pb2.ResponseEstimator.Value("RESPONSE_ESTIMATOR_" + e)
            elif key == "dc_scale":
                e = self.enum(x, field, "DC scale", "DC_SCALE_", DC_SCALES)
                if e:
                    options.dc_scale = pb2.DcScale.Value("DC_SCALE_" + e)
            elif key in TOP_KEYS:
                self.unknown_key(field, key, OPTION_KEYS,
                                 'it belongs at the top level, not in "options"')
            else:
                self.unknown_key(field, key, OPTION_KEYS)
        if options.ByteSize() > 0:
            spec.options.CopyFrom(options)


def spec_from_dict(d):
    """The clpsweep.v1.SweepSpec for a sweep dict in the JSON format.

    Raises ValueError listing every problem (``"path: reason; ..."``).
    """
    problems = _Problems()
    spec = _Parser(_proto.pb2(), problems).sweep(d)
    problems.raise_if_any()
    return spec


def _strip_comments(text):
    """Blanks out // and /* */ comments outside strings (keeping line numbers)."""
    out = []
    i, n = 0, len(text)
    in_string = False
    while i < n:
        c = text[i]
        if in_string:
            out.append(c)
            if c == "\\" and i + 1 < n:
                out.append(text[i + 1])
                i += 2
                continue
            if c == '"':
                in_string = False
            i += 1
        elif c == '"':
            in_string = True
            out.append(c)
            i += 1
        elif text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            if j < 0:
                raise ValueError("invalid JSON: a /* comment is never closed")
            out.append("".join(ch if ch == "\n" else " " for ch in text[i:j + 2]))
            i = j + 2
        else:
            out.append(c)
            i += 1
    return "".join(out)


def parse_text(text):
    """The dict of a sweep file's text (JSON with comments), refusing duplicate
    keys and NaN/Infinity."""
    if text.startswith("\ufeff"):
        text = text[1:]
    stripped = _strip_comments(text)
    if not stripped.strip():
        raise ValueError("the sweep is empty: expected a JSON object such as "
                         '{"robots": [3], "r": 1.0, "rho": 0.1}')
    duplicates = []

    def pairs(items):
        d = {}
        for k, v in items:
            if k in d:
                duplicates.append(k)
            d[k] = v
        return d

    def constant(name):
        raise ValueError(f"invalid JSON: {name} (NaN and Infinity are not numbers in JSON, "
                         "which has none: write a finite number)")

    try:
        d = json.loads(stripped, object_pairs_hook=pairs, parse_constant=constant)
    except json.JSONDecodeError as e:
        message = f"invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}"
        before = stripped[:e.pos].rstrip()
        if before.endswith(",") and stripped[e.pos:e.pos + 1] in ("}", "]"):
            message += " (JSON allows no comma before a closing '}' or ']')"
        raise ValueError(message) from None
    if duplicates:
        raise ValueError("; ".join(f"{_field('', k)}: duplicate key: each key may be given once"
                                   for k in duplicates))
    return d


def load_spec(path):
    """The clpsweep.v1.SweepSpec of a sweep file; ValueError names the file."""
    path = os.fspath(path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        return spec_from_dict(parse_text(text))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def to_spec(spec):
    """A SweepSpec from a dict, a path (str or os.PathLike) or a SweepSpec."""
    pb2 = _proto.pb2()
    if isinstance(spec, pb2.SweepSpec):
        return spec
    if isinstance(spec, dict):
        return spec_from_dict(spec)
    if isinstance(spec, (str, os.PathLike)):
        return load_spec(spec)
    raise TypeError("a sweep is a dict in the JSON sweep format, the path of such a file, or a "
                    f"clpsweep.v1.SweepSpec; got {type(spec).__name__}")


def _decimal_places(v):
    """The digits after the point of v's shortest round-trip form (repr):
    2 for 0.05, 7 for 1e-07; None where v is no decimal a person writes (nan,
    inf, more than 17 places, more than 15 significant digits)."""
    if not math.isfinite(v):
        return None
    text = repr(float(v))
    mantissa, _, exponent = text.partition("e")
    significant = mantissa.lstrip("-0.")
    if len(significant.replace(".", "")) > 15:
        return None
    _, _, fraction = mantissa.partition(".")
    places = len(fraction) - (int(exponent) if exponent else 0)
    if mantissa.endswith(".0") and not exponent:
        places = 0  # repr writes 3.0 for 3
    places = max(places, 0)
    return places if places <= 17 else None


def _range_value(start, step, i):
    """The i-th value of a range as the coordinator makes it: the decimal
    start + i step rounded to the places of start and step, as the nearest
    double (so 0.1 by 0.05 gives exactly 0.3 at i = 4); the sum in doubles
    where the scaled integers do not fit 2^53."""
    a_places, b_places = _decimal_places(start), _decimal_places(step)
    if a_places is not None and b_places is not None:
        scale = 10.0**max(a_places, b_places)
        a, b = round(start * scale), round(step * scale)
        if abs(a) < _MAX_EXACT and b < _MAX_EXACT and i * b < _MAX_EXACT and \
                abs(a + i * b) < _MAX_EXACT:
            return (a + i * b) / scale
    return start + float(i) * step


def axis_values(axis):
    """The values an axis (a clpsweep.v1.Axis) denotes, in order, as the
    coordinator expands it (engine/sweep.cc, ExpandAxis): the list as given,
    or the range's decimal grid. The range must be valid (the coordinator's
    checks: start <= stop, step > 0, count >= 1); ValueError otherwise."""
    if axis.values:
        values = list(axis.values)
    elif axis.HasField("step"):
        if not (math.isfinite(axis.step) and axis.step > 0) or axis.stop < axis.start:
            raise ValueError("a range needs step > 0 and stop >= start")
        n = math.floor((axis.stop - axis.start) / axis.step + 1e-9) + 1
        values = [_range_value(axis.start, axis.step, i) for i in range(n)]
    elif axis.HasField("count"):
        n = axis.count
        if n < 1 or axis.stop < axis.start or (n == 1 and axis.start != axis.stop):
            raise ValueError("a range needs count >= 1, stop >= start (equal for count 1)")
        values = [axis.stop if i == n - 1 else
                  axis.start + (axis.stop - axis.start) * float(i) / float(n - 1)
                  for i in range(n)] if n > 1 else [axis.start]
    else:
        raise ValueError("the axis has no values")
    return [0.0 if v == 0 else v for v in values]
