use embedded_can::{ExtendedId, Id, StandardId};

/// A classic CAN frame (up to 8 data bytes), data or remote.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: Id,
    dlc: u8,
    data: [u8; 8],
    remote: bool,
}

impl Frame {
    /// Copies any `embedded_can::Frame` (a generated message, a socketcan frame).
    pub fn from_frame(f: &impl embedded_can::Frame) -> Frame {
        let dlc = f.dlc().min(8) as u8;
        let mut data = [0u8; 8];
        let src = f.data();
        let n = src.len().min(8);
        data[..n].copy_from_slice(&src[..n]);
        Frame {
            id: f.id(),
            dlc,
            data,
            remote: f.is_remote_frame(),
        }
    }

    /// A data frame with a standard identifier; `None` if `id` exceeds 11 bits or
    /// `data` exceeds 8 bytes.
    pub fn standard(id: u16, data: &[u8]) -> Option<Frame> {
        <Frame as embedded_can::Frame>::new(StandardId::new(id)?, data)
    }

    /// The identifier as a number (11 or 29 bits).
    pub fn raw_id(&self) -> u32 {
        match self.id {
            Id::Standard(s) => u32::from(s.as_raw()),
            Id::Extended(e) => e.as_raw(),
        }
    }

    /// The standard identifier, if it is one.
    pub fn standard_id(&self) -> Option<u16> {
        match self.id {
            Id::Standard(s) => Some(s.as_raw()),
            Id::Extended(_) => None,
        }
    }
}

impl embedded_can::Frame for Frame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        if data.len() > 8 {
            return None;
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Some(Frame {
            id: id.into(),
            dlc: data.len() as u8,
            data: d,
            remote: false,
        })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        if dlc > 8 {
            return None;
        }
        Some(Frame {
            id: id.into(),
            dlc: dlc as u8,
            data: [0; 8],
            remote: true,
        })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }

    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.dlc)]
        }
    }
}

impl core::fmt::Debug for Frame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&format_frame(self))
    }
}

/// `ID#DATA` as candump prints it (`123#DEADBEEF`, `12345678#00`, `123#R`).
pub fn format_frame(f: &Frame) -> String {
    let mut s = String::with_capacity(8 + 1 + 2 * 8);
    push_frame(&mut s, f);
    s
}

/// Appends [`format_frame`]'s text to `s`: a log writer's line buffer, with no allocation
/// per frame (a single-process run writes about a thousand frames per simulated second).
pub fn push_frame(s: &mut String, f: &Frame) {
    use embedded_can::Frame as _;
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let hex = |v: u32| HEX[(v & 0xF) as usize];
    // One buffer pushed at once (a push per character cost half a log line's time):
    // 8 ID digits, '#', 16 data digits.
    let mut buf = [0u8; 25];
    let mut n = 0;
    // candump's widths: 3 digits for a standard identifier (<= 0x7FF), 8 for an extended one.
    let digits = if f.is_extended() { 8 } else { 3 };
    let id = f.raw_id();
    for k in (0..digits).rev() {
        buf[n] = hex(id >> (4 * k));
        n += 1;
    }
    buf[n] = b'#';
    n += 1;
    if f.is_remote_frame() {
        buf[n] = b'R';
        n += 1;
    } else {
        for &b in f.data().iter().take(8) {
            buf[n] = hex(u32::from(b) >> 4);
            buf[n + 1] = hex(u32::from(b));
            n += 2;
        }
    }
    // Only ASCII hex digits, '#' and 'R' were written.
    s.push_str(std::str::from_utf8(&buf[..n]).unwrap_or_default());
}

/// An extended identifier, for frames of foreign traffic.
pub fn extended_id(raw: u32) -> Option<Id> {
    ExtendedId::new(raw).map(Id::Extended)
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::Frame as _;

    #[test]
    fn limits_are_enforced() {
        assert!(Frame::standard(0x800, &[]).is_none());
        assert!(Frame::standard(0x7ff, &[0; 9]).is_none());
        let f = Frame::standard(0x123, &[1, 2, 3]).unwrap();
        assert_eq!(
            (f.raw_id(), f.dlc(), f.data()),
            (0x123, 3, &[1u8, 2, 3][..])
        );
        let r = Frame::new_remote(StandardId::new(0x10).unwrap(), 4).unwrap();
        assert!(r.is_remote_frame());
        assert!(r.data().is_empty());
        assert_eq!(r.dlc(), 4);
    }
}
