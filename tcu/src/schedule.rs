//! The shift schedule: up and down lines over throttle and vehicle speed, read from a
//! TOML file (`tcu/config/shift_schedule.toml` is built in as the default).
use serde::Deserialize;
use std::fmt;

/// Shift lines, each a vehicle speed [km/h] at 0 % and at 100 % throttle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// n -> n+1 for n = 1..5.
    pub up_kmh: [[f64; 2]; 5],
    /// n+1 -> n for n = 1..5.
    pub down_kmh: [[f64; 2]; 5],
}

/// Why a schedule file was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleError(pub String);

impl fmt::Display for ScheduleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScheduleError {}

/// The built-in schedule's text.
pub const BUILTIN: &str = include_str!("../config/shift_schedule.toml");

fn at(line: [f64; 2], throttle_frac: f64) -> f64 {
    let f = throttle_frac.clamp(0.0, 1.0);
    line[0] + f * (line[1] - line[0])
}

impl Schedule {
    /// Parses and checks a schedule: finite, non-negative speeds; every line rising
    /// (or flat) with throttle; each down line below its up line at 0 and at 100 %
    /// (so at every throttle: both are linear); the up lines rising with the gear.
    pub fn from_toml(text: &str) -> Result<Schedule, ScheduleError> {
        let s: Schedule = toml::from_str(text).map_err(|e| {
            // One line: "line N: what is wrong" (toml's own text spans several).
            let line = e
                .span()
                .map(|r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            let what = e.message().trim().to_string();
            ScheduleError(match line {
                Some(n) => format!("line {n}: {what}"),
                None => what,
            })
        })?;
        s.check()?;
        Ok(s)
    }

    /// The built-in schedule (`config/shift_schedule.toml`).
    pub fn builtin() -> Schedule {
        // The file is compiled in and checked by a unit test: it cannot fail here.
        Schedule::from_toml(BUILTIN).unwrap_or_else(|e| panic!("built-in shift schedule: {e}"))
    }

    fn check(&self) -> Result<(), ScheduleError> {
        let err = |m: String| Err(ScheduleError(m));
        for (name, lines) in [("up_kmh", &self.up_kmh), ("down_kmh", &self.down_kmh)] {
            for (n, l) in lines.iter().enumerate() {
                if !l.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    return err(format!(
                        "{name}[{n}]: speeds must be finite and >= 0, got {l:?}"
                    ));
                }
                if l[1] < l[0] {
                    return err(format!("{name}[{n}]: the speed at 100 % throttle ({}) is below the one at 0 % ({})", l[1], l[0]));
                }
            }
        }
        for n in 0..5 {
            let (u, d) = (self.up_kmh[n], self.down_kmh[n]);
            if d[0] >= u[0] || d[1] >= u[1] {
                return err(format!(
                    "down_kmh[{n}] ({}->{}) {d:?} must lie below up_kmh[{n}] ({}->{}) {u:?} (hysteresis)",
                    n + 2,
                    n + 1,
                    n + 1,
                    n + 2
                ));
            }
            if n > 0 && (u[0] <= self.up_kmh[n - 1][0] || u[1] <= self.up_kmh[n - 1][1]) {
                return err(format!("up_kmh[{n}] must lie above up_kmh[{}]", n - 1));
            }
        }
        Ok(())
    }

    /// Speed above which `gear` -> `gear` + 1 is due [km/h] (`gear` 1..=5).
    pub fn up_at(&self, gear: u8, throttle_frac: f64) -> Option<f64> {
        let i = usize::from(gear.checked_sub(1)?);
        self.up_kmh.get(i).map(|l| at(*l, throttle_frac))
    }

    /// Speed below which `gear` -> `gear` - 1 is due [km/h] (`gear` 2..=6).
    pub fn down_at(&self, gear: u8, throttle_frac: f64) -> Option<f64> {
        let i = usize::from(gear.checked_sub(2)?);
        self.down_kmh.get(i).map(|l| at(*l, throttle_frac))
    }
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule::builtin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_schedule_is_valid_and_has_hysteresis_at_every_throttle() {
        let s = Schedule::from_toml(BUILTIN).expect("valid");
        for g in 1..=5u8 {
            for k in 0..=10 {
                let f = f64::from(k) / 10.0;
                let (up, down) = (s.up_at(g, f).unwrap(), s.down_at(g + 1, f).unwrap());
                assert!(down + 2.0 < up, "gear {g} at {f}: down {down} up {up}");
            }
        }
        assert_eq!(s.up_at(1, 0.25), Some(22.5));
        assert_eq!(s.up_at(6, 0.5), None);
        assert_eq!(s.down_at(1, 0.5), None);
    }

    #[test]
    fn bad_schedules_are_refused_with_the_line_at_fault() {
        let swap = BUILTIN.replace("[12.0, 30.0]", "[16.0, 30.0]");
        let e = Schedule::from_toml(&swap).unwrap_err().0;
        assert!(e.contains("down_kmh[0]") && e.contains("hysteresis"), "{e}");
        let e = Schedule::from_toml("up_kmh = [[1.0, 2.0]]").unwrap_err().0;
        assert!(e.contains("up_kmh") || e.contains("length"), "{e}");
        let e = Schedule::from_toml(&format!("{BUILTIN}\nfoo = 1\n"))
            .unwrap_err()
            .0;
        assert!(e.contains("foo"), "{e}");
        let falling = BUILTIN.replace("[25.0, 75.0]", "[25.0, 20.0]");
        assert!(Schedule::from_toml(&falling).is_err());
    }
}
