//! Live marker input over UDP: one datagram per frame, in a small binary format any capture
//! bridge can write, and a `LiveSource` that hands over each frame newer than the last and
//! counts what it could not use (late: reordered or repeated; skipped; malformed), never failing on a bad
//! packet. `send_take` replays a recorded take in the same format (`markerskin stream`).
//! `LiveSteadier` makes each frame ready for the retarget with no look-ahead (`steady`).
//!
//! A frame, little-endian:
//!
//! | bytes | field |
//! | --- | --- |
//! | 4 | magic `MSK1` |
//! | 4 | frame number, u32 (increasing; a gap is frames dropped; frame 0 again, or a jump back of more than `RESTART_JUMP`, starts a new stream) |
//! | 8 | timestamp, f64 seconds |
//! | 2 | marker count n, u16 |
//! | n × (1 + len + 12) | label length u8, label UTF-8, x y z f32 in metres (NaN: missing) |

mod steady;

pub use steady::{LiveSteadier, SteadyFrame};

use crate::error::{Error, Result};
use crate::mocap::Take;
use glam::DVec3;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// The first bytes of every frame.
pub const MAGIC: &[u8; 4] = b"MSK1";
/// The largest datagram a frame may take (UDP's own limit, headers aside).
pub const MAX_PACKET: usize = 65_507;

/// One frame of labelled markers as sent.
#[derive(Clone, Debug, PartialEq)]
pub struct LivePacket {
    /// Frame number (increasing).
    pub frame: u32,
    /// Seconds since the start of the stream.
    pub time_s: f64,
    /// Each marker's label and position in metres (NaN where it was not seen).
    pub markers: Vec<(String, [f32; 3])>,
}

impl LivePacket {
    /// The datagram.
    pub fn encode(&self) -> Result<Vec<u8>> {
        let invalid = |m: String| Error::invalid("live packet", m);
        let count = u16::try_from(self.markers.len())
            .map_err(|_| invalid(format!("{} markers; at most 65535", self.markers.len())))?;
        let mut out = Vec::with_capacity(18 + self.markers.len() * 24);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&self.frame.to_le_bytes());
        out.extend_from_slice(&self.time_s.to_le_bytes());
        out.extend_from_slice(&count.to_le_bytes());
        for (label, p) in &self.markers {
            let len = u8::try_from(label.len())
                .map_err(|_| invalid(format!("label '{label}' is over 255 bytes")))?;
            out.push(len);
            out.extend_from_slice(label.as_bytes());
            for c in p {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        if out.len() > MAX_PACKET {
            return Err(invalid(format!(
                "{} bytes; one datagram holds {MAX_PACKET}",
                out.len()
            )));
        }
        Ok(out)
    }

    /// Reads a datagram; the error names the byte offset where it went wrong.
    pub fn decode(bytes: &[u8]) -> Result<LivePacket> {
        let mut at = 0usize;
        let mut take = |n: usize, what: &str| -> Result<&[u8]> {
            let got = bytes.get(at..at + n).ok_or_else(|| {
                Error::invalid_field(
                    "live packet",
                    what,
                    format!("ends at byte {} inside the {what}", bytes.len()),
                )
            })?;
            at += n;
            Ok(got)
        };
        if take(4, "magic")? != MAGIC {
            return Err(Error::invalid("live packet", "byte 0: not MSK1"));
        }
        let frame = u32::from_le_bytes(take(4, "frame number")?.try_into().unwrap_or_default());
        let time_s = f64::from_le_bytes(take(8, "timestamp")?.try_into().unwrap_or_default());
        let count = u16::from_le_bytes(take(2, "marker count")?.try_into().unwrap_or_default());
        let mut markers = Vec::with_capacity(count as usize);
        for m in 0..count {
            let len = take(1, "label length")?[0] as usize;
            let label = std::str::from_utf8(take(len, "label")?)
                .map_err(|_| {
                    Error::invalid_field(
                        "live packet",
                        format!("markers[{m}]"),
                        format!("marker {m}: label not UTF-8"),
                    )
                })?
                .to_string();
            let xyz = take(12, "position")?;
            let c =
                |i: usize| f32::from_le_bytes(xyz[i * 4..i * 4 + 4].try_into().unwrap_or_default());
            markers.push((label, [c(0), c(1), c(2)]));
        }
        if at != bytes.len() {
            return Err(Error::invalid(
                "live packet",
                format!("{} bytes past the last marker", bytes.len() - at),
            ));
        }
        let labels: Vec<String> = markers.iter().map(|(l, _)| l.clone()).collect();
        if let Some((label, a, b)) = crate::mocap::duplicate_label(&labels) {
            return Err(Error::invalid_field(
                "live packet",
                format!("markers[{b}]"),
                format!("'{label}' labels markers {a} and {b}"),
            ));
        }
        Ok(LivePacket {
            frame,
            time_s,
            markers,
        })
    }
}

/// What a `LiveSource` received and could not use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Frames handed over.
    pub delivered: u64,
    /// Frames that came after a newer one, or twice (reordered or repeated): not handed over.
    pub late: u64,
    /// Of `late`, frames whose number had been passed as dropped and that came after all
    /// (sent in order, delivered out of it); one older than the first frame handed over is
    /// only late, as it was never counted as dropped.
    pub reordered: u64,
    /// Frame numbers skipped between two handed over that have not come since (lost on the
    /// way, or never sent); one that comes late after all is `reordered` instead.
    pub dropped: u64,
    /// Datagrams that were not a frame.
    pub malformed: u64,
    /// Times the sender started numbering again (a replay or a capture bridge restarted).
    pub restarts: u64,
    /// Markers in the frames handed over whose labels the source does not expect.
    pub unknown: u64,
    /// Samples in the frames handed over farther than `FARTHEST_M` from the origin, or
    /// infinite: read as unseen.
    pub implausible: u64,
}

/// A sample farther than this from the capture volume's origin (metres) is no marker of a
/// face in it (a value in millimetres sent as metres, a sender's garbage): read as unseen.
pub const FARTHEST_M: f32 = 100.0;

/// A frame numbered this much below the last one handed over is a new stream, not a late
/// datagram: no network holds a datagram back for that many frames (at 120 Hz, over half a
/// minute).
pub const RESTART_JUMP: u32 = 4096;

/// Frame 0 after this frame number is a new stream (a sender numbering from 0 again); before
/// it, frame 0 may still be a datagram of the first frames arriving late.
pub const RESTART_AFTER: u32 = 16;

/// Frames back from the newest that a source remembers having received, to tell a reordered
/// frame from a repeated one (at 120 Hz, 8.5 s).
pub const REORDER_WINDOW: u32 = 1024;

/// How far `frame` comes after `last`, counting on past u32's end (serial numbers, RFC 1982):
/// negative for an older frame.
fn ahead(last: u32, frame: u32) -> i64 {
    i64::from(frame.wrapping_sub(last) as i32)
}

/// Whether `frame`, arriving after `last`, may begin a new stream (frame 0 well after the
/// start, or a jump back too far to be a late datagram). The frame after it confirms it.
fn restarts(last: u32, frame: u32) -> bool {
    let back = -ahead(last, frame);
    back > 0 && ((frame == 0 && last >= RESTART_AFTER) || back > i64::from(RESTART_JUMP))
}

/// One frame as a `LiveSource` hands it over: positions in the order of its labels.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveFrame {
    /// Frame number.
    pub frame: u32,
    /// Seconds since the start of the stream.
    pub time_s: f64,
    /// Per expected label, metres; NaN where the packet had no such marker or did not see it.
    pub positions: Vec<DVec3>,
    /// Labels in the packet that the source does not expect.
    pub unknown: usize,
}

/// Frames arriving on a UDP socket, for markers named `labels`.
pub struct LiveSource {
    socket: UdpSocket,
    labels: Vec<String>,
    last: Option<u32>,
    /// The first frame handed over since the stream (re)started: numbers before it were never
    /// counted as dropped.
    first: Option<u32>,
    /// Slot `frame % REORDER_WINDOW` holds the last frame number received there.
    arrived: Vec<u32>,
    /// A frame that looked like a new stream's first: the stream restarts when the next one
    /// follows it (one stale or duplicated datagram does not).
    restart: Option<LivePacket>,
    /// A frame received and kept for the next call (the one that confirmed a restart).
    held: Option<LivePacket>,
    stats: LiveStats,
    buf: Vec<u8>,
}

/// `udp://HOST:PORT` or `HOST:PORT` as a socket address.
pub fn udp_address(url: &str) -> Result<SocketAddr> {
    use std::net::ToSocketAddrs;
    let bare = url.strip_prefix("udp://").unwrap_or(url);
    bare.to_socket_addrs()
        .map_err(|e| Error::invalid("live address", format!("'{url}': {e}")))?
        .next()
        .ok_or_else(|| Error::invalid("live address", format!("'{url}' names no address")))
}

impl LiveSource {
    /// Listens on `url` (`udp://HOST:PORT`; port 0 picks one) for frames of `labels`.
    pub fn bind(url: &str, labels: Vec<String>) -> Result<LiveSource> {
        let addr = udp_address(url)?;
        let socket = UdpSocket::bind(addr).map_err(|e| Error::io(url, e))?;
        Ok(LiveSource {
            socket,
            labels,
            last: None,
            first: None,
            arrived: vec![u32::MAX; REORDER_WINDOW as usize],
            restart: None,
            held: None,
            stats: LiveStats::default(),
            buf: vec![0; MAX_PACKET],
        })
    }

    /// Where the source listens.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        self.socket
            .local_addr()
            .map_err(|e| Error::io("udp socket", e))
    }

    /// The labels the source reads frames for, in the order of `LiveFrame::positions`.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// What was received so far.
    pub fn stats(&self) -> LiveStats {
        self.stats
    }

    /// The next frame newer than the last handed over, waiting at most `timeout`; `None` when
    /// none came in time. Late, repeated and malformed datagrams are counted and skipped; a
    /// sender that starts numbering again is counted as a restart and followed from its first
    /// frame, once the frame after it confirms it (a stale or duplicated datagram alone does not).
    pub fn next_frame(&mut self, timeout: Duration) -> Result<Option<LiveFrame>> {
        let deadline = Instant::now() + timeout;
        loop {
            let packet = match self.held.take() {
                Some(p) => p,
                None => match self.receive(deadline)? {
                    Some(p) => p,
                    None => return Ok(None),
                },
            };
            if let Some(frame) = self.accept(packet) {
                return Ok(Some(frame));
            }
        }
    }

    /// The next datagram that decodes as a frame, before `deadline`; malformed ones counted.
    fn receive(&mut self, deadline: Instant) -> Result<Option<LivePacket>> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.socket
                .set_read_timeout(Some(left))
                .map_err(|e| Error::io("udp socket", e))?;
            let n = match self.socket.recv(&mut self.buf) {
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(None)
                }
                // A signal, or an ICMP error a sender's host reported for an earlier datagram:
                // nothing wrong with the socket itself.
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::Interrupted
                            | std::io::ErrorKind::ConnectionRefused
                            | std::io::ErrorKind::ConnectionReset
                    ) =>
                {
                    continue
                }
                Err(e) => return Err(Error::io("udp socket", e)),
            };
            match LivePacket::decode(&self.buf[..n]) {
                Ok(p) => return Ok(Some(p)),
                Err(_) => self.stats.malformed += 1,
            }
        }
    }

    /// `packet` as the next frame to hand over, or None (late, or a restart not yet confirmed).
    fn accept(&mut self, packet: LivePacket) -> Option<LiveFrame> {
        if let Some(candidate) = self.restart.take() {
            let follows =
                (1..=i64::from(RESTART_AFTER)).contains(&ahead(candidate.frame, packet.frame));
            if follows {
                // The candidate (counted late) began a new stream after all: it goes first,
                // this one after it.
                self.stats.late = self.stats.late.saturating_sub(1);
                self.stats.restarts += 1;
                self.last = None;
                self.first = None;
                self.arrived.fill(u32::MAX);
                self.held = Some(packet);
                return self.accept(candidate);
            }
        }
        if self.last.is_some_and(|l| restarts(l, packet.frame)) {
            self.stats.late += 1;
            self.restart = Some(packet);
            return None;
        }
        let slot = (packet.frame % REORDER_WINDOW) as usize;
        if let Some(l) = self.last.filter(|&l| ahead(l, packet.frame) <= 0) {
            self.stats.late += 1;
            let passed = self.first.is_some_and(|f| ahead(f, packet.frame) > 0);
            if passed
                && -ahead(l, packet.frame) < i64::from(REORDER_WINDOW)
                && self.arrived[slot] != packet.frame
            {
                // Its number was passed as dropped: it came after all.
                self.arrived[slot] = packet.frame;
                self.stats.reordered += 1;
                self.stats.dropped = self.stats.dropped.saturating_sub(1);
            }
            return None;
        }
        self.arrived[slot] = packet.frame;
        self.first = self.first.or(Some(packet.frame));
        if let Some(l) = self.last {
            self.stats.dropped += (ahead(l, packet.frame) - 1) as u64;
        }
        self.last = Some(packet.frame);
        self.stats.delivered += 1;
        let mut positions = vec![DVec3::NAN; self.labels.len()];
        let mut unknown = 0;
        for (label, p) in &packet.markers {
            match self.labels.iter().position(|l| l == label) {
                Some(i) => {
                    // NaN marks a marker unseen, as sent; an infinite or far-off one is
                    // read as unseen and counted.
                    let p = glam::Vec3::from(*p);
                    let infinite = p.to_array().iter().any(|v| v.is_infinite());
                    if infinite || (p.is_finite() && p.length() > FARTHEST_M) {
                        self.stats.implausible += 1;
                    } else {
                        positions[i] = p.as_dvec3();
                    }
                }
                None => unknown += 1,
            }
        }
        self.stats.unknown += unknown as u64;
        Some(LiveFrame {
            frame: packet.frame,
            time_s: packet.time_s,
            positions,
            unknown,
        })
    }
}

/// The slowest rate `send_take` keeps: a frame a day.
pub const MIN_RATE_HZ: f64 = 1.0 / 86_400.0;

/// Sends `frames` of `take` to `url` as live frames, `rate_hz` per second (the take's own
/// rate where `None`; 0 sends as fast as it can), numbered from 0. Returns the frames sent.
pub fn send_take(
    take: &Take,
    url: &str,
    frames: std::ops::Range<usize>,
    rate_hz: Option<f64>,
) -> Result<usize> {
    let addr = udp_address(url)?;
    let socket = UdpSocket::bind(if addr.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    })
    .map_err(|e| Error::io(url, e))?;
    let rate = rate_hz.unwrap_or(take.rate_hz);
    // Below a frame a day is a typo, and past f64's range a frame's wait is no duration.
    if !(rate.is_finite() && (rate == 0.0 || rate >= MIN_RATE_HZ)) {
        return Err(Error::invalid_field(
            "stream",
            "rate",
            format!(
                "rate {} Hz: frames per second must be 0 (as fast as possible) or at least one \
                 frame a day ({MIN_RATE_HZ:.3e})",
                if rate.abs() < 1e-3 || rate.abs() > 1e6 {
                    format!("{rate:e}")
                } else {
                    rate.to_string()
                }
            ),
        ));
    }
    let start = Instant::now();
    let frames = frames.start.min(take.frames())..frames.end.min(take.frames());
    for (k, f) in frames.clone().enumerate() {
        if rate > 0.0 {
            let due = Duration::from_secs_f64(k as f64 / rate);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let packet = LivePacket {
            frame: k as u32,
            time_s: f as f64 / take.rate_hz,
            markers: take
                .labels
                .iter()
                .enumerate()
                .map(|(m, l)| (l.clone(), take.position(f, m).map(|c| c as f32)))
                .collect(),
        };
        socket
            .send_to(&packet.encode()?, addr)
            .map_err(|e| Error::io(url, e))?;
    }
    Ok(frames.len())
}
