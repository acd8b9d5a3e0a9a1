//! Scenario files (tools/scenarios/*.yaml) as a driver timeline for the in-process
//! simulation: what `dct-replay` plays onto vcan0, played by a [`crate::ScriptedDriver`].
//!
//! The schema and its semantics are those of tools/scenarios/README.md and of the
//! Python reader (tools/dct_tools/scenario.py), followed here on purpose to the
//! arithmetic, so that a scenario gives the same `DRV_Inputs` frames in both:
//! - t = 0 is the first `DRV_Inputs` frame; frame n carries the values at
//!   t = n * cycle (f64, as `dct-replay --clock lockstep` computes it), a ramp sampled
//!   there by the same formula; after the frames of `duration` comes one final frame
//!   (throttle 0, no shift request) at frame round(duration / cycle), the lockstep
//!   player's last step, and then the driver falls silent;
//! - physical values become raw values rounding half to even, as cantools does;
//! - names (selector positions, shift requests) and ranges come from the DBC
//!   ([`dct_dbc::MESSAGES`]), never typed here.
//!
//! The `expect:` block is only checked for known keys: the expectations are evaluated
//! on the log by the Python tools (`dct_tools.scenario.evaluate`).
//!
//! YAML crate: saphyr (with saphyr-parser), a maintained pure-Rust YAML 1.2 parser
//! (the successor of yaml-rust2, by its maintainers). It keeps a span for every node,
//! so an error can name the line of any field, not only of a syntax error (the serde
//! crates report positions for those only; serde_yaml is deprecated and serde_yml
//! unmaintained), and it rejects duplicate keys. We take scalars unresolved
//! (`early_parse(false)`) and resolve numbers ourselves: the Python reader uses
//! PyYAML, a YAML 1.1 reader, and `1e3`, `1_000` or `010` mean different things in
//! 1.1 and 1.2, so we accept only the number forms that both read alike.
use crate::Drive;
use dct_core::Timestamp;
use dct_dbc::{DrvInputs, MessageSpec, SignalSpec};
use saphyr::{MarkedYaml, ScalarStyle, YamlData, YamlLoader};
use std::path::Path;

const MESSAGE: &str = "DRV_Inputs";
const SELECTOR: &str = "DRV_Selector";
const REQUEST: &str = "DRV_ShiftRequest";
/// Scenario field -> `DRV_Inputs` signal, for the fields that may step or ramp.
const NUMERIC: [(&str, &str); 3] = [
    ("throttle", "DRV_ThrottlePedal"),
    ("brake", "DRV_BrakePedal"),
    ("grade", "DRV_RoadGrade"),
];
/// Indices into [`NUMERIC`].
const THROTTLE: usize = 0;
const BRAKE: usize = 1;
const GRADE: usize = 2;
/// How long a shift request is held by default [s] (a paddle tap).
const DEFAULT_HOLD: f64 = 0.1;
const TOP: [&str; 6] = [
    "name",
    "description",
    "duration",
    "start",
    "events",
    "expect",
];
const EVENT_FIELDS: [&str; 7] = [
    "at", "throttle", "brake", "grade", "selector", "shift", "hold",
];
const EXPECTATIONS: [&str; 12] = [
    "no_tcu_fault",
    "gear_reached",
    "gear_at",
    "gear_sequence",
    "max_vehicle_kmh",
    "min_vehicle_kmh_at",
    "shift_count",
    "engine_rpm_band",
    "upshift",
    "downshift",
    "peak_jerk",
    "peak_actuator_power",
];

/// A scenario that cannot be used: `file:line: field: what is wrong`, one line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioError(pub String);

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScenarioError {}

/// From `t` the value runs linearly from `v0` to `v1` by `t1`, then holds `v1`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    t: f64,
    v0: f64,
    t1: f64,
    v1: f64,
}

impl Segment {
    fn at(&self, t: f64) -> f64 {
        if t >= self.t1 || self.t1 <= self.t {
            return self.v1;
        }
        self.v0 + (self.v1 - self.v0) * (t - self.t) / (self.t1 - self.t)
    }
}

/// A manual shift request (raw `DRV_ShiftRequest`) held from `at` for `hold` s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Request {
    at: f64,
    raw: u8,
    hold: f64,
}

/// `DRV_Inputs`' values at an instant: physical values, raw values for the named ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    pub selector: u8,
    pub throttle: f64,
    pub brake: f64,
    pub grade: f64,
    pub request: u8,
}

/// A validated scenario file.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// Seconds of driving before the final frame.
    pub duration_s: f64,
    /// The file, as named in errors.
    pub label: String,
    start_selector: u8,
    start: [f64; 3],
    segments: [Vec<Segment>; 3],
    selector: Vec<(f64, u8)>,
    requests: Vec<Request>,
    /// `DRV_Inputs`' cycle time [s].
    period_s: f64,
    no_request: u8,
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let label = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError(format!("{label}: cannot read: {e}")))?;
        Self::parse(&text, &label)
    }

    /// Validates scenario text; `label` names it in errors.
    pub fn parse(text: &str, label: &str) -> Result<Self, ScenarioError> {
        let ctx = Ctx { label };
        let docs = documents(text, label)?;
        match docs.as_slice() {
            [] => Err(ctx.err(None, "", "empty file")),
            [root] if matches!(root.data, YamlData::BadValue) => {
                Err(ctx.err(None, "", "empty file"))
            }
            [root] => build(&ctx, root),
            [_, second, ..] => Err(ctx.err(
                Some(second),
                "",
                "expected a single document, found another",
            )),
        }
    }

    /// Drives the same events for `seconds` instead of the file's duration (a test that
    /// needs a longer run: the values hold after the last event, as in a longer file).
    pub fn with_duration(mut self, seconds: f64) -> Self {
        self.duration_s = seconds;
        self
    }

    /// The same timeline with every non-zero throttle value set to `pct` (steps and
    /// ramps keep their times; a ramp from or to 0 still starts or ends at 0): what
    /// `dct-sim sweep` varies as `throttle`.
    pub fn with_throttle(mut self, pct: f64) -> Self {
        let set = |v: &mut f64| {
            if *v != 0.0 {
                *v = pct;
            }
        };
        set(&mut self.start[THROTTLE]);
        for seg in &mut self.segments[THROTTLE] {
            set(&mut seg.v0);
            set(&mut seg.v1);
        }
        self
    }

    /// The same timeline on a road of constant grade `pct` (rise over run in percent)
    /// from start to end, the file's grade events replaced: `dct-sim sweep`'s `grade`.
    pub fn with_grade(mut self, pct: f64) -> Self {
        self.start[GRADE] = pct;
        self.segments[GRADE].clear();
        self
    }

    fn value(&self, k: usize, t: f64) -> f64 {
        let segs = &self.segments[k];
        match segs.partition_point(|s| s.t <= t) {
            0 => self.start[k],
            i => segs[i - 1].at(t),
        }
    }

    /// The scenario's values at `t` s from the start.
    pub fn inputs_at(&self, t: f64) -> Inputs {
        let i = self.selector.partition_point(|(at, _)| *at <= t);
        let selector = if i == 0 {
            self.start_selector
        } else {
            self.selector[i - 1].1
        };
        let request = self
            .requests
            .iter()
            .find(|r| r.at <= t && t < r.at + r.hold)
            .map_or(self.no_request, |r| r.raw);
        Inputs {
            selector,
            throttle: self.value(THROTTLE, t),
            brake: self.value(BRAKE, t),
            grade: self.value(GRADE, t),
            request,
        }
    }

    /// Number of the final frame (foot off, no request): the last step of
    /// `dct-replay --clock lockstep` (Python's round, half to even).
    pub fn final_frame(&self) -> u64 {
        (self.duration_s / self.period_s).round_ties_even() as u64
    }

    /// Instant of the final frame: run the simulation until then.
    pub fn end(&self) -> Timestamp {
        DrvInputs::CYCLE * u32::try_from(self.final_frame()).unwrap_or(u32::MAX)
    }

    /// The values of frame `n`: the scenario's, or for the final one the foot lifted.
    pub fn frame_inputs(&self, n: u64) -> Inputs {
        let t = n as f64 * self.period_s;
        let mut v = self.inputs_at(t);
        if n >= self.final_frame() {
            v.throttle = 0.0;
            v.request = self.no_request;
        }
        v
    }
}

impl Drive for Scenario {
    fn frame_at(&self, now: Timestamp) -> DrvInputs {
        let n = now.as_nanos() / DrvInputs::CYCLE.as_nanos();
        let v = self.frame_inputs(u64::try_from(n).unwrap_or(u64::MAX));
        let mut m = DrvInputs::zeroed();
        m.set_drv_selector_raw_val(v.selector);
        m.set_drv_shift_request_raw_val(v.request);
        let [thr, brk, grade] = NUMERIC.map(|(_, sig)| signal(sig));
        m.set_drv_throttle_pedal_raw_val(raw(thr, v.throttle) as u16);
        m.set_drv_brake_pedal_raw_val(raw(brk, v.brake) as u16);
        m.set_drv_road_grade_raw_val(raw(grade, v.grade) as i8);
        m
    }

    fn last_frame(&self) -> Option<Timestamp> {
        Some(self.end())
    }
}

/// The YAML documents of `text`, scalars unresolved (see the module's comment), with a
/// syntax error as `label:line: not valid YAML: ...`.
fn documents<'t>(text: &'t str, label: &str) -> Result<Vec<MarkedYaml<'t>>, ScenarioError> {
    let mut parser = saphyr_parser::Parser::new_from_str(text);
    let mut loader: YamlLoader<'_, MarkedYaml<'_>> = YamlLoader::default();
    loader.early_parse(false);
    let scanned = parser.load(&mut loader, true);
    if let Some(e) = scanned.err().or_else(|| loader.error().cloned()) {
        return Err(ScenarioError(format!(
            "{label}:{}: not valid YAML: {}",
            e.marker().line(),
            e.info()
        )));
    }
    Ok(loader.into_documents())
}

fn message() -> &'static MessageSpec {
    MessageSpec::by_name(MESSAGE).expect("DRV_Inputs is in the DBC")
}

fn signal(name: &str) -> &'static SignalSpec {
    message()
        .signal(name)
        .expect("DRV_Inputs signal in the DBC")
}

/// The raw value cantools would encode (half to even), clamped to the DBC range.
fn raw(s: &SignalSpec, v: f64) -> i64 {
    let lo = ((s.min - s.offset) / s.factor).round() as i64;
    let hi = ((s.max - s.offset) / s.factor).round() as i64;
    (((v - s.offset) / s.factor).round_ties_even() as i64).clamp(lo.min(hi), lo.max(hi))
}

/// Raw value of a choice name of a `DRV_Inputs` signal.
fn choice_raw(sig: &str, name: &str) -> Option<u8> {
    signal(sig)
        .choices
        .iter()
        .find(|(_, n)| *n == name)
        .and_then(|(v, _)| u8::try_from(*v).ok())
}

/// The choice names a scenario may set: those inside the signal's DBC range. SNA lies
/// outside it; it is a sensor fault, not a position a driver chooses.
fn choice_names(sig: &str) -> Vec<&'static str> {
    let s = signal(sig);
    s.choices
        .iter()
        .filter(|(v, _)| (s.min..=s.max).contains(&(*v as f64)))
        .map(|(_, n)| *n)
        .collect()
}

fn range(sig: &str) -> (f64, f64) {
    let s = signal(sig);
    (s.min, s.max)
}

fn build(ctx: &Ctx<'_>, root: &MarkedYaml<'_>) -> Result<Scenario, ScenarioError> {
    let top = ctx.mapping(root, "", &["name", "duration", "events"], &TOP)?;
    let get = |k: &str| field(&top, k);
    // mapping() has checked the required fields; no unwrap on file content all the same.
    let need =
        |k: &str| get(k).ok_or_else(|| ctx.err(Some(root), "", &format!("missing field '{k}'")));
    let name = ctx.text(need("name")?, "name")?;
    let description = match get("description") {
        Some(v) => ctx.text(v, "description")?,
        None => String::new(),
    };
    let duration = ctx.number(need("duration")?, "duration", Some(0.0), None, true)?;
    let msg = message();
    let no_request = choice_raw(REQUEST, "None").expect("DRV_ShiftRequest None in the DBC");
    let mut sc = Scenario {
        name,
        description,
        duration_s: duration,
        label: ctx.label.to_string(),
        start_selector: choice_raw(SELECTOR, "P").expect("DRV_Selector P in the DBC"),
        start: [0.0; 3],
        segments: Default::default(),
        selector: Vec::new(),
        requests: Vec::new(),
        period_s: msg.cycle_time_ms as f64 / 1000.0,
        no_request,
    };
    if let Some(v) = get("start") {
        start(ctx, v, &mut sc)?;
    }
    let events = ctx.sequence(need("events")?, "events")?;
    let mut last_at = 0.0;
    for (i, node) in events.iter().enumerate() {
        last_at = event(ctx, node, &format!("events[{i}]"), last_at, &mut sc)?;
    }
    if let Some(v) = get("expect") {
        // Evaluated by the Python tools on the log; here only the keys are checked.
        ctx.mapping(v, "expect", &[], &EXPECTATIONS)?;
    }
    Ok(sc)
}

fn start(ctx: &Ctx<'_>, node: &MarkedYaml<'_>, sc: &mut Scenario) -> Result<(), ScenarioError> {
    let fields = ctx.mapping(
        node,
        "start",
        &[],
        &["selector", "throttle", "brake", "grade"],
    )?;
    for (key, _, v) in fields {
        let path = format!("start.{key}");
        if key == "selector" {
            sc.start_selector = ctx.choice(v, &path, SELECTOR, false)?;
        } else if let Some(k) = NUMERIC.iter().position(|(n, _)| *n == key) {
            let (lo, hi) = range(NUMERIC[k].1);
            sc.start[k] = ctx.number(v, &path, Some(lo), Some(hi), false)?;
        }
    }
    Ok(())
}

/// One event of the timeline; returns its `at`.
fn event(
    ctx: &Ctx<'_>,
    node: &MarkedYaml<'_>,
    path: &str,
    last_at: f64,
    sc: &mut Scenario,
) -> Result<f64, ScenarioError> {
    let ev = ctx.mapping(node, path, &["at"], &EVENT_FIELDS)?;
    let get = |k: &str| ev.iter().find(|(n, _, _)| *n == k);
    let at_node = get("at").map(|f| f.2).unwrap_or(node);
    let at = ctx.number(
        at_node,
        &format!("{path}.at"),
        Some(0.0),
        Some(sc.duration_s),
        false,
    )?;
    if at < last_at {
        let what = format!(
            "{} s is before the previous event's {} s (list events in time order)",
            g(at),
            g(last_at)
        );
        return Err(ctx.err(Some(at_node), &format!("{path}.at"), &what));
    }
    if let (Some((_, k, _)), None) = (get("hold"), get("shift")) {
        return Err(ctx.err(Some(*k), &format!("{path}.hold"), "only goes with 'shift'"));
    }
    let actions: Vec<_> = ev
        .iter()
        .filter(|(k, _, _)| !matches!(*k, "at" | "hold"))
        .collect();
    if actions.is_empty() {
        let what = "no action (expected one or more of throttle, brake, grade, selector, shift)";
        return Err(ctx.err(Some(node), path, what));
    }
    for (key, _, v) in actions {
        let sub = format!("{path}.{key}");
        if let Some(k) = NUMERIC.iter().position(|(n, _)| n == key) {
            let seg = numeric_event(ctx, v, &sub, at, k, sc)?;
            sc.segments[k].push(seg);
        } else if *key == "selector" {
            let raw = ctx.choice(v, &sub, SELECTOR, false)?;
            sc.selector.push((at, raw));
        } else {
            let hold = match get("hold") {
                Some((_, _, h)) => {
                    let hold = ctx.number(h, &format!("{path}.hold"), Some(0.0), None, true)?;
                    // The TCU acts on a request two frames in a row carry (DBC
                    // DRV_ShiftRequest).
                    if hold < 2.0 * sc.period_s - 1e-9 {
                        let what = format!(
                            "{} s is less than two cycles ({} ms): the TCU acts on a request two frames carry",
                            g(hold),
                            g(2.0 * sc.period_s * 1e3)
                        );
                        return Err(ctx.err(Some(h), &format!("{path}.hold"), &what));
                    }
                    hold
                }
                None => DEFAULT_HOLD,
            };
            let raw = ctx.choice(v, &sub, REQUEST, true)?;
            request(ctx, v, &sub, Request { at, raw, hold }, sc)?;
        }
    }
    Ok(at)
}

/// Adds a shift request; the TCU acts on a rising edge of a value two frames in a row
/// carry, so two requests need two frames of None between them.
fn request(
    ctx: &Ctx<'_>,
    node: &MarkedYaml<'_>,
    path: &str,
    req: Request,
    sc: &mut Scenario,
) -> Result<(), ScenarioError> {
    if let Some(prev) = sc.requests.last() {
        if req.at < prev.at + prev.hold + 2.0 * sc.period_s - 1e-9 {
            let what = format!(
                "starts at {} s, less than two cycles ({} ms) after the previous request's hold ends ({} s)",
                g(req.at),
                g(2.0 * sc.period_s * 1e3),
                g(prev.at + prev.hold)
            );
            return Err(ctx.err(Some(node), path, &what));
        }
    }
    sc.requests.push(req);
    Ok(())
}

/// A step `25` or a ramp `{to: 100, over: 1.5}` from the value at `at` (even mid-ramp).
fn numeric_event(
    ctx: &Ctx<'_>,
    node: &MarkedYaml<'_>,
    path: &str,
    at: f64,
    k: usize,
    sc: &Scenario,
) -> Result<Segment, ScenarioError> {
    let (lo, hi) = range(NUMERIC[k].1);
    if let YamlData::Mapping(_) = node.data {
        let ramp = ctx.mapping(node, path, &["to", "over"], &["to", "over"])?;
        let field = |f: &str| field(&ramp, f).unwrap_or(node);
        let to = ctx.number(
            field("to"),
            &format!("{path}.to"),
            Some(lo),
            Some(hi),
            false,
        )?;
        let over = ctx.number(
            field("over"),
            &format!("{path}.over"),
            Some(0.0),
            None,
            true,
        )?;
        return Ok(Segment {
            t: at,
            v0: sc.value(k, at),
            t1: at + over,
            v1: to,
        });
    }
    let v = ctx.number(node, path, Some(lo), Some(hi), false)?;
    Ok(Segment {
        t: at,
        v0: v,
        t1: at,
        v1: v,
    })
}

// --------------------------------------------------------------------------- nodes

/// A scalar as the Python reader (PyYAML, YAML 1.1) would see it, as far as the
/// schema cares.
enum Scalar<'a> {
    Nothing,
    Bool(bool),
    Number(f64),
    Text(&'a str),
    /// A list or a mapping where a scalar was expected, or something we do not read.
    Other(&'static str),
}

/// Entries of a mapping: (key, key node, value node).
type Fields<'n, 'y> = Vec<(&'n str, &'n MarkedYaml<'y>, &'n MarkedYaml<'y>)>;

/// The value node of field `key`, if the mapping has it.
fn field<'n, 'y>(fields: &Fields<'n, 'y>, key: &str) -> Option<&'n MarkedYaml<'y>> {
    fields
        .iter()
        .find(|(n, _, _)| *n == key)
        .map(|(_, _, v)| *v)
}

struct Ctx<'a> {
    label: &'a str,
}

impl Ctx<'_> {
    fn err(&self, node: Option<&MarkedYaml<'_>>, path: &str, what: &str) -> ScenarioError {
        let line = node.map_or(String::new(), |n| format!(":{}", n.span.start.line()));
        let path = if path.is_empty() {
            String::new()
        } else {
            format!("{path}: ")
        };
        ScenarioError(format!("{}{line}: {path}{what}", self.label))
    }

    fn mapping<'n, 'y>(
        &self,
        node: &'n MarkedYaml<'y>,
        path: &str,
        required: &[&str],
        allowed: &[&str],
    ) -> Result<Fields<'n, 'y>, ScenarioError> {
        let YamlData::Mapping(map) = &node.data else {
            let want = if required.is_empty() {
                allowed
            } else {
                required
            };
            let what = format!(
                "expected a mapping with {}, got {}",
                want.join(", "),
                show(node)
            );
            return Err(self.err(Some(node), path, &what));
        };
        let mut out: Fields<'n, 'y> = Vec::new();
        for (k, v) in map {
            let Scalar::Text(key) = scalar(k) else {
                return Err(self.err(
                    Some(k),
                    path,
                    &format!("keys must be names, got {}", show(k)),
                ));
            };
            let sub = if path.is_empty() {
                key.to_string()
            } else {
                format!("{path}.{key}")
            };
            if out.iter().any(|(n, _, _)| *n == key) {
                return Err(self.err(Some(k), &sub, "given twice"));
            }
            if !allowed.contains(&key) {
                let what = format!("unknown field (expected one of {})", allowed.join(", "));
                return Err(self.err(Some(k), &sub, &what));
            }
            out.push((key, k, v));
        }
        if let Some(missing) = required
            .iter()
            .find(|r| !out.iter().any(|(n, _, _)| n == *r))
        {
            return Err(self.err(Some(node), path, &format!("missing field '{missing}'")));
        }
        Ok(out)
    }

    fn sequence<'n, 'y>(
        &self,
        node: &'n MarkedYaml<'y>,
        path: &str,
    ) -> Result<&'n [MarkedYaml<'y>], ScenarioError> {
        match &node.data {
            YamlData::Sequence(items) => Ok(items),
            _ => Err(self.err(
                Some(node),
                path,
                &format!("expected a list, got {}", show(node)),
            )),
        }
    }

    fn number(
        &self,
        node: &MarkedYaml<'_>,
        path: &str,
        lo: Option<f64>,
        hi: Option<f64>,
        lo_open: bool,
    ) -> Result<f64, ScenarioError> {
        let rng = match (lo, hi) {
            (Some(lo), Some(hi)) => format!(" {}..{}", g(lo), g(hi)),
            (Some(lo), None) if lo_open => format!(" > {}", g(lo)),
            (Some(lo), None) => format!(" >= {}", g(lo)),
            _ => String::new(),
        };
        let Scalar::Number(v) = scalar(node) else {
            let what = format!("expected a number{rng}, got {}", show(node));
            return Err(self.err(Some(node), path, &what));
        };
        let below = lo.is_some_and(|lo| v < lo || (lo_open && v == lo));
        if below || hi.is_some_and(|hi| v > hi) {
            let what = format!("expected a number{rng}, got {}", g(v));
            return Err(self.err(Some(node), path, &what));
        }
        Ok(v)
    }

    fn text(&self, node: &MarkedYaml<'_>, path: &str) -> Result<String, ScenarioError> {
        match scalar(node) {
            Scalar::Text(s) if !s.trim().is_empty() => Ok(s.to_string()),
            _ => Err(self.err(
                Some(node),
                path,
                &format!("expected a text, got {}", show(node)),
            )),
        }
    }

    /// The raw value of a choice name of `sig` (`None` itself excluded with `no_none`).
    fn choice(
        &self,
        node: &MarkedYaml<'_>,
        path: &str,
        sig: &str,
        no_none: bool,
    ) -> Result<u8, ScenarioError> {
        let names: Vec<_> = choice_names(sig)
            .into_iter()
            .filter(|n| !(no_none && *n == "None"))
            .collect();
        match scalar(node) {
            Scalar::Text(s) if names.contains(&s) => {
                choice_raw(sig, s).ok_or_else(|| self.err(Some(node), path, "not in the DBC"))
            }
            _ => {
                let what = format!("expected one of {}, got {}", names.join(" "), show(node));
                Err(self.err(Some(node), path, &what))
            }
        }
    }
}

/// Resolves a scalar node: quoted and block scalars are texts; plain ones are
/// nothing, booleans (YAML 1.1's words too), numbers in the forms YAML 1.1 and 1.2
/// read alike, or texts.
fn scalar<'n>(node: &'n MarkedYaml<'_>) -> Scalar<'n> {
    let (text, style, tag) = match &node.data {
        YamlData::Representation(text, style, tag) => (text.as_ref(), *style, tag),
        YamlData::Sequence(_) => return Scalar::Other("a list"),
        YamlData::Mapping(_) => return Scalar::Other("a mapping"),
        YamlData::BadValue => return Scalar::Nothing,
        _ => return Scalar::Other("a tagged or unsupported node"),
    };
    if tag.is_some() {
        return Scalar::Other("a tagged scalar (YAML tags are not read here)");
    }
    if style != ScalarStyle::Plain {
        return Scalar::Text(text);
    }
    match text {
        "" | "~" | "null" | "Null" | "NULL" => Scalar::Nothing,
        "true" | "True" | "TRUE" | "yes" | "Yes" | "YES" | "on" | "On" | "ON" => Scalar::Bool(true),
        "false" | "False" | "FALSE" | "no" | "No" | "NO" | "off" | "Off" | "OFF" => {
            Scalar::Bool(false)
        }
        _ => match plain_number(text) {
            Some(v) => Scalar::Number(v),
            None => Scalar::Text(text),
        },
    }
}

/// `12`, `-3`, `0.5`, `1.`, `.5`, `1.5e+3`: numbers that PyYAML and YAML 1.2 read
/// alike. Not `010` (octal in YAML 1.1), `1e3` (a text in 1.1), `1_000` or `0x10`.
fn plain_number(s: &str) -> Option<f64> {
    let body = s.strip_prefix(['-', '+']).unwrap_or(s);
    let (mantissa, exp) = match body.find(['e', 'E']) {
        Some(i) => (&body[..i], Some(&body[i + 1..])),
        None => (body, None),
    };
    let (int, frac) = match mantissa.split_once('.') {
        Some((i, f)) => (i, Some(f)),
        None => (mantissa, None),
    };
    let digits = |d: &str| d.bytes().all(|b| b.is_ascii_digit());
    let ok_int = digits(int)
        && (frac.is_some() || (!int.is_empty() && (int == "0" || !int.starts_with('0'))));
    let ok_frac = frac.is_none_or(|f| digits(f) && !(int.is_empty() && f.is_empty()));
    // An exponent needs a dot and a sign in YAML 1.1, and no sign may precede `.5`.
    let ok_exp = exp.is_none_or(|e| {
        frac.is_some() && e.len() > 1 && e.starts_with(['-', '+']) && digits(&e[1..])
    });
    let ok_sign = !(int.is_empty() && body.len() != s.len());
    if ok_int && ok_frac && ok_exp && ok_sign {
        s.parse().ok()
    } else {
        None
    }
}

/// A scalar for an error message, as the Python reader shows it.
fn show(node: &MarkedYaml<'_>) -> String {
    match scalar(node) {
        Scalar::Nothing => "nothing".into(),
        Scalar::Bool(b) => b.to_string(),
        Scalar::Number(v) => g(v),
        Scalar::Text(s) => format!("'{s}'"),
        Scalar::Other(what) => what.into(),
    }
}

/// A number in messages: `0.5`, `10`.
fn g(v: f64) -> String {
    format!("{v}")
}

pub mod sweep;

#[cfg(test)]
mod tests;
