//! What the `tcu` and `plant` binaries share besides `dct-io`: reading the vehicle
//! profile they must agree on.
#![forbid(unsafe_code)]

use dct_vehicle::Vehicle;
use std::path::Path;

/// The vehicle profile from `path`, or the compiled-in one (`vehicle/dct250.toml`);
/// the error is one line naming the file.
pub fn load_vehicle(path: Option<&Path>) -> Result<Vehicle, String> {
    let Some(path) = path else {
        return Ok(Vehicle::builtin());
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read the vehicle profile {}: {e}", path.display()))?;
    Vehicle::from_toml(&text).map_err(|e| {
        let one_line = e.to_string().replace('\n', " ");
        format!("bad vehicle profile {}: {one_line}", path.display())
    })
}
