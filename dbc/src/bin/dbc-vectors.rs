//! Prints test vectors of every DBC message as JSON lines, encoded by the generated
//! Rust code, so that `tests/test_dbc_crosscheck.py` can compare them with cantools.
//!
//! For each message, four frames set every signal to its minimum, its maximum, zero
//! (or the minimum when zero is out of range) and the middle of its range; E2E
//! messages get the counter of the case and a correct checksum.
use dct_dbc::{Messages, MESSAGES};
use embedded_can::{Id, StandardId};
use serde_json::{json, Map, Value};
use std::io::Write;

fn main() {
    let mut out = std::io::stdout().lock();
    for spec in MESSAGES {
        let Some(sid) = StandardId::new(spec.id) else {
            eprintln!("{}: id {:#x} is not a standard id", spec.name, spec.id);
            std::process::exit(1);
        };
        for (case, counter) in [("min", 0u8), ("max", 14), ("zero", 7), ("mid", 3)] {
            let zero = vec![0u8; spec.dlc as usize];
            let mut msg = match Messages::from_can_message(Id::Standard(sid), &zero) {
                Ok(m) => m,
                Err(e) => {
                    eprintln!("{}: cannot build: {e:?}", spec.name);
                    std::process::exit(1);
                }
            };
            for s in spec.signals {
                let target = match case {
                    "min" => s.min,
                    "max" => s.max,
                    "zero" if s.min <= 0.0 && 0.0 <= s.max => 0.0,
                    "zero" => s.min,
                    _ => (s.min + s.max) / 2.0,
                };
                let raw = s.raw_for(target).unwrap_or_default();
                msg.set_raw_by_name(s.name, raw);
            }
            msg.e2e_protect(counter);
            let mut raw = Map::new();
            let mut phys = Map::new();
            for s in spec.signals {
                let r = msg.raw_by_name(s.name).unwrap_or_default();
                raw.insert(s.name.into(), json!(r));
                phys.insert(s.name.into(), json!(s.physical(r)));
            }
            let data: String = msg.data().iter().map(|b| format!("{b:02x}")).collect();
            let line = json!({"message": spec.name, "case": case, "raw": Value::Object(raw), "physical": Value::Object(phys), "data": data});
            if writeln!(out, "{line}").is_err() {
                // The reader went away (for example `| head`): nothing left to do.
                return;
            }
        }
    }
}
