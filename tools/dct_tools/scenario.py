"""Scenario files: a driver's timeline for DRV_Inputs plus expectations on the recorded bus.

Why YAML composed by hand: a scenario is written by people, so a mistake must
point at the file, the line and the field (``x.yaml:12: events[3].throttle:
expected a number 0..100, got 'abc'``).  We therefore validate PyYAML's node
tree (which keeps every node's line) rather than the plain objects
``yaml.safe_load`` returns.  Ranges and choice names come from the DBC
(``DRV_Inputs``' signals), so the schema follows the CAN matrix.

The schema is documented in ``tools/scenarios/README.md``.  In short::

    name: paper_upshift
    description: ...
    duration: 12          # s of replay
    start: {selector: P, throttle: 0, brake: 0, grade: 0}      # optional
    events:               # in time order; t = 0: the replay's start (tools/scenarios/README.md)
      - {at: 0.5, selector: D}
      - {at: 1.0, throttle: 25}                 # a step
      - {at: 4.0, throttle: {to: 100, over: 1}} # a linear ramp from the value then
      - {at: 6.0, shift: Up}                    # DRV_ShiftRequest Up for `hold` (0.1 s; at least 2 cycles), then None
      - {at: 0.0, grade: 8}                     # road grade in %, DRV_RoadGrade
    expect:
      no_tcu_fault: true
      gear_reached: {gear: 2, before: 8.0}
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

__all__ = ["ScenarioError", "Scenario", "Expectation", "Outcome", "load", "loads", "evaluate"]

MESSAGE = "DRV_Inputs"
#: Scenario field -> DRV_Inputs signal.  Numeric fields may step or ramp.
NUMERIC = {"throttle": "DRV_ThrottlePedal", "brake": "DRV_BrakePedal", "grade": "DRV_RoadGrade"}
SELECTOR = "DRV_Selector"
REQUEST = "DRV_ShiftRequest"
#: How long a manual Up/Down request is held by default [s] (a paddle tap).
DEFAULT_HOLD = 0.1


def request_follows(prev_at: float, prev_hold: float, at: float, period: float) -> bool:
    """A request starting at `at` s is a second one after a request at `prev_at` s held
    `prev_hold` s, DRV_Inputs going out every `period` s. The TCU acts on a request's rising
    edge, of a value two frames in a row carry (DBC DRV_ShiftRequest), and a lone None frame
    is not acted on either: two frames of None must come between two requests."""
    return at >= prev_at + prev_hold + 2 * period - 1e-9


EVENT_FIELDS = ("at", *NUMERIC, "selector", "shift", "hold")
EXPECTATIONS = ("no_tcu_fault", "gear_reached", "gear_at", "gear_sequence", "max_vehicle_kmh",
                "min_vehicle_kmh_at", "shift_count", "engine_rpm_band", "upshift", "downshift", "peak_jerk",
                "peak_actuator_power")


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message is ``file:line: field: what is wrong``."""


# --------------------------------------------------------------------------- node helpers


_CONSTRUCTOR = yaml.constructor.SafeConstructor()


class _Ctx:
    """Validation context: the file label used in every error."""

    def __init__(self, label: str) -> None:
        self.label = label

    def error(self, node: yaml.Node | None, path: str, what: str) -> ScenarioError:
        line = f":{node.start_mark.line + 1}" if node is not None else ""
        return ScenarioError(f"{self.label}{line}: {path + ': ' if path else ''}{what}")

    def scalar(self, node: yaml.Node) -> Any:
        if not isinstance(node, yaml.ScalarNode):
            return _Shape(node)
        return _CONSTRUCTOR.construct_object(node)

    def mapping(self, node: yaml.Node, path: str, required: tuple[str, ...], allowed: tuple[str, ...]) -> dict[str, tuple[yaml.Node, yaml.Node]]:
        if not isinstance(node, yaml.MappingNode):
            raise self.error(node, path, f"expected a mapping with {', '.join(required or allowed)}, got {_show(self.scalar(node))}")
        out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
        for k, v in node.value:
            key = self.scalar(k)
            sub = f"{path}.{key}" if path else str(key)
            if not isinstance(key, str):
                raise self.error(k, path, f"keys must be names, got {_show(key)}")
            if key in out:
                raise self.error(k, sub, "given twice")  # PyYAML would silently keep the last one
            if key not in allowed:
                raise self.error(k, sub, f"unknown field (expected one of {', '.join(allowed)})")
            out[key] = (k, v)
        for key in required:
            if key not in out:
                raise self.error(node, path, f"missing field '{key}'")
        return out

    def sequence(self, node: yaml.Node, path: str) -> list[yaml.Node]:
        if not isinstance(node, yaml.SequenceNode):
            raise self.error(node, path, f"expected a list, got {_show(self.scalar(node))}")
        return list(node.value)

    def number(self, node: yaml.Node, path: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False) -> float:
        value = self.scalar(node)
        rng = _range(lo, hi, lo_open)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(node, path, f"expected a number{rng}, got {_show(value)}")
        value = float(value)
        if (lo is not None and (value < lo or (lo_open and value == lo))) or (hi is not None and value > hi):
            raise self.error(node, path, f"expected a number{rng}, got {value:g}")
        return value

    def integer(self, node: yaml.Node, path: str, lo: int, hi: int | None = None) -> int:
        value = self.scalar(node)
        if isinstance(value, bool) or not isinstance(value, int) or value < lo or (hi is not None and value > hi):
            raise self.error(node, path, f"expected a whole number{_range(lo, hi, False)}, got {_show(value)}")
        return value

    def boolean(self, node: yaml.Node, path: str) -> bool:
        value = self.scalar(node)
        if not isinstance(value, bool):
            raise self.error(node, path, f"expected true or false, got {_show(value)}")
        return value

    def text(self, node: yaml.Node, path: str) -> str:
        value = self.scalar(node)
        if not isinstance(value, str) or not value.strip():
            raise self.error(node, path, f"expected a text, got {_show(value)}")
        return value

    def choice(self, node: yaml.Node, path: str, choices: list[str]) -> str:
        value = self.scalar(node)
        if not isinstance(value, str) or value not in choices:
            raise self.error(node, path, f"expected one of {' '.join(choices)}, got {_show(value)}")
        return value


class _Shape:
    """Stands for a list or mapping where a scalar was expected (for error messages)."""

    def __init__(self, node: yaml.Node) -> None:
        self.kind = "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def _show(value: Any) -> str:
    if isinstance(value, _Shape):
        return value.kind
    if value is None:
        return "nothing"
    return repr(value) if isinstance(value, str) else str(value).lower() if isinstance(value, bool) else f"{value}"


def _range(lo: float | None, hi: float | None, lo_open: bool) -> str:
    if lo is not None and hi is not None:
        return f" {lo:g}..{hi:g}"
    if lo is not None:
        return f" > {lo:g}" if lo_open else f" >= {lo:g}"
    return ""


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class Segment:
    """From ``t`` the value goes linearly from ``v0`` to ``v1`` by ``t1``, then holds ``v1``."""

    t: float
    v0: float
    t1: float
    v1: float

    def at(self, t: float) -> float:
        if t >= self.t1 or self.t1 <= self.t:
            return self.v1
        return self.v0 + (self.v1 - self.v0) * (t - self.t) / (self.t1 - self.t)


@dataclass(frozen=True)
class Request:
    at: float
    request: str  # DBC choice name of DRV_ShiftRequest
    hold: float


@dataclass
class Expectation:
    """One check on the recorded log; ``where`` is ``file:line`` of its definition."""

    kind: str
    params: dict[str, Any]
    where: str

    def describe(self) -> str:
        p = self.params
        if self.kind == "no_tcu_fault":
            return "no TCU fault (TCU_FaultActive never 1)"
        if self.kind == "gear_reached":
            return f"gear {p['name']} reached before t = {p['before']:g} s"
        if self.kind == "gear_at":
            return f"gear {p['name']} at t = {p['t']:g} s"
        if self.kind == "gear_sequence":
            return f"gear sequence {' '.join(p['names'])}"
        if self.kind == "max_vehicle_kmh":
            return f"vehicle speed never above {p['kmh']:g} km/h"
        if self.kind == "min_vehicle_kmh_at":
            return f"vehicle speed >= {p['kmh']:g} km/h at t = {p['t']:g} s"
        if self.kind == "shift_count":
            lo, hi = p["min"], p["max"]
            return f"shift count {lo}" if lo == hi else f"shift count {lo}..{'' if hi is None else hi}"
        if self.kind == "engine_rpm_band":
            return f"engine speed in gear within {p['lo']:g}..{p['hi']:g} rpm"
        if self.kind in ("upshift", "downshift"):
            return f"{self.kind} starting between t = {p['after']:g} and {p['before']:g} s"
        if self.kind == "peak_jerk":
            return f"|jerk| at most {p['max']:g} m/s^3 in t = {p['after']:g}..{p['before']:g} s"
        if self.kind == "peak_actuator_power":
            return f"both actuators' electrical power at most {p['max']:g} W in t = {p['after']:g}..{p['before']:g} s"
        return self.kind


@dataclass
class Scenario:
    """A validated scenario; ``signals(t)`` gives DRV_Inputs' values at t s from the start."""

    name: str
    description: str
    duration: float
    path: str
    start: dict[str, Any]
    segments: dict[str, list[Segment]] = field(default_factory=dict)  # scenario field -> segments
    selector: list[tuple[float, str]] = field(default_factory=list)
    requests: list[Request] = field(default_factory=list)
    expectations: list[Expectation] = field(default_factory=list)

    def value(self, name: str, t: float) -> float:
        segs = self.segments.get(name, [])
        i = bisect.bisect_right([s.t for s in segs], t) - 1
        return float(self.start[name]) if i < 0 else segs[i].at(t)

    def selector_at(self, t: float) -> str:
        i = bisect.bisect_right([s[0] for s in self.selector], t) - 1
        return self.start["selector"] if i < 0 else self.selector[i][1]

    def request_at(self, t: float) -> str:
        for r in self.requests:
            if r.at <= t < r.at + r.hold:
                return r.request
        return "None"

    def signals(self, t: float) -> dict[str, Any]:
        """DRV_Inputs' signal values (physical, choices by name) at t; E2E signals not included."""
        out: dict[str, Any] = {sig: self.value(name, t) for name, sig in NUMERIC.items()}
        out[SELECTOR] = self.selector_at(t)
        out[REQUEST] = self.request_at(t)
        return out


# --------------------------------------------------------------------------- loading


def load(path: str | Path, db: Any = None) -> Scenario:
    """Read and validate a scenario file; raises ScenarioError (one line) on any problem."""
    label = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{label}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{label}: not UTF-8 text: {exc.reason}") from None
    return loads(text, label, db)


def loads(text: str, label: str = "<scenario>", db: Any = None) -> Scenario:
    """Validate scenario text; ``label`` names it in errors."""
    if db is None:
        from . import load_db

        db = load_db()
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{label}{line}: not valid YAML: {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{label}: not valid YAML: {exc}") from None
    ctx = _Ctx(label)
    if root is None:
        raise ctx.error(None, "", "empty file")
    return _scenario(ctx, root, db)


def _signal_range(db: Any, sig: str) -> tuple[float, float]:
    s = db.get_message_by_name(MESSAGE).get_signal_by_name(sig)
    return float(s.minimum), float(s.maximum)


def _signal_choices(db: Any, sig: str) -> list[str]:
    """The choice names a scenario may set: those inside the signal's DBC range (SNA lies
    outside it; it is a sensor fault, not a position a driver chooses)."""
    s = db.get_message_by_name(MESSAGE).get_signal_by_name(sig)
    return [str(v) for k, v in (s.choices or {}).items() if s.minimum <= k <= s.maximum]


def _scenario(ctx: _Ctx, root: yaml.Node, db: Any) -> Scenario:
    top = ctx.mapping(root, "", ("name", "duration", "events"), ("name", "description", "duration", "start", "events", "expect"))
    name = ctx.text(top["name"][1], "name")
    description = ctx.text(top["description"][1], "description") if "description" in top else ""
    duration = ctx.number(top["duration"][1], "duration", 0.0, None, lo_open=True)
    selectors = _signal_choices(db, SELECTOR)
    requests = [c for c in _signal_choices(db, REQUEST) if c != "None"]
    ranges = {n: _signal_range(db, sig) for n, sig in NUMERIC.items()}
    period = db.get_message_by_name(MESSAGE).cycle_time / 1000.0

    start: dict[str, Any] = {"selector": "P", "throttle": 0.0, "brake": 0.0, "grade": 0.0}
    if "start" in top:
        fields = ctx.mapping(top["start"][1], "start", (), ("selector", *NUMERIC))
        for key, (_, v) in fields.items():
            start[key] = ctx.choice(v, f"start.{key}", selectors) if key == "selector" else ctx.number(v, f"start.{key}", *ranges[key])
    sc = Scenario(name, description, duration, ctx.label, start, {n: [] for n in NUMERIC})

    last_at = 0.0
    for i, node in enumerate(ctx.sequence(top["events"][1], "events")):
        path = f"events[{i}]"
        ev = ctx.mapping(node, path, ("at",), EVENT_FIELDS)
        at = ctx.number(ev["at"][1], f"{path}.at", 0.0, duration)
        if at < last_at:
            raise ctx.error(ev["at"][1], f"{path}.at", f"{at:g} s is before the previous event's {last_at:g} s (list events in time order)")
        last_at = at
        actions = [k for k in ev if k not in ("at", "hold")]
        if "hold" in ev and "shift" not in ev:
            raise ctx.error(ev["hold"][0], f"{path}.hold", "only goes with 'shift'")
        if not actions:
            raise ctx.error(node, path, f"no action (expected one or more of {', '.join(EVENT_FIELDS[1:-1])})")
        for key in actions:
            _, v = ev[key]
            sub = f"{path}.{key}"
            if key in NUMERIC:
                sc.segments[key].append(_numeric_event(ctx, v, sub, at, ranges[key], sc, key))
            elif key == "selector":
                sc.selector.append((at, ctx.choice(v, sub, selectors)))
            else:
                hold = DEFAULT_HOLD
                if "hold" in ev:
                    hold = ctx.number(ev["hold"][1], f"{path}.hold", 0.0, None, lo_open=True)
                    # The TCU acts on a request two frames in a row carry (DBC DRV_ShiftRequest).
                    if hold < 2 * period - 1e-9:
                        raise ctx.error(ev["hold"][1], f"{path}.hold", f"{hold:g} s is less than two cycles "
                                        f"({2 * period * 1e3:g} ms): the TCU acts on a request two frames carry")
                req = Request(at, ctx.choice(v, sub, requests), hold)
                if sc.requests:
                    prev = sc.requests[-1]
                    if not request_follows(prev.at, prev.hold, at, period):
                        raise ctx.error(v, sub, f"starts at {at:g} s, less than two cycles ({2 * period * 1e3:g} ms) after the "
                                                f"previous request's hold ends ({prev.at + prev.hold:g} s)")
                sc.requests.append(req)
    if "expect" in top:
        sc.expectations = _expectations(ctx, top["expect"][1], db)
    return sc


def _numeric_event(ctx: _Ctx, node: yaml.Node, path: str, at: float, rng: tuple[float, float], sc: Scenario, key: str) -> Segment:
    v0 = sc.value(key, at)  # where a ramp starts: the value just then, even mid-ramp
    if isinstance(node, yaml.MappingNode):
        ramp = ctx.mapping(node, path, ("to", "over"), ("to", "over"))
        to = ctx.number(ramp["to"][1], f"{path}.to", *rng)
        over = ctx.number(ramp["over"][1], f"{path}.over", 0.0, None, lo_open=True)
        return Segment(at, v0, at + over, to)
    value = ctx.number(node, path, *rng)
    return Segment(at, value, at, value)


def _gear(ctx: _Ctx, node: yaml.Node, path: str, db: Any) -> tuple[int, str]:
    """A gear as a number (0 = None, 7 = Reverse, as TCU_GearActual) or a DBC choice name (None, Reverse, Gear3)."""
    sig = db.get_message_by_name("TCU_Status").get_signal_by_name("TCU_GearActual")
    # SNA lies outside the range: no run can be expected to reach it.
    names = {str(v): int(k) for k, v in (sig.choices or {}).items() if sig.minimum <= k <= sig.maximum}
    value = ctx.scalar(node)
    if isinstance(value, int) and not isinstance(value, bool) and value in names.values():
        return value, next(n for n, k in names.items() if k == value)
    if isinstance(value, str) and value in names:
        return names[value], value
    raise ctx.error(node, path, f"expected a gear ({int(sig.minimum)}..{int(sig.maximum)} or one of {' '.join(names)}), got {_show(value)}")


def _one_or_many(ctx: _Ctx, node: yaml.Node, path: str) -> list[tuple[yaml.Node, str]]:
    if isinstance(node, yaml.SequenceNode):
        return [(n, f"{path}[{i}]") for i, n in enumerate(node.value)]
    return [(node, path)]


def _expectations(ctx: _Ctx, node: yaml.Node, db: Any) -> list[Expectation]:
    out: list[Expectation] = []
    fields = ctx.mapping(node, "expect", (), EXPECTATIONS)

    def where(n: yaml.Node) -> str:
        return f"{ctx.label}:{n.start_mark.line + 1}"

    for key, (knode, v) in fields.items():
        path = f"expect.{key}"
        if key == "no_tcu_fault":
            if ctx.boolean(v, path):
                out.append(Expectation(key, {}, where(knode)))
        elif key in ("gear_reached", "gear_at", "min_vehicle_kmh_at"):
            time_key = "before" if key == "gear_reached" else "t"
            other = "kmh" if key == "min_vehicle_kmh_at" else "gear"
            for n, sub in _one_or_many(ctx, v, path):
                m = ctx.mapping(n, sub, (other, time_key), (other, time_key))
                params: dict[str, Any] = {time_key: ctx.number(m[time_key][1], f"{sub}.{time_key}", 0.0)}
                if other == "gear":
                    params["gear"], params["name"] = _gear(ctx, m["gear"][1], f"{sub}.gear", db)
                else:
                    params["kmh"] = ctx.number(m["kmh"][1], f"{sub}.kmh", 0.0)
                out.append(Expectation(key, params, where(n)))
        elif key in ("upshift", "downshift"):
            for n, sub in _one_or_many(ctx, v, path):
                m = ctx.mapping(n, sub, ("after", "before"), ("after", "before"))
                after = ctx.number(m["after"][1], f"{sub}.after", 0.0)
                before = ctx.number(m["before"][1], f"{sub}.before", after, None, lo_open=True)
                out.append(Expectation(key, {"after": after, "before": before}, where(n)))
        elif key in ("peak_jerk", "peak_actuator_power"):
            for n, sub in _one_or_many(ctx, v, path):
                m = ctx.mapping(n, sub, ("after", "before", "max"), ("after", "before", "max"))
                after = ctx.number(m["after"][1], f"{sub}.after", 0.0)
                before = ctx.number(m["before"][1], f"{sub}.before", after, None, lo_open=True)
                top = ctx.number(m["max"][1], f"{sub}.max", 0.0, None, lo_open=True)
                out.append(Expectation(key, {"after": after, "before": before, "max": top}, where(n)))
        elif key == "gear_sequence":
            gears = [_gear(ctx, n, f"{path}[{i}]", db) for i, n in enumerate(ctx.sequence(v, path))]
            if not gears:
                raise ctx.error(v, path, "expected at least one gear")
            out.append(Expectation(key, {"gears": [g for g, _ in gears], "names": [n for _, n in gears]}, where(knode)))
        elif key == "max_vehicle_kmh":
            out.append(Expectation(key, {"kmh": ctx.number(v, path, 0.0)}, where(knode)))
        elif key == "shift_count":
            if isinstance(v, yaml.MappingNode):
                m = ctx.mapping(v, path, (), ("min", "max"))
                if not m:
                    raise ctx.error(v, path, "expected min and/or max")
                lo = ctx.integer(m["min"][1], f"{path}.min", 0) if "min" in m else 0
                hi = ctx.integer(m["max"][1], f"{path}.max", lo) if "max" in m else None
            else:
                lo = hi = ctx.integer(v, path, 0)
            out.append(Expectation(key, {"min": lo, "max": hi}, where(knode)))
        elif key == "engine_rpm_band":
            items = ctx.sequence(v, path)
            if len(items) != 2:
                raise ctx.error(v, path, f"expected [low, high] in rpm, got {len(items)} values")
            lo = ctx.number(items[0], f"{path}[0]", 0.0)
            hi = ctx.number(items[1], f"{path}[1]", lo)
            out.append(Expectation(key, {"lo": lo, "hi": hi}, where(knode)))
    return out


# --------------------------------------------------------------------------- evaluation


@dataclass
class Outcome:
    expectation: Expectation
    passed: bool
    detail: str

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'} {self.expectation.describe()}: {self.detail}  [{self.expectation.where}]"


def _gear_rows(a: Any) -> list[tuple[float, int]]:
    return [(t, int(v["TCU_GearActual"])) for t, v in zip(a.rel("TCU_Status"), a.series["TCU_Status"].values)]


def _check(e: Expectation, a: Any) -> tuple[bool, str]:
    p = e.params
    if e.kind == "no_tcu_fault":
        if not a.series["TCU_Status"].times:
            return False, "no TCU_Status frames in the log"
        return (a.fault_frames == 0,
                "none" if not a.fault_frames else f"{a.fault_frames} frames with TCU_FaultActive=1, first at {a.first_fault_at:.3f} s")
    if e.kind == "gear_reached":
        t = next((t for t, g in _gear_rows(a) if g == p["gear"]), None)
        if t is None:
            return False, f"never reached (gears seen: {' '.join(a.gear_name(g) for g in _sequence(a)) or 'none'})"
        return t < p["before"], f"reached at {t:.3f} s"
    if e.kind == "gear_at":
        g = a.value_at("TCU_Status", "TCU_GearActual", p["t"])
        if g is None:
            return False, "no TCU_Status frame by then"
        return int(g) == p["gear"], f"gear {a.gear_name(int(g))}"
    if e.kind == "gear_sequence":
        seq = _sequence(a)
        return seq == p["gears"], f"ran {' '.join(a.gear_name(g) for g in seq) or '(no gear)'}"
    speeds = a.series["DCT_Status"].column("DCT_VehicleSpeed")
    if e.kind == "max_vehicle_kmh":
        if not speeds:
            return False, "no DCT_Status frames in the log"
        top = max(speeds)
        t = a.rel("DCT_Status")[speeds.index(top)]
        return top <= p["kmh"], f"max {top:.2f} km/h at {t:.3f} s"
    if e.kind == "min_vehicle_kmh_at":
        v = a.value_at("DCT_Status", "DCT_VehicleSpeed", p["t"])
        if v is None:
            return False, "no DCT_Status frame by then"
        return v >= p["kmh"], f"{v:.2f} km/h"
    if e.kind == "shift_count":
        n = sum(1 for s in a.shifts if _forward(a, s.from_gear) and _forward(a, s.to_gear))
        return n >= p["min"] and (p["max"] is None or n <= p["max"]), f"{n} shifts"
    if e.kind in ("upshift", "downshift"):
        up = e.kind == "upshift"
        hits = [s for s in a.shifts if _forward(a, s.from_gear) and _forward(a, s.to_gear)
                and (s.to_gear > s.from_gear) == up and p["after"] <= s.start < p["before"]]
        if hits:
            s = hits[0]
            return True, f"{a.gear_name(s.from_gear)} -> {a.gear_name(s.to_gear)} from {s.start:.3f} s"
        near = [f"{a.gear_name(s.from_gear)}->{a.gear_name(s.to_gear)} at {s.start:.2f} s" for s in a.shifts]
        return False, "none (shifts: " + (", ".join(near) or "none") + ")"
    if e.kind == "peak_jerk":
        # the report's jerk: DCT_VehicleSpeed dequantised, zero-phase low-pass (analysis.jerk)
        return _peak_in(a.jerk_t, a.jerk, p, "m/s^3")
    if e.kind == "peak_actuator_power":
        t = a.rel("ACT_Power")
        col = a.series["ACT_Power"].column
        worst = [_peak_in(t, col(f"ACT{n}_ElecPower"), p, "W", absolute=False) for n in (1, 2)]
        return (all(ok for ok, _ in worst),
                "; ".join(f"actuator {n}: {d}" for n, (_, d) in zip((1, 2), worst)))
    if e.kind == "engine_rpm_band":
        if a.engine_band is None:
            return False, "no ENG_Status frame while in gear"
        lo, hi = a.engine_band
        return lo >= p["lo"] and hi <= p["hi"], f"{lo:.0f}..{hi:.0f} rpm"
    raise AssertionError(e.kind)


def _peak_in(times: list[float], values: list[float], p: dict[str, Any], unit: str,
             absolute: bool = True) -> tuple[bool, str]:
    """Whether the largest value (by magnitude when ``absolute``) in [after, before) is at most max."""
    inside = [(t, v) for t, v in zip(times, values) if p["after"] <= t < p["before"]]
    if not inside:
        return False, "no samples in the window"
    t, v = max(inside, key=lambda tv: abs(tv[1]) if absolute else tv[1])
    return (abs(v) if absolute else v) <= p["max"], f"peak {v:.2f} {unit} at {t:.3f} s"


def _forward(a: Any, gear: int) -> bool:
    """A forward gear: its TCU_GearActual choice name in the DBC is Gear1..Gear6 (not None, not Reverse)."""
    return a.gear_names.get(gear, "").startswith("Gear")


def _sequence(a: Any) -> list[int]:
    """TCU_GearActual over the run with repeats merged and N left out."""
    neutral = next(k for k, v in a.gear_names.items() if v == "None")
    seq: list[int] = []
    for _, g in _gear_rows(a):
        if g != neutral and (not seq or seq[-1] != g):
            seq.append(g)
    return seq


def evaluate(expectations: list[Expectation], analysis: Any) -> list[Outcome]:
    """Check each expectation against a report.Analysis of the recorded log."""
    return [Outcome(e, *_check(e, analysis)) for e in expectations]


def check_file(path: str, db: Any, on_error: Callable[[str], None]) -> Scenario | None:
    """load() for command lines: the one-line error goes to ``on_error`` and None is returned."""
    try:
        return load(path, db)
    except ScenarioError as exc:
        on_error(str(exc))
        return None
