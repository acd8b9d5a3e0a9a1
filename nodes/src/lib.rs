//! What the `tcu` and `plant` binaries share besides `dct-io`: the options every node
//! takes (interface, clock, events file, vehicle profile) and turning them into what
//! `dct_io::shell::serve` needs, with one-line errors.
#![forbid(unsafe_code)]

pub mod kernel_diag;
pub mod nvm;
pub mod test_fault;

use dct_io::lockstep::Participant;
use dct_io::shell::{Clock, EventSink};
use dct_vehicle::Vehicle;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The options of every node binary.
#[derive(clap::Args, Debug)]
pub struct NodeArgs {
    /// The bus: a SocketCAN interface (vcan0 for a virtual bus, can0 on a bench), or
    /// python-can's udp_multicast bus, which needs no kernel CAN:
    /// `udp_multicast` (python-can's default channel, the IPv6 group
    /// ff15:7079:7468:6f6e:6465:6d6f:6d63:6173), `udp_multicast:GROUP` (e.g.
    /// udp_multicast:239.74.163.2, python-can's IPv4 group), `udp_multicast:GROUP:PORT`
    /// or `udp_multicast:[IPv6]:PORT` (default port 43113). The group is python-can's
    /// `channel`; TTL/hop limit 1, so frames stay on the local network segment. A
    /// node does not receive its own frames, as on SocketCAN.
    //
    // The prefix is python-can's interface name, so the same words select the same
    // bus in both (`can.Bus(interface="udp_multicast", channel=GROUP)`), and ':' cannot
    // occur in a Linux interface name, so vcan0 and can0 mean what they meant.
    #[arg(long, default_value = "vcan0", value_name = "IFACE")]
    pub iface: String,
    /// Realtime: the wall clock. Lockstep: virtual time, advanced by the driver's
    /// SIM_Step frames (`dct-replay --clock lockstep`); nothing happens between steps.
    #[arg(long, value_enum, default_value_t = ClockArg::Realtime)]
    pub clock: ClockArg,
    /// Also append every event (link established or lost, DTC raised or healed, phase
    /// change, refused request, E2E drop) to FILE as JSON lines: `node`, `t` (node time
    /// [s]), `wall` (Unix time [s]), `event` and its fields. They are logged either way.
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Vehicle profile (TOML, the layout of vehicle/dct250.toml): gear ratios, final
    /// drives, clutches, kiss points. Give `tcu` and `plant` the same file; default: the
    /// compiled-in copy of that file.
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ClockArg {
    Realtime,
    Lockstep,
}

impl NodeArgs {
    pub fn clock(&self, who: Participant) -> Clock {
        dct_io::lockstep::clock(matches!(self.clock, ClockArg::Lockstep), who)
    }

    /// The events sink of node `name`; on error the message is printed and the exit
    /// code returned.
    pub fn events(&self, name: &str) -> Result<EventSink, ExitCode> {
        EventSink::new(name, self.events.as_deref()).map_err(|e| fail(name, &e))
    }

    /// The vehicle profile; on error the message is printed and the exit code returned.
    pub fn vehicle(&self, name: &str) -> Result<Vehicle, ExitCode> {
        load_vehicle(self.vehicle.as_deref()).map_err(|e| fail(name, &e))
    }
}

fn fail(name: &str, message: &str) -> ExitCode {
    eprintln!("{name}: {message}");
    ExitCode::from(2)
}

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
