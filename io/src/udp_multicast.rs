//! python-can's `udp_multicast` interface as a transport: every CAN frame is one UDP
//! datagram to a multicast group, a msgpack map with the fields of a python-can
//! `Message`. Processes on one host (or a LAN, with a larger TTL) form one bus
//! without any kernel CAN support, and python-can scripts join it with
//! `can.Bus(interface="udp_multicast", channel=GROUP)`.
//!
//! The wire format is python-can 4.x's `pack_message` (the same in 4.0 to 4.6): a map
//! of 11 entries in this order, `timestamp` (float 64), `arbitration_id` (int),
//! `is_extended_id`, `is_remote_frame`, `is_error_frame` (bool), `channel` (nil here),
//! `dlc` (int), `data` (bin), `is_fd`, `bitrate_switch`, `error_state_indicator`
//! (bool). Receivers take the time of arrival, not the sender's `timestamp`.
//!
//! Own frames: python-can leaves `IP_MULTICAST_LOOP` on and sends from its receiving
//! socket, so a python-can bus reads back what it sent. SocketCAN does not give a
//! socket its own frames, and the nodes are written for that, so this transport
//! sends from a second socket with its own (ephemeral) port and drops datagrams
//! whose source is that socket's address.
use crate::{BusError, Frame, Transport};
use embedded_can::{ExtendedId, Id, StandardId};
use rmpv::Value;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::time::Duration;

/// python-can's `UdpMulticastBus.DEFAULT_GROUP_IPv4`.
pub const DEFAULT_GROUP_V4: Ipv4Addr = Ipv4Addr::new(239, 74, 163, 2);
/// python-can's `UdpMulticastBus.DEFAULT_GROUP_IPv6`, its default channel.
pub const DEFAULT_GROUP_V6: Ipv6Addr = Ipv6Addr::new(
    0xff15, 0x7079, 0x7468, 0x6f6e, 0x6465, 0x6d6f, 0x6d63, 0x6173,
);
/// python-can's default port.
pub const DEFAULT_PORT: u16 = 43113;
/// python-can's receive buffer: a longer datagram is cut there and cannot be
/// unpacked by a python-can receiver, so this transport drops it as malformed too.
pub const MAX_DATAGRAM: usize = 4096;
/// The `--iface` prefix, python-can's name of the interface.
pub const PREFIX: &str = "udp_multicast";

/// A multicast group and port: one bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Endpoint {
    pub group: IpAddr,
    pub port: u16,
    /// IPv4 TTL or IPv6 hop limit; 1 keeps the frames on the local network segment
    /// (and, on a host whose multicast route is loopback, on the host).
    pub hops: u32,
}

impl Endpoint {
    /// Parses an `--iface` value. `None` if it is not `udp_multicast[:...]` (then it
    /// is a SocketCAN interface name: Linux forbids ':' in those, and no real
    /// interface is called `udp_multicast`).
    ///
    /// `udp_multicast` is python-can's default channel (the IPv6 group), so that a
    /// script that opens `can.Bus(interface="udp_multicast")` without a channel is
    /// on the same bus; `udp_multicast:239.74.163.2` or `udp_multicast:ff15::1` name
    /// a group, `udp_multicast:239.74.163.2:43114` or `udp_multicast:[ff15::1]:43114`
    /// also a port (python-can's `port=`).
    pub fn from_iface(iface: &str) -> Option<Result<Endpoint, String>> {
        let rest = iface.strip_prefix(PREFIX)?;
        let endpoint = |group: IpAddr, port: u16| Endpoint {
            group,
            port,
            hops: 1,
        };
        if rest.is_empty() {
            return Some(Ok(endpoint(IpAddr::V6(DEFAULT_GROUP_V6), DEFAULT_PORT)));
        }
        let spec = rest.strip_prefix(':')?;
        let parsed = if let Ok(group) = spec.parse::<IpAddr>() {
            Ok(endpoint(group, DEFAULT_PORT))
        } else if let Ok(addr) = spec.parse::<SocketAddr>() {
            Ok(endpoint(addr.ip(), addr.port()))
        } else if let Some(Ok(v6)) = spec
            .strip_prefix('[')
            .and_then(|s| s.strip_suffix(']'))
            .map(str::parse::<Ipv6Addr>)
        {
            Ok(endpoint(IpAddr::V6(v6), DEFAULT_PORT))
        } else {
            Err(format!(
                "bad --iface '{iface}': expected udp_multicast, udp_multicast:GROUP or udp_multicast:GROUP:PORT (IPv6 with a port in brackets: udp_multicast:[ff15::1]:43113)"
            ))
        };
        Some(parsed.and_then(|e| {
            if !e.group.is_multicast() {
                Err(format!(
                    "bad --iface '{iface}': {} is not a multicast address (224.0.0.0/4 or ff00::/8)",
                    e.group
                ))
            } else if e.port == 0 {
                Err(format!("bad --iface '{iface}': port 0"))
            } else {
                Ok(e)
            }
        }))
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.group {
            IpAddr::V4(g) => write!(f, "{PREFIX}:{g}:{}", self.port),
            IpAddr::V6(g) => write!(f, "{PREFIX}:[{g}]:{}", self.port),
        }
    }
}

/// What a datagram carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unpacked {
    /// A classic CAN data or remote frame.
    Frame(Frame),
    /// An error frame: not a frame of the matrix (dropped, as SocketCAN's are).
    ErrorFrame,
    /// A CAN FD frame: the nodes speak classic CAN (dropped, as python-can does with
    /// `fd=False`).
    Fd,
}

/// Packs `frame` as python-can's `pack_message` does, with `timestamp` in seconds.
pub fn pack(frame: &Frame, timestamp: f64) -> Vec<u8> {
    use embedded_can::Frame as _;
    let remote = frame.is_remote_frame();
    let field = |k: &str, v: Value| (Value::from(k), v);
    let map = Value::Map(vec![
        field("timestamp", Value::F64(timestamp)),
        field("arbitration_id", Value::from(frame.raw_id())),
        field("is_extended_id", Value::Boolean(frame.is_extended())),
        field("is_remote_frame", Value::Boolean(remote)),
        field("is_error_frame", Value::Boolean(false)),
        field("channel", Value::Nil),
        field("dlc", Value::from(frame.dlc() as u64)),
        field("data", Value::Binary(frame.data().to_vec())),
        field("is_fd", Value::Boolean(false)),
        field("bitrate_switch", Value::Boolean(false)),
        field("error_state_indicator", Value::Boolean(false)),
    ]);
    let mut out = Vec::with_capacity(160);
    // Writing to a Vec cannot fail.
    let _ = rmpv::encode::write_value(&mut out, &map);
    out
}

/// The fields of a datagram, with python-can `Message`'s defaults for missing ones.
struct Fields {
    timestamp: f64,
    id: u64,
    extended: bool,
    remote: bool,
    error: bool,
    dlc: Option<u64>,
    data: Vec<u8>,
    fd: bool,
    brs: bool,
    esi: bool,
}

fn boolean(key: &str, v: &Value) -> Result<bool, String> {
    v.as_bool().ok_or_else(|| format!("{key} is not a bool"))
}

fn fields(datagram: &[u8]) -> Result<Fields, String> {
    let mut rd = datagram;
    // A valid datagram is a map of scalars, which rmpv counts as 5 levels (value,
    // map, value, str, bytes); the limit keeps a hostile datagram of nested arrays
    // from recursing deep.
    let value = rmpv::decode::read_value_with_max_depth(&mut rd, 6)
        .map_err(|e| format!("not msgpack: {e}"))?;
    if !rd.is_empty() {
        return Err(format!("{} bytes after the msgpack map", rd.len()));
    }
    let Value::Map(entries) = value else {
        return Err("not a msgpack map".into());
    };
    let mut f = Fields {
        timestamp: 0.0,
        id: 0,
        extended: true,
        remote: false,
        error: false,
        dlc: None,
        data: Vec::new(),
        fd: false,
        brs: false,
        esi: false,
    };
    for (k, v) in &entries {
        let Some(key) = k.as_str() else {
            return Err("a key is not a string".into());
        };
        match key {
            "timestamp" => {
                f.timestamp = v
                    .as_f64()
                    .or_else(|| v.as_i64().map(|i| i as f64))
                    .or_else(|| v.as_u64().map(|u| u as f64))
                    .ok_or("timestamp is not a number")?
            }
            "arbitration_id" => f.id = v.as_u64().ok_or("arbitration_id is not an unsigned int")?,
            "is_extended_id" => f.extended = boolean(key, v)?,
            "is_remote_frame" => f.remote = boolean(key, v)?,
            "is_error_frame" => f.error = boolean(key, v)?,
            "dlc" => {
                f.dlc = match v {
                    Value::Nil => None,
                    _ => Some(v.as_u64().ok_or("dlc is not an unsigned int")?),
                }
            }
            "data" => {
                f.data = match v {
                    Value::Nil => Vec::new(),
                    Value::Binary(b) => b.clone(),
                    _ => return Err("data is not bin".into()),
                }
            }
            "is_fd" => f.fd = boolean(key, v)?,
            "bitrate_switch" => f.brs = boolean(key, v)?,
            "error_state_indicator" => f.esi = boolean(key, v)?,
            // python-can's receivers ignore the sender's channel; keys of later
            // versions are skipped rather than rejected.
            _ => {}
        }
    }
    if f.remote {
        // python-can's Message drops a remote frame's data.
        f.data.clear();
    }
    Ok(f)
}

/// Unpacks a datagram as python-can's `unpack_message(..., check=True)` accepts it.
/// Unknown keys are ignored (python-can would reject them).
pub fn unpack(datagram: &[u8]) -> Result<Unpacked, String> {
    if datagram.len() > MAX_DATAGRAM {
        return Err(format!(
            "{} bytes, longer than python-can's {MAX_DATAGRAM}-byte buffer",
            datagram.len()
        ));
    }
    let f = fields(datagram)?;
    // The checks of python-can's Message._check, in its order.
    if !f.timestamp.is_finite() || f.timestamp < 0.0 {
        return Err(format!("timestamp {} is not a time", f.timestamp));
    }
    if f.remote && (f.error || f.fd) {
        return Err("a remote frame cannot also be an error or an FD frame".into());
    }
    let id = u32::try_from(f.id).ok();
    let id: Option<Id> = if f.extended {
        id.and_then(ExtendedId::new).map(Id::Extended)
    } else {
        id.and_then(|i| u16::try_from(i).ok())
            .and_then(StandardId::new)
            .map(Id::Standard)
    };
    let Some(id) = id else {
        return Err(format!(
            "arbitration_id {:#x} out of range (extended: {})",
            f.id, f.extended
        ));
    };
    let dlc = f.dlc.unwrap_or(f.data.len() as u64);
    if dlc > if f.fd { 64 } else { 8 } {
        return Err(format!("dlc {dlc} out of range"));
    }
    if !f.remote && dlc != f.data.len() as u64 {
        return Err(format!("dlc {dlc} but {} data bytes", f.data.len()));
    }
    if !f.fd && (f.brs || f.esi) {
        return Err("bitrate_switch or error_state_indicator without is_fd".into());
    }
    if f.fd {
        return Ok(Unpacked::Fd);
    }
    if f.error {
        return Ok(Unpacked::ErrorFrame);
    }
    let frame = if f.remote {
        <Frame as embedded_can::Frame>::new_remote(id, dlc as usize)
    } else {
        <Frame as embedded_can::Frame>::new(id, &f.data)
    };
    // Both are within 8 bytes here, so the constructors cannot refuse.
    frame
        .map(Unpacked::Frame)
        .ok_or_else(|| "not a classic CAN frame".into())
}

/// What the transport dropped, for the log line at exit.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct UdpStats {
    /// This transport's own datagrams, looped back by the kernel.
    pub own: u64,
    /// Datagrams that are not a valid python-can message.
    pub malformed: u64,
    pub error_frames: u64,
    pub fd_frames: u64,
}

/// A bus on one multicast group and port.
pub struct UdpMulticastTransport {
    rx: tokio::net::UdpSocket,
    tx: tokio::net::UdpSocket,
    /// `tx`'s address, the source of this transport's own datagrams.
    own: SocketAddr,
    name: String,
    stats: UdpStats,
    last_malformed_log: Option<std::time::Instant>,
    buf: Vec<u8>,
}

fn io_error(what: &str, endpoint: &Endpoint, e: std::io::Error) -> BusError {
    // ENODEV from the join, ENETUNREACH from the connect: no route to the group.
    let no_route =
        e.raw_os_error() == Some(19) || e.kind() == std::io::ErrorKind::NetworkUnreachable;
    let hint = match (no_route, endpoint.group) {
        (false, _) => "",
        (true, IpAddr::V4(_)) => " (no multicast route: is a network up? on a host with loopback only: ip route add 224.0.0.0/4 dev lo)",
        (true, IpAddr::V6(_)) => " (no IPv6 multicast route: is a network up? or try the IPv4 group, udp_multicast:239.74.163.2)",
    };
    BusError::Interface(format!("{endpoint}: cannot {what}: {e}{hint}"))
}

/// The receiving socket: bound to the group and port, shared with every other
/// member on the host (python-can sets SO_REUSEADDR and SO_REUSEPORT the same way).
fn rx_socket(ep: &Endpoint) -> Result<std::net::UdpSocket, BusError> {
    use socket2::{Domain, Protocol, Socket, Type};
    let err = |what: &'static str| move |e| io_error(what, ep, e);
    let domain = if ep.group.is_ipv4() {
        Domain::IPV4
    } else {
        Domain::IPV6
    };
    let s = Socket::new(domain, Type::DGRAM, Some(Protocol::UDP)).map_err(err("open a socket"))?;
    s.set_reuse_address(true).map_err(err("set SO_REUSEADDR"))?;
    s.set_reuse_port(true).map_err(err("set SO_REUSEPORT"))?;
    // Bound to the group, not to any address as python-can is, so that other groups
    // on the same port (other buses) are not mixed in.
    s.bind(&SocketAddr::new(ep.group, ep.port).into())
        .map_err(err("bind"))?;
    match ep.group {
        IpAddr::V4(g) => s.join_multicast_v4(&g, &Ipv4Addr::UNSPECIFIED),
        IpAddr::V6(g) => s.join_multicast_v6(&g, 0),
    }
    .map_err(err("join the group"))?;
    s.set_nonblocking(true).map_err(err("set non-blocking"))?;
    Ok(s.into())
}

/// The sending socket: its own ephemeral port, connected to the group so that its
/// local address is the source the kernel puts on its datagrams.
fn tx_socket(ep: &Endpoint) -> Result<std::net::UdpSocket, BusError> {
    use socket2::{Domain, Protocol, Socket, Type};
    let err = |what: &'static str| move |e| io_error(what, ep, e);
    let (domain, any) = match ep.group {
        IpAddr::V4(_) => (Domain::IPV4, IpAddr::V4(Ipv4Addr::UNSPECIFIED)),
        IpAddr::V6(_) => (Domain::IPV6, IpAddr::V6(Ipv6Addr::UNSPECIFIED)),
    };
    let s = Socket::new(domain, Type::DGRAM, Some(Protocol::UDP)).map_err(err("open a socket"))?;
    match ep.group {
        IpAddr::V4(_) => {
            s.set_multicast_ttl_v4(ep.hops)
                .map_err(err("set the TTL"))?;
            // Loopback on: the other members on this host must hear us.
            s.set_multicast_loop_v4(true)
                .map_err(err("set IP_MULTICAST_LOOP"))?;
        }
        IpAddr::V6(_) => {
            s.set_multicast_hops_v6(ep.hops)
                .map_err(err("set the hop limit"))?;
            s.set_multicast_loop_v6(true)
                .map_err(err("set IPV6_MULTICAST_LOOP"))?;
        }
    }
    s.bind(&SocketAddr::new(any, 0).into())
        .map_err(err("bind"))?;
    s.connect(&SocketAddr::new(ep.group, ep.port).into())
        .map_err(err("connect to the group"))?;
    s.set_nonblocking(true).map_err(err("set non-blocking"))?;
    Ok(s.into())
}

impl UdpMulticastTransport {
    /// Joins the group of `endpoint` (needs a tokio runtime).
    pub fn open(endpoint: &Endpoint) -> Result<Self, BusError> {
        let wrap = |s, what: &str| {
            tokio::net::UdpSocket::from_std(s).map_err(|e| io_error(what, endpoint, e))
        };
        let rx = wrap(rx_socket(endpoint)?, "register the socket")?;
        let tx = wrap(tx_socket(endpoint)?, "register the socket")?;
        let own = tx
            .local_addr()
            .map_err(|e| io_error("read the local address", endpoint, e))?;
        Ok(UdpMulticastTransport {
            rx,
            tx,
            own,
            name: endpoint.to_string(),
            stats: UdpStats::default(),
            last_malformed_log: None,
            buf: vec![0; MAX_DATAGRAM + 1],
        })
    }

    pub fn stats(&self) -> UdpStats {
        self.stats
    }

    /// The source address of this transport's datagrams.
    pub fn local_addr(&self) -> SocketAddr {
        self.own
    }

    fn malformed(&mut self, from: SocketAddr, why: &str) {
        self.stats.malformed += 1;
        let now = std::time::Instant::now();
        if self
            .last_malformed_log
            .is_none_or(|t| now - t > Duration::from_secs(1))
        {
            tracing::warn!(
                iface = %self.name,
                %from,
                malformed = self.stats.malformed,
                "dropped a malformed datagram: {why} (further ones within 1 s are not logged)"
            );
            self.last_malformed_log = Some(now);
        }
    }
}

impl Transport for UdpMulticastTransport {
    async fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let datagram = pack(frame, now);
        self.tx
            .send(&datagram)
            .await
            .map(|_| ())
            .map_err(|source| BusError::Io {
                iface: self.name.clone(),
                source,
            })
    }

    async fn recv(&mut self) -> Result<Frame, BusError> {
        loop {
            // Cancel-safe: nothing is kept across this await.
            let (n, from) =
                self.rx
                    .recv_from(&mut self.buf)
                    .await
                    .map_err(|source| BusError::Io {
                        iface: self.name.clone(),
                        source,
                    })?;
            if from == self.own {
                self.stats.own += 1;
                continue;
            }
            match unpack(&self.buf[..n]) {
                Ok(Unpacked::Frame(f)) => return Ok(f),
                Ok(Unpacked::ErrorFrame) => {
                    self.stats.error_frames += 1;
                    tracing::debug!(iface = %self.name, %from, "dropped an error frame");
                }
                Ok(Unpacked::Fd) => {
                    self.stats.fd_frames += 1;
                    tracing::debug!(iface = %self.name, %from, "dropped a CAN FD frame");
                }
                Err(why) => self.malformed(from, &why),
            }
        }
    }

    fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::Frame as _;

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("test vector is hex"))
            .collect()
    }

    fn std(id: u16, data: &[u8]) -> Frame {
        Frame::standard(id, data).expect("valid test frame")
    }

    fn ext(id: u32, data: &[u8]) -> Frame {
        Frame::new(ExtendedId::new(id).expect("valid test id"), data).expect("valid test frame")
    }

    // Made once with python-can 4.6.1 (msgpack 1.2.4; 1.1.2 makes the same bytes):
    // can.interfaces.udp_multicast.utils.pack_message(can.Message(timestamp=T,
    // arbitration_id=ID, is_extended_id=X, data=D, ...)).hex(), the arguments in
    // each comment. The common tail `a569735f6664c2...` is is_fd, bitrate_switch and
    // error_state_indicator, all False.
    const TAIL: &str = "a569735f6664c2ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";
    // T=0.0, ID=0x000, X=False, D=b""
    const STD_0: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f696400ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6300a464617461c400";
    // T=1766344512.25, ID=0x7FF, X=False, D=bytes(range(0x11, 0x19))
    const STD_8: &str = "8ba974696d657374616d70cb41da5211d0100000ae6172626974726174696f6e5f6964cd07ffae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6308a464617461c4081112131415161718";
    // T=12.5, ID=0x100, X=False, D=b"\x01\x02\x03"
    const STD_3: &str = "8ba974696d657374616d70cb4029000000000000ae6172626974726174696f6e5f6964cd0100ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6303a464617461c403010203";
    // T=0.0, ID=200, X=False, D=b"\xaa\x55" (200 is msgpack's uint 8)
    const STD_200: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964ccc8ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6302a464617461c402aa55";
    // T=0.0, ID=0x1FFFFFFF, X=True, D=b"\xde\xad\xbe\xef\x00"
    const EXT_5: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964ce1fffffffae69735f657874656e6465645f6964c3af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6305a464617461c405deadbeef00";
    // T=0.0, ID=0x7F, X=True, D=b"\xff" (an extended ID as msgpack's positive fixint)
    const EXT_7F: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f69647fae69735f657874656e6465645f6964c3af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6301a464617461c401ff";
    // T=0.0, ID=0x123, X=False, is_remote_frame=True, dlc=4 (data: empty bin)
    const REMOTE_4: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964cd0123ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c3ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6304a464617461c400";
    // T=0.0, ID=4, X=True (the default), is_error_frame=True, dlc=8, D=bytes(8)
    const ERROR: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f696404ae69735f657874656e6465645f6964c3af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c3a76368616e6e656cc0a3646c6308a464617461c4080000000000000000a569735f6664c2ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";
    // T=0.0, ID=0x321, X=False, is_fd=True, bitrate_switch=True, D=bytes(12)
    const FD_12: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964cd0321ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c630ca464617461c40c000000000000000000000000a569735f6664c3ae626974726174655f737769746368c3b56572726f725f73746174655f696e64696361746f72c2";
    // T=0.0, ID=0x10, X=False, channel="239.74.163.2", D=b"\x01"
    const CHANNEL: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f696410ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cac3233392e37342e3136332e32a3646c6301a464617461c40101a569735f6664c2ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";

    fn cases() -> Vec<(&'static str, f64, Frame)> {
        vec![
            (STD_0, 0.0, std(0x000, &[])),
            (
                STD_8,
                1766344512.25,
                std(0x7FF, &[0x11, 0x12, 0x13, 0x14, 0x15, 0x16, 0x17, 0x18]),
            ),
            (STD_3, 12.5, std(0x100, &[1, 2, 3])),
            (STD_200, 0.0, std(200, &[0xAA, 0x55])),
            (
                EXT_5,
                0.0,
                ext(0x1FFF_FFFF, &[0xDE, 0xAD, 0xBE, 0xEF, 0x00]),
            ),
            (EXT_7F, 0.0, ext(0x7F, &[0xFF])),
            (
                REMOTE_4,
                0.0,
                Frame::new_remote(StandardId::new(0x123).expect("valid id"), 4).expect("dlc 4"),
            ),
        ]
    }

    #[test]
    fn packs_byte_for_byte_as_python_can() {
        for (py, t, frame) in cases() {
            assert_eq!(pack(&frame, t), hex(&format!("{py}{TAIL}")), "{frame:?}");
        }
    }

    #[test]
    fn unpacks_what_python_can_packs() {
        for (py, _, frame) in cases() {
            assert_eq!(
                unpack(&hex(&format!("{py}{TAIL}"))),
                Ok(Unpacked::Frame(frame))
            );
        }
        assert_eq!(unpack(&hex(CHANNEL)), Ok(Unpacked::Frame(std(0x10, &[1]))));
        assert_eq!(unpack(&hex(ERROR)), Ok(Unpacked::ErrorFrame));
        assert_eq!(unpack(&hex(FD_12)), Ok(Unpacked::Fd));
        // The remote frame keeps its DLC and carries no data.
        let Ok(Unpacked::Frame(r)) = unpack(&hex(&format!("{REMOTE_4}{TAIL}"))) else {
            panic!("remote frame not unpacked");
        };
        assert_eq!((r.is_remote_frame(), r.dlc(), r.data().len()), (true, 4, 0));
    }

    #[test]
    fn an_8_byte_frame_is_a_162_byte_datagram() {
        // Map header 1, the 11 keys 131, their values 30 (10 of them the data).
        assert_eq!(pack(&std(0x7FF, &[0; 8]), 1.0).len(), 162);
        assert_eq!(hex(&format!("{STD_8}{TAIL}")).len(), 162);
    }

    /// Replaces the bytes `from` (once, it must occur) in a python-can vector.
    fn edit(py: &str, from: &str, to: &str) -> Vec<u8> {
        let s = format!("{py}{TAIL}");
        assert_eq!(s.matches(from).count(), 1, "{from} in the vector");
        hex(&s.replacen(from, to, 1))
    }

    #[test]
    fn rejects_what_python_can_rejects_and_never_panics() {
        let good = hex(&format!("{STD_8}{TAIL}"));
        // Every truncation of a valid datagram.
        for n in 0..good.len() {
            assert!(unpack(&good[..n]).is_err(), "prefix of {n} bytes");
        }
        let mut trailing = good.clone();
        trailing.push(0xC0);
        let bad: Vec<(&str, Vec<u8>)> = vec![
            ("trailing byte", trailing),
            ("not a map", hex("93010203")),
            ("4097 bytes", vec![0xC0; MAX_DATAGRAM + 1]),
            ("nested array", hex("8100919191919190")),
            // dlc 7 with 8 data bytes
            ("dlc mismatch", edit(STD_8, "a3646c6308", "a3646c6307")),
            // dlc 9 (classic)
            ("dlc 9", edit(STD_0, "a3646c6300", "a3646c6309")),
            // standard ID 0x800
            ("std id 0x800", edit(STD_8, "cd07ff", "cd0800")),
            // extended ID 0x20000000
            ("ext id 2^29", edit(EXT_5, "ce1fffffff", "ce20000000")),
            // negative ID (msgpack negative fixint -1)
            ("negative id", edit(STD_0, "5f696400", "5f6964ff")),
            // timestamp NaN
            (
                "nan timestamp",
                edit(STD_0, "cb0000000000000000", "cb7ff8000000000000"),
            ),
            // timestamp -1.0
            (
                "negative timestamp",
                edit(STD_0, "cb0000000000000000", "cbbff0000000000000"),
            ),
            // data as str instead of bin
            ("data as str", edit(STD_3, "c403010203", "a3010203")),
            // is_extended_id as int 0 instead of False
            ("bool as int", edit(STD_0, "6964c2", "696400")),
            // remote and error frame
            (
                "remote+error",
                edit(REMOTE_4, "6672616d65c2a7", "6672616d65c3a7"),
            ),
        ];
        for (what, d) in bad {
            assert!(unpack(&d).is_err(), "{what} accepted");
        }
        // {"data": 3000 nested arrays}: refused at the depth limit, no deep recursion.
        let mut deep = hex("81a464617461");
        deep.extend(std::iter::repeat_n(0x91, 3000));
        deep.push(0x90);
        assert_eq!(
            unpack(&deep),
            Err("not msgpack: depth limit exceeded".into())
        );
        // bitrate_switch without is_fd
        let brs = hex(&format!("{STD_0}{}", TAIL.replacen("6368c2", "6368c3", 1)));
        assert!(unpack(&brs).is_err());
    }

    #[test]
    fn missing_keys_take_python_can_message_defaults() {
        // {"arbitration_id": 5, "data": b"\x01"}: is_extended_id defaults to True,
        // dlc to len(data).
        let d = hex("82ae6172626974726174696f6e5f696405a464617461c40101");
        assert_eq!(unpack(&d), Ok(Unpacked::Frame(ext(5, &[1]))));
        // An unknown key is skipped.
        let d = hex("83ae6172626974726174696f6e5f696405a464617461c40101a569735f7278c3");
        assert_eq!(unpack(&d), Ok(Unpacked::Frame(ext(5, &[1]))));
    }

    #[test]
    fn iface_syntax() {
        let v4 = |a, b, c, d| IpAddr::V4(Ipv4Addr::new(a, b, c, d));
        let ep = |s: &str| Endpoint::from_iface(s).map(|r| r.map(|e| (e.group, e.port, e.hops)));
        assert_eq!(ep("vcan0"), None);
        assert_eq!(ep("udp_multicastx"), None);
        assert_eq!(
            ep("udp_multicast"),
            Some(Ok((IpAddr::V6(DEFAULT_GROUP_V6), 43113, 1)))
        );
        assert_eq!(
            ep("udp_multicast:239.74.163.2"),
            Some(Ok((v4(239, 74, 163, 2), 43113, 1)))
        );
        assert_eq!(
            ep("udp_multicast:239.1.2.3:5000"),
            Some(Ok((v4(239, 1, 2, 3), 5000, 1)))
        );
        let ff15 = IpAddr::V6("ff15::1".parse().expect("literal"));
        assert_eq!(ep("udp_multicast:ff15::1"), Some(Ok((ff15, 43113, 1))));
        assert_eq!(ep("udp_multicast:[ff15::1]"), Some(Ok((ff15, 43113, 1))));
        assert_eq!(
            ep("udp_multicast:[ff15::1]:5000"),
            Some(Ok((ff15, 5000, 1)))
        );
        for bad in [
            "udp_multicast:",
            "udp_multicast:10.0.0.1",
            "udp_multicast:239.1.2.3:0",
            "udp_multicast:239.1.2.3:70000",
            "udp_multicast:fe80::1",
            "udp_multicast:vcan0",
        ] {
            assert!(matches!(ep(bad), Some(Err(_))), "{bad}");
        }
        let shown = Endpoint::from_iface("udp_multicast")
            .and_then(Result::ok)
            .map(|e| e.to_string());
        assert_eq!(
            shown.as_deref(),
            Some("udp_multicast:[ff15:7079:7468:6f6e:6465:6d6f:6d63:6173]:43113")
        );
    }
}
