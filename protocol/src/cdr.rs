//! CDR encoding and decoding of the protocol messages.
//!
//! The layout is plain OMG CDR as ROS 2 uses it (XCDR1, "CDR_LE"):
//!
//! * a 4-byte encapsulation header `00 01 00 00` (little-endian CDR, no options);
//! * little-endian primitives, each aligned to its own size (8 for `f64`/`u64`), alignment
//!   counted from the first byte *after* the encapsulation header;
//! * a string is a `u32` length counting the NUL terminator, the UTF-8 bytes, then the NUL;
//! * a sequence is a `u32` element count, then the elements; a fixed array has no count.
//!
//! Encoding is infallible and never validates; decoding never panics, never allocates more than
//! the input can justify, and validates every value ([`DecodeError`]): floats must be finite,
//! lengths are capped ([`MAX_STRING_LEN`], [`MAX_SCAN_LEN`], [`MAX_POSES`],
//! [`MAX_TRANSFORMS`]), strings are UTF-8
//! without interior NUL, `nanosec` < 10⁹, `intensities` is empty or as long as `ranges`.
//! So a value that breaks these rules encodes fine but does not decode: peers reject it.

use crate::msg::{
    Clock, Covariance, Header, LaserScan, Observation, Odometry, Pose, PoseArray, TFMessage, Time,
    Transform, TransformStamped, Twist, TwistStamped,
};

/// The encapsulation header we write: CDR little-endian (`CDR_LE`), options 0.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Maximum length, in bytes without the NUL terminator, of a decoded string.
pub const MAX_STRING_LEN: usize = 256;

/// Maximum number of elements of a decoded `ranges` or `intensities` sequence.
pub const MAX_SCAN_LEN: usize = 65_536;

/// Maximum number of poses of a decoded `PoseArray`.
pub const MAX_POSES: usize = 4_096;

/// Maximum number of transforms of a decoded `TFMessage`.
pub const MAX_TRANSFORMS: usize = 4_096;

/// Maximum number of zero bytes accepted after the end of a message (padding to 4 bytes that
/// some ROS serializers append); any other trailing byte is [`DecodeError::TrailingBytes`].
pub const MAX_TRAILING_PADDING: usize = 3;

/// Why bytes could not be decoded into a message. Offsets count from the first byte of the
/// input (the encapsulation header included).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The input ends inside a field (or its alignment padding).
    #[error("truncated: {needed} byte(s) needed at offset {at}, past the end of the input")]
    Truncated {
        /// Bytes the field (or padding) needed.
        needed: usize,
        /// Offset at which they were needed.
        at: usize,
    },
    /// The encapsulation header is not little-endian plain CDR.
    #[error("bad encapsulation header {0:02x?} (expected 00 01 00 00: CDR little-endian)")]
    BadHeader([u8; 4]),
    /// A string or sequence declares more than its maximum.
    #[error("{what}: length {len} exceeds the maximum {max}")]
    TooLong {
        /// The field.
        what: &'static str,
        /// Declared length (bytes for strings, elements for sequences).
        len: usize,
        /// The maximum allowed.
        max: usize,
    },
    /// A string is not valid UTF-8.
    #[error("{field}: string is not valid UTF-8")]
    InvalidUtf8 {
        /// The field.
        field: &'static str,
    },
    /// A string has length 0 or does not end with a NUL byte.
    #[error("{field}: string is not NUL-terminated")]
    MissingNul {
        /// The field.
        field: &'static str,
    },
    /// A float is NaN or infinite.
    #[error("{field}: non-finite value")]
    NonFinite {
        /// The field (`[]` stands for any element of a sequence).
        field: &'static str,
    },
    /// Bytes remain after the message that are not up to [`MAX_TRAILING_PADDING`] zeros.
    #[error("{0} unexpected trailing byte(s) after the message")]
    TrailingBytes(usize),
    /// A value is decodable but not acceptable.
    #[error("{field}: {reason}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
}

/// A top-level protocol message with a CDR representation.
pub trait CdrMessage: Sized {
    /// Full ROS 2 type name, e.g. `geometry_msgs/msg/TwistStamped`.
    const TYPE_NAME: &'static str;

    /// Encodes `self` into `out`, replacing its contents (encapsulation header included).
    ///
    /// Reusing one buffer across calls avoids allocating once it has grown to size.
    fn encode_into(&self, out: &mut Vec<u8>);

    /// Encodes `self` into a new buffer (encapsulation header included).
    fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        self.encode_into(&mut out);
        out
    }

    /// Decodes and validates a whole message (encapsulation header included).
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError>;
}

// ---------------------------------------------------------------------------------------------
// Writer

struct Writer<'a> {
    out: &'a mut Vec<u8>,
    /// Index in `out` of the first byte after the encapsulation header.
    origin: usize,
}

impl Writer<'_> {
    #[inline]
    fn align(&mut self, n: usize) {
        let rel = self.out.len() - self.origin;
        let pad = (n - rel % n) % n;
        if pad > 0 {
            self.out.resize(self.out.len() + pad, 0);
        }
    }

    #[inline]
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    #[inline]
    fn i32(&mut self, v: i32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    #[inline]
    fn u64(&mut self, v: u64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    #[inline]
    fn f32(&mut self, v: f32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    fn len_u32(&mut self, len: usize) {
        debug_assert!(u32::try_from(len).is_ok(), "CDR length {len} overflows u32");
        self.u32(len as u32);
    }

    fn string(&mut self, s: &str) {
        self.len_u32(s.len() + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    fn f32_seq(&mut self, v: &[f32]) {
        self.len_u32(v.len());
        self.out.reserve(v.len() * 4);
        for x in v {
            self.out.extend_from_slice(&x.to_le_bytes());
        }
    }

    fn f64s(&mut self, v: &[f64]) {
        self.align(8);
        for x in v {
            self.out.extend_from_slice(&x.to_le_bytes());
        }
    }
}

fn write_time(w: &mut Writer, t: &Time) {
    w.i32(t.sec);
    w.u32(t.nanosec);
}

fn write_header(w: &mut Writer, h: &Header) {
    write_time(w, &h.stamp);
    w.string(&h.frame_id);
}

fn write_pose(w: &mut Writer, p: &Pose) {
    let (o, q) = (&p.position, &p.orientation);
    w.f64s(&[o.x, o.y, o.z, q.x, q.y, q.z, q.w]);
}

fn write_twist(w: &mut Writer, t: &Twist) {
    let (l, a) = (&t.linear, &t.angular);
    w.f64s(&[l.x, l.y, l.z, a.x, a.y, a.z]);
}

fn write_twist_stamped(w: &mut Writer, m: &TwistStamped) {
    write_header(w, &m.header);
    write_twist(w, &m.twist);
}

fn write_pose_array(w: &mut Writer, m: &PoseArray) {
    write_header(w, &m.header);
    w.len_u32(m.poses.len());
    for p in &m.poses {
        write_pose(w, p);
    }
}

fn write_laser_scan(w: &mut Writer, m: &LaserScan) {
    write_header(w, &m.header);
    for v in [
        m.angle_min,
        m.angle_max,
        m.angle_increment,
        m.time_increment,
        m.scan_time,
        m.range_min,
        m.range_max,
    ] {
        w.f32(v);
    }
    w.f32_seq(&m.ranges);
    w.f32_seq(&m.intensities);
}

fn write_odometry(w: &mut Writer, m: &Odometry) {
    write_header(w, &m.header);
    w.string(&m.child_frame_id);
    write_pose(w, &m.pose.pose);
    w.f64s(&m.pose.covariance);
    write_twist(w, &m.twist.twist);
    w.f64s(&m.twist.covariance);
}

fn write_transform_stamped(w: &mut Writer, m: &TransformStamped) {
    write_header(w, &m.header);
    w.string(&m.child_frame_id);
    let (t, q) = (&m.transform.translation, &m.transform.rotation);
    w.f64s(&[t.x, t.y, t.z, q.x, q.y, q.z, q.w]);
}

fn write_tf_message(w: &mut Writer, m: &TFMessage) {
    w.len_u32(m.transforms.len());
    for t in &m.transforms {
        write_transform_stamped(w, t);
    }
}

fn write_observation(w: &mut Writer, m: &Observation) {
    write_header(w, &m.header);
    w.u64(m.tick);
    w.u32(m.episode);
    w.out.push(u8::from(m.truncated));
    write_laser_scan(w, &m.scan);
    write_odometry(w, &m.odom);
    write_pose_array(w, &m.poses);
}

// Upper bounds of encoded sizes (body only), so `encode_into` reserves once.
const ALIGN_SLACK: usize = 7;

fn header_size(h: &Header) -> usize {
    8 + 4 + h.frame_id.len() + 1 + ALIGN_SLACK
}

fn twist_stamped_size(m: &TwistStamped) -> usize {
    header_size(&m.header) + 48 + ALIGN_SLACK
}

fn pose_array_size(m: &PoseArray) -> usize {
    header_size(&m.header) + 4 + 56 * m.poses.len() + ALIGN_SLACK
}

fn laser_scan_size(m: &LaserScan) -> usize {
    header_size(&m.header) + 7 * 4 + 8 + 4 * (m.ranges.len() + m.intensities.len()) + ALIGN_SLACK
}

fn odometry_size(m: &Odometry) -> usize {
    header_size(&m.header) + 4 + m.child_frame_id.len() + 1 + (7 + 36 + 6 + 36) * 8 + ALIGN_SLACK
}

fn transform_stamped_size(m: &TransformStamped) -> usize {
    header_size(&m.header) + 4 + m.child_frame_id.len() + 1 + 56 + ALIGN_SLACK
}

fn tf_message_size(m: &TFMessage) -> usize {
    4 + m
        .transforms
        .iter()
        .map(transform_stamped_size)
        .sum::<usize>()
}

fn observation_size(m: &Observation) -> usize {
    header_size(&m.header)
        + 8
        + 4
        + 1
        + ALIGN_SLACK
        + laser_scan_size(&m.scan)
        + odometry_size(&m.odom)
        + pose_array_size(&m.poses)
}

fn encode_with(out: &mut Vec<u8>, body_size: usize, f: impl FnOnce(&mut Writer)) {
    out.clear();
    out.reserve(ENCAPSULATION_CDR_LE.len() + body_size);
    out.extend_from_slice(&ENCAPSULATION_CDR_LE);
    let origin = out.len();
    f(&mut Writer { out, origin });
}

// ---------------------------------------------------------------------------------------------
// Reader

struct Reader<'a> {
    /// The body: everything after the encapsulation header.
    buf: &'a [u8],
    pos: usize,
}

/// Offset of the body in the whole input, for error offsets.
const BODY_OFFSET: usize = ENCAPSULATION_CDR_LE.len();

impl<'a> Reader<'a> {
    fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    fn truncated(&self, needed: usize) -> DecodeError {
        DecodeError::Truncated {
            needed,
            at: BODY_OFFSET + self.pos,
        }
    }

    #[inline]
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).ok_or_else(|| self.truncated(n))?;
        let s = self
            .buf
            .get(self.pos..end)
            .ok_or_else(|| self.truncated(n))?;
        self.pos = end;
        Ok(s)
    }

    #[inline]
    fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let a = self
            .buf
            .get(self.pos..)
            .and_then(|rest| rest.first_chunk::<N>())
            .ok_or_else(|| self.truncated(N))?;
        self.pos += N;
        Ok(*a)
    }

    #[inline]
    fn align(&mut self, n: usize) -> Result<(), DecodeError> {
        let pad = (n - self.pos % n) % n;
        self.take(pad).map(|_| ())
    }

    fn u32(&mut self) -> Result<u32, DecodeError> {
        self.align(4)?;
        self.array().map(u32::from_le_bytes)
    }

    fn i32(&mut self) -> Result<i32, DecodeError> {
        self.align(4)?;
        self.array().map(i32::from_le_bytes)
    }

    fn u64(&mut self) -> Result<u64, DecodeError> {
        self.align(8)?;
        self.array().map(u64::from_le_bytes)
    }

    /// A ROS `bool`: one byte, 0 or 1 (anything else is refused).
    fn bool(&mut self, field: &'static str) -> Result<bool, DecodeError> {
        match self.array::<1>()? {
            [0] => Ok(false),
            [1] => Ok(true),
            _ => Err(DecodeError::Invalid {
                field,
                reason: "a bool must be 0 or 1",
            }),
        }
    }

    fn f32(&mut self, field: &'static str) -> Result<f32, DecodeError> {
        self.align(4)?;
        finite32(f32::from_le_bytes(self.array()?), field)
    }

    /// `N` consecutive 8-aligned `f64`s, all finite (`names[i]` names element `i`, or all
    /// share `names[0]` if there is only one name).
    fn f64s<const N: usize>(&mut self, names: &[&'static str]) -> Result<[f64; N], DecodeError> {
        self.align(8)?;
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            let name = names.get(i).or(names.first()).copied().unwrap_or("?");
            *o = finite64(f64::from_le_bytes(self.array()?), name)?;
        }
        Ok(out)
    }

    fn string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let len = self.u32()? as usize;
        let Some(text_len) = len.checked_sub(1) else {
            return Err(DecodeError::MissingNul { field });
        };
        if text_len > MAX_STRING_LEN {
            return Err(DecodeError::TooLong {
                what: field,
                len: text_len,
                max: MAX_STRING_LEN,
            });
        }
        let bytes = self.take(len)?;
        let Some((&0, text)) = bytes.split_last() else {
            return Err(DecodeError::MissingNul { field });
        };
        if text.contains(&0) {
            return Err(DecodeError::Invalid {
                field,
                reason: "interior NUL in string",
            });
        }
        let text = std::str::from_utf8(text).map_err(|_| DecodeError::InvalidUtf8 { field })?;
        Ok(text.to_owned())
    }

    /// A sequence count, checked against `max` and against the bytes left (at `elem_size`
    /// bytes per element) before anything is allocated.
    fn seq_len(
        &mut self,
        what: &'static str,
        max: usize,
        elem_size: usize,
    ) -> Result<usize, DecodeError> {
        let n = self.u32()? as usize;
        if n > max {
            return Err(DecodeError::TooLong { what, len: n, max });
        }
        let bytes = n.saturating_mul(elem_size);
        if bytes > self.remaining() {
            return Err(self.truncated(bytes));
        }
        Ok(n)
    }

    fn f32_seq(&mut self, what: &'static str) -> Result<Vec<f32>, DecodeError> {
        let n = self.seq_len(what, MAX_SCAN_LEN, 4)?;
        let bytes = self.take(n * 4)?;
        let v: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if v.iter().all(|x| x.is_finite()) {
            Ok(v)
        } else {
            Err(DecodeError::NonFinite { field: what })
        }
    }
}

#[inline]
fn finite32(v: f32, field: &'static str) -> Result<f32, DecodeError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(DecodeError::NonFinite { field })
    }
}

#[inline]
fn finite64(v: f64, field: &'static str) -> Result<f64, DecodeError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(DecodeError::NonFinite { field })
    }
}

fn decode_with<T>(
    bytes: &[u8],
    f: impl FnOnce(&mut Reader) -> Result<T, DecodeError>,
) -> Result<T, DecodeError> {
    let Some((header, body)) = bytes.split_first_chunk::<4>() else {
        return Err(DecodeError::Truncated {
            needed: ENCAPSULATION_CDR_LE.len(),
            at: 0,
        });
    };
    // Little-endian plain CDR. The options' two low bits may carry a padding count
    // (XTypes 1.3 §7.4.3.5.3): tolerated, the trailing padding itself is checked below.
    if header[..3] != ENCAPSULATION_CDR_LE[..3] || header[3] & !0x03 != 0 {
        return Err(DecodeError::BadHeader(*header));
    }
    let mut r = Reader { buf: body, pos: 0 };
    let value = f(&mut r)?;
    let rest = body.get(r.pos..).unwrap_or_default();
    if rest.len() > MAX_TRAILING_PADDING || rest.iter().any(|&b| b != 0) {
        return Err(DecodeError::TrailingBytes(rest.len()));
    }
    Ok(value)
}

// ---------------------------------------------------------------------------------------------
// Field names: full paths from the top-level message, built at compile time, so errors say
// exactly which field was bad (`odom.twist.twist.angular.z`, `poses.poses[].position.x`).

struct HeaderNames {
    nanosec: &'static str,
    frame_id: &'static str,
}

macro_rules! header_names {
    ($p:literal) => {
        HeaderNames {
            nanosec: concat!($p, "header.stamp.nanosec"),
            frame_id: concat!($p, "header.frame_id"),
        }
    };
}

type PoseNames = [&'static str; 7];

macro_rules! pose_names {
    ($p:literal) => {
        pose_names!($p, "")
    };
    ($p:literal, $q:literal) => {
        [
            concat!($p, $q, "position.x"),
            concat!($p, $q, "position.y"),
            concat!($p, $q, "position.z"),
            concat!($p, $q, "orientation.x"),
            concat!($p, $q, "orientation.y"),
            concat!($p, $q, "orientation.z"),
            concat!($p, $q, "orientation.w"),
        ]
    };
}

type TwistNames = [&'static str; 6];

macro_rules! twist_names {
    ($p:literal) => {
        twist_names!($p, "")
    };
    ($p:literal, $q:literal) => {
        [
            concat!($p, $q, "linear.x"),
            concat!($p, $q, "linear.y"),
            concat!($p, $q, "linear.z"),
            concat!($p, $q, "angular.x"),
            concat!($p, $q, "angular.y"),
            concat!($p, $q, "angular.z"),
        ]
    };
}

struct ScanNames {
    header: HeaderNames,
    scalars: [&'static str; 7],
    ranges: &'static str,
    intensities: &'static str,
}

macro_rules! scan_names {
    ($p:literal) => {
        ScanNames {
            header: header_names!($p),
            scalars: [
                concat!($p, "angle_min"),
                concat!($p, "angle_max"),
                concat!($p, "angle_increment"),
                concat!($p, "time_increment"),
                concat!($p, "scan_time"),
                concat!($p, "range_min"),
                concat!($p, "range_max"),
            ],
            ranges: concat!($p, "ranges[]"),
            intensities: concat!($p, "intensities[]"),
        }
    };
}

struct OdomNames {
    header: HeaderNames,
    child_frame_id: &'static str,
    pose: PoseNames,
    pose_cov: &'static str,
    twist: TwistNames,
    twist_cov: &'static str,
}

macro_rules! odom_names {
    ($p:literal) => {
        OdomNames {
            header: header_names!($p),
            child_frame_id: concat!($p, "child_frame_id"),
            pose: pose_names!($p, "pose.pose."),
            pose_cov: concat!($p, "pose.covariance[]"),
            twist: twist_names!($p, "twist.twist."),
            twist_cov: concat!($p, "twist.covariance[]"),
        }
    };
}

struct PoseArrayNames {
    header: HeaderNames,
    poses: &'static str,
    pose: PoseNames,
}

macro_rules! pose_array_names {
    ($p:literal) => {
        PoseArrayNames {
            header: header_names!($p),
            poses: concat!($p, "poses"),
            pose: pose_names!($p, "poses[]."),
        }
    };
}

struct TransformStampedNames {
    header: HeaderNames,
    child_frame_id: &'static str,
    transform: [&'static str; 7],
}

macro_rules! transform_stamped_names {
    ($p:literal) => {
        TransformStampedNames {
            header: header_names!($p),
            child_frame_id: concat!($p, "child_frame_id"),
            transform: [
                concat!($p, "transform.translation.x"),
                concat!($p, "transform.translation.y"),
                concat!($p, "transform.translation.z"),
                concat!($p, "transform.rotation.x"),
                concat!($p, "transform.rotation.y"),
                concat!($p, "transform.rotation.z"),
                concat!($p, "transform.rotation.w"),
            ],
        }
    };
}

/// The fewest bytes a `TransformStamped` takes (empty strings, no padding), to bound a
/// `TFMessage`'s declared count by the bytes left.
const MIN_TRANSFORM_STAMPED_SIZE: usize = 8 + 5 + 5 + 56;

fn read_time(r: &mut Reader, nanosec_name: &'static str) -> Result<Time, DecodeError> {
    let sec = r.i32()?;
    let nanosec = r.u32()?;
    if nanosec >= Time::NANOS_PER_SEC {
        return Err(DecodeError::Invalid {
            field: nanosec_name,
            reason: "nanosec must be below 1 000 000 000",
        });
    }
    Ok(Time { sec, nanosec })
}

fn read_header(r: &mut Reader, n: &HeaderNames) -> Result<Header, DecodeError> {
    Ok(Header {
        stamp: read_time(r, n.nanosec)?,
        frame_id: r.string(n.frame_id)?,
    })
}

fn read_pose(r: &mut Reader, n: &PoseNames) -> Result<Pose, DecodeError> {
    let [px, py, pz, qx, qy, qz, qw] = r.f64s::<7>(n)?;
    Ok(Pose {
        position: crate::msg::Point {
            x: px,
            y: py,
            z: pz,
        },
        orientation: crate::msg::Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        },
    })
}

fn read_twist(r: &mut Reader, n: &TwistNames) -> Result<Twist, DecodeError> {
    let [lx, ly, lz, ax, ay, az] = r.f64s::<6>(n)?;
    Ok(Twist {
        linear: crate::msg::Vector3 {
            x: lx,
            y: ly,
            z: lz,
        },
        angular: crate::msg::Vector3 {
            x: ax,
            y: ay,
            z: az,
        },
    })
}

fn read_covariance(r: &mut Reader, name: &'static str) -> Result<Covariance, DecodeError> {
    r.f64s::<36>(&[name])
}

fn read_twist_stamped(r: &mut Reader) -> Result<TwistStamped, DecodeError> {
    Ok(TwistStamped {
        header: read_header(r, &header_names!(""))?,
        twist: read_twist(r, &twist_names!("twist."))?,
    })
}

fn read_pose_array(r: &mut Reader, n: &PoseArrayNames) -> Result<PoseArray, DecodeError> {
    let header = read_header(r, &n.header)?;
    let count = r.seq_len(n.poses, MAX_POSES, 56)?;
    let mut poses = Vec::with_capacity(count);
    for _ in 0..count {
        poses.push(read_pose(r, &n.pose)?);
    }
    Ok(PoseArray { header, poses })
}

fn read_laser_scan(r: &mut Reader, n: &ScanNames) -> Result<LaserScan, DecodeError> {
    let header = read_header(r, &n.header)?;
    let [a0, a1, a2, a3, a4, a5, a6] = &n.scalars;
    let (angle_min, angle_max, angle_increment) = (r.f32(a0)?, r.f32(a1)?, r.f32(a2)?);
    let (time_increment, scan_time) = (r.f32(a3)?, r.f32(a4)?);
    let (range_min, range_max) = (r.f32(a5)?, r.f32(a6)?);
    let ranges = r.f32_seq(n.ranges)?;
    let intensities = r.f32_seq(n.intensities)?;
    if !intensities.is_empty() && intensities.len() != ranges.len() {
        return Err(DecodeError::Invalid {
            field: n.intensities,
            reason: "intensities must be empty or as long as ranges",
        });
    }
    Ok(LaserScan {
        header,
        angle_min,
        angle_max,
        angle_increment,
        time_increment,
        scan_time,
        range_min,
        range_max,
        ranges,
        intensities,
    })
}

fn read_odometry(r: &mut Reader, n: &OdomNames) -> Result<Odometry, DecodeError> {
    let header = read_header(r, &n.header)?;
    let child_frame_id = r.string(n.child_frame_id)?;
    let pose = read_pose(r, &n.pose)?;
    let pose_cov = read_covariance(r, n.pose_cov)?;
    let twist = read_twist(r, &n.twist)?;
    let twist_cov = read_covariance(r, n.twist_cov)?;
    Ok(Odometry {
        header,
        child_frame_id,
        pose: crate::msg::PoseWithCovariance {
            pose,
            covariance: pose_cov,
        },
        twist: crate::msg::TwistWithCovariance {
            twist,
            covariance: twist_cov,
        },
    })
}

fn read_transform_stamped(
    r: &mut Reader,
    n: &TransformStampedNames,
) -> Result<TransformStamped, DecodeError> {
    let header = read_header(r, &n.header)?;
    let child_frame_id = r.string(n.child_frame_id)?;
    let [tx, ty, tz, qx, qy, qz, qw] = r.f64s::<7>(&n.transform)?;
    Ok(TransformStamped {
        header,
        child_frame_id,
        transform: Transform {
            translation: crate::msg::Vector3 {
                x: tx,
                y: ty,
                z: tz,
            },
            rotation: crate::msg::Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        },
    })
}

fn read_tf_message(r: &mut Reader) -> Result<TFMessage, DecodeError> {
    let names = transform_stamped_names!("transforms[].");
    let count = r.seq_len("transforms", MAX_TRANSFORMS, MIN_TRANSFORM_STAMPED_SIZE)?;
    let mut transforms = Vec::with_capacity(count);
    for _ in 0..count {
        transforms.push(read_transform_stamped(r, &names)?);
    }
    Ok(TFMessage { transforms })
}

fn read_observation(r: &mut Reader) -> Result<Observation, DecodeError> {
    Ok(Observation {
        header: read_header(r, &header_names!(""))?,
        tick: r.u64()?,
        episode: r.u32()?,
        truncated: r.bool("truncated")?,
        scan: read_laser_scan(r, &scan_names!("scan."))?,
        odom: read_odometry(r, &odom_names!("odom."))?,
        poses: read_pose_array(r, &pose_array_names!("poses."))?,
    })
}

// ---------------------------------------------------------------------------------------------
// The top-level messages

impl CdrMessage for TwistStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/TwistStamped";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, twist_stamped_size(self), |w| {
            write_twist_stamped(w, self)
        });
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, read_twist_stamped)
    }
}

/// `geometry_msgs/msg/Twist` on its own: what ROS 2 tools publish on `cmd_vel` (teleop, Nav2),
/// which `--ros2-agent` accepts beside Arena's `TwistStamped`.
impl CdrMessage for Twist {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Twist";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, 48 + ALIGN_SLACK, |w| write_twist(w, self));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, |r| read_twist(r, &twist_names!("")))
    }
}

impl CdrMessage for PoseArray {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseArray";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, pose_array_size(self), |w| write_pose_array(w, self));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, |r| read_pose_array(r, &pose_array_names!("")))
    }
}

impl CdrMessage for LaserScan {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/LaserScan";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, laser_scan_size(self), |w| write_laser_scan(w, self));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, |r| read_laser_scan(r, &scan_names!("")))
    }
}

impl CdrMessage for Odometry {
    const TYPE_NAME: &'static str = "nav_msgs/msg/Odometry";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, odometry_size(self), |w| write_odometry(w, self));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, |r| read_odometry(r, &odom_names!("")))
    }
}

impl CdrMessage for TransformStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/TransformStamped";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, transform_stamped_size(self), |w| {
            write_transform_stamped(w, self)
        });
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, |r| {
            read_transform_stamped(r, &transform_stamped_names!(""))
        })
    }
}

impl CdrMessage for TFMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, tf_message_size(self), |w| write_tf_message(w, self));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, read_tf_message)
    }
}

impl CdrMessage for Clock {
    const TYPE_NAME: &'static str = "rosgraph_msgs/msg/Clock";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, 8, |w| write_time(w, &self.clock));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, |r| {
            Ok(Clock {
                clock: read_time(r, "clock.nanosec")?,
            })
        })
    }
}

impl CdrMessage for Observation {
    const TYPE_NAME: &'static str = "arena_msgs/msg/Observation";

    fn encode_into(&self, out: &mut Vec<u8>) {
        encode_with(out, observation_size(self), |w| write_observation(w, self));
    }

    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_with(bytes, read_observation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Point, PoseWithCovariance, Quaternion, TwistWithCovariance, Vector3};

    fn twist_stamped() -> TwistStamped {
        TwistStamped {
            header: Header::new(Time::new(12, 500_000_000), "robot_3"),
            twist: Twist::planar(0.15, -0.75),
        }
    }

    fn pose_array(n: usize) -> PoseArray {
        PoseArray {
            header: Header::new(Time::new(7, 1), "arena"),
            poses: (0..n)
                .map(|i| Pose::planar(i as f64, -(i as f64) * 0.5, 0.1 * i as f64))
                .collect(),
        }
    }

    fn laser_scan(n: usize, intensities: bool) -> LaserScan {
        LaserScan {
            header: Header::new(Time::new(3, 100), "robot_0/lidar"),
            angle_min: -std::f32::consts::PI,
            angle_max: std::f32::consts::PI,
            angle_increment: 0.0175,
            time_increment: 0.0,
            scan_time: 0.1,
            range_min: 0.12,
            range_max: 3.5,
            ranges: (0..n).map(|i| 0.12 + (i % 50) as f32 * 0.07).collect(),
            intensities: if intensities {
                (0..n).map(|i| i as f32).collect()
            } else {
                Vec::new()
            },
        }
    }

    fn odometry() -> Odometry {
        let mut cov = [0.0; 36];
        for (i, c) in cov.iter_mut().enumerate() {
            *c = i as f64 * 1e-3;
        }
        Odometry {
            header: Header::new(Time::new(42, 999_999_999), "robot_1/odom"),
            child_frame_id: "robot_1/base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point {
                        x: 1.0,
                        y: 2.0,
                        z: 0.0,
                    },
                    orientation: Quaternion::from_yaw(0.3),
                },
                covariance: cov,
            },
            twist: TwistWithCovariance {
                twist: twist_stamped().twist,
                covariance: cov,
            },
        }
    }

    fn observation(n: usize) -> Observation {
        Observation {
            header: Header::new(Time::new(1, 700_000_000), "robot_12"),
            tick: 17,
            episode: 3,
            truncated: true,
            scan: laser_scan(n, false),
            odom: odometry(),
            poses: pose_array(3),
        }
    }

    fn round_trip<T: CdrMessage + PartialEq + std::fmt::Debug>(v: &T) -> Vec<u8> {
        let bytes = v.encode();
        assert_eq!(bytes[..4], ENCAPSULATION_CDR_LE);
        assert_eq!(&T::decode(&bytes).unwrap(), v);
        // encode_into replaces (does not append to) the buffer
        let mut buf = vec![0xAA; 3];
        v.encode_into(&mut buf);
        assert_eq!(buf, bytes);
        bytes
    }

    #[test]
    fn observation_truncated_flag_is_a_strict_bool() {
        let mut o = observation(4);
        o.truncated = false;
        let bytes = o.encode();
        // after the encapsulation: stamp 8, frame "robot_12" 4 + 9 = 21 → pad to 24, tick 8,
        // episode 4
        let at = 4 + 24 + 8 + 4;
        assert_eq!(bytes[at], 0);
        let mut bad = bytes.clone();
        bad[at] = 1;
        assert!(Observation::decode(&bad).unwrap().truncated);
        bad[at] = 2;
        assert_eq!(
            Observation::decode(&bad),
            Err(DecodeError::Invalid {
                field: "truncated",
                reason: "a bool must be 0 or 1"
            })
        );
    }

    #[test]
    fn round_trips() {
        round_trip(&twist_stamped());
        round_trip(&TwistStamped::default());
        for n in [0, 1, 2, 3, 100] {
            round_trip(&pose_array(n));
        }
        for n in [0, 1, 359, 360] {
            round_trip(&laser_scan(n, false));
            round_trip(&laser_scan(n, true));
        }
        round_trip(&odometry());
        round_trip(&Odometry::default());
        round_trip(&Observation::default());
        for frame in ["", "r", "ro", "rob", "robo", "robot_12", "é"] {
            let mut o = observation(360);
            o.header.frame_id = frame.into();
            o.odom.child_frame_id = frame.repeat(3);
            round_trip(&o);
        }
    }

    fn tf_message(n: usize) -> TFMessage {
        TFMessage {
            transforms: (0..n)
                .map(|i| TransformStamped {
                    header: Header::new(Time::new(4, 5), "arena"),
                    child_frame_id: format!("robot_{i}/base_link"),
                    transform: Transform {
                        translation: Vector3 {
                            x: 0.5 + i as f64,
                            y: 1.25,
                            z: 0.0,
                        },
                        rotation: Quaternion::from_yaw(0.2 * i as f64),
                    },
                })
                .collect(),
        }
    }

    #[test]
    fn transforms_and_clock_round_trip() {
        for n in [0, 1, 2, 5] {
            round_trip(&tf_message(n));
            let bytes = tf_message(n).encode();
            assert!(4 + tf_message_size(&tf_message(n)) >= bytes.len());
        }
        round_trip(&tf_message(1).transforms[0]);
        round_trip(&TransformStamped::default());
        round_trip(&Clock::default());
        round_trip(&Clock {
            clock: Time::new(-3, 999_999_999),
        });
        let mut m = tf_message(3);
        m.transforms[2].transform.rotation.z = f64::NAN;
        assert_eq!(
            TFMessage::decode(&m.encode()),
            Err(DecodeError::NonFinite {
                field: "transforms[].transform.rotation.z"
            })
        );
        let bad = Clock {
            clock: Time::new(1, 1_000_000_000),
        };
        assert_eq!(
            Clock::decode(&bad.encode()),
            Err(DecodeError::Invalid {
                field: "clock.nanosec",
                reason: "nanosec must be below 1 000 000 000"
            })
        );
        // a declared count the remaining bytes cannot hold is refused before allocating
        let mut b = tf_message(0).encode();
        b[4..8].copy_from_slice(&(MAX_TRANSFORMS as u32).to_le_bytes());
        assert!(matches!(
            TFMessage::decode(&b),
            Err(DecodeError::Truncated { .. })
        ));
        b[4..8].copy_from_slice(&(MAX_TRANSFORMS as u32 + 1).to_le_bytes());
        assert!(matches!(
            TFMessage::decode(&b),
            Err(DecodeError::TooLong { .. })
        ));
    }

    #[test]
    fn observation_size_and_reserve() {
        let o = observation(360);
        let bytes = o.encode();
        assert!((2_200..2_600).contains(&bytes.len()), "{}", bytes.len());
        assert!(4 + observation_size(&o) >= bytes.len());
        let mut buf = Vec::new();
        o.encode_into(&mut buf);
        let cap = buf.capacity();
        o.encode_into(&mut buf);
        assert_eq!(buf.capacity(), cap, "re-encoding must not reallocate");
    }

    #[test]
    fn twist_stamped_layout_by_hand() {
        let mut want = vec![0x00, 0x01, 0x00, 0x00];
        want.extend(12i32.to_le_bytes());
        want.extend(500_000_000u32.to_le_bytes());
        want.extend(8u32.to_le_bytes());
        want.extend(b"robot_3\0");
        want.extend([0; 4]); // body offset 20 -> 24 for the f64s
        for v in [0.15f64, 0.0, 0.0, 0.0, 0.0, -0.75] {
            want.extend(v.to_le_bytes());
        }
        assert_eq!(twist_stamped().encode(), want);
    }

    #[test]
    fn nan_and_inf_rejected_with_field() {
        let mut m = twist_stamped();
        m.twist.angular.z = f64::NAN;
        assert_eq!(
            TwistStamped::decode(&m.encode()),
            Err(DecodeError::NonFinite {
                field: "twist.angular.z"
            })
        );
        m.twist.angular.z = 0.0;
        m.twist.linear.x = f64::INFINITY;
        assert_eq!(
            TwistStamped::decode(&m.encode()),
            Err(DecodeError::NonFinite {
                field: "twist.linear.x"
            })
        );

        let mut o = observation(10);
        o.scan.ranges[3] = f32::INFINITY;
        assert_eq!(
            Observation::decode(&o.encode()),
            Err(DecodeError::NonFinite {
                field: "scan.ranges[]"
            })
        );
        let mut o = observation(10);
        o.scan.range_max = f32::NAN;
        assert_eq!(
            Observation::decode(&o.encode()),
            Err(DecodeError::NonFinite {
                field: "scan.range_max"
            })
        );
        let mut o = observation(10);
        o.odom.twist.covariance[35] = f64::NEG_INFINITY;
        assert_eq!(
            Observation::decode(&o.encode()),
            Err(DecodeError::NonFinite {
                field: "odom.twist.covariance[]"
            })
        );
        let mut o = observation(10);
        o.odom.pose.pose.orientation.w = f64::NAN;
        assert_eq!(
            Observation::decode(&o.encode()),
            Err(DecodeError::NonFinite {
                field: "odom.pose.pose.orientation.w"
            })
        );
        let mut o = observation(10);
        o.poses.poses[2].position.y = f64::NAN;
        assert_eq!(
            Observation::decode(&o.encode()),
            Err(DecodeError::NonFinite {
                field: "poses.poses[].position.y"
            })
        );
        let mut p = pose_array(2);
        p.poses[1].orientation.x = f64::NAN;
        assert_eq!(
            PoseArray::decode(&p.encode()),
            Err(DecodeError::NonFinite {
                field: "poses[].orientation.x"
            })
        );
        let mut l = laser_scan(5, true);
        l.intensities[4] = f32::NAN;
        assert_eq!(
            LaserScan::decode(&l.encode()),
            Err(DecodeError::NonFinite {
                field: "intensities[]"
            })
        );
    }

    #[test]
    fn header_and_trailing_bytes() {
        let bytes = twist_stamped().encode();
        for pad in 1..=3 {
            let mut b = bytes.clone();
            b.extend(std::iter::repeat_n(0, pad));
            assert_eq!(TwistStamped::decode(&b), Ok(twist_stamped()));
            // with the padding count in the options, as XTypes allows
            b[3] = pad as u8;
            assert_eq!(TwistStamped::decode(&b), Ok(twist_stamped()));
        }
        let mut b = bytes.clone();
        b.extend([0; 4]);
        assert_eq!(TwistStamped::decode(&b), Err(DecodeError::TrailingBytes(4)));
        let mut b = bytes.clone();
        b.push(1);
        assert_eq!(TwistStamped::decode(&b), Err(DecodeError::TrailingBytes(1)));
        for h in [
            [0, 0, 0, 0],
            [0, 2, 0, 0],
            [1, 1, 0, 0],
            [0, 1, 1, 0],
            [0, 1, 0, 4],
        ] {
            let mut b = bytes.clone();
            b[..4].copy_from_slice(&h);
            assert_eq!(TwistStamped::decode(&b), Err(DecodeError::BadHeader(h)));
        }
        assert_eq!(
            TwistStamped::decode(&[0, 1]),
            Err(DecodeError::Truncated { needed: 4, at: 0 })
        );
        assert_eq!(
            TwistStamped::decode(&ENCAPSULATION_CDR_LE),
            Err(DecodeError::Truncated { needed: 4, at: 4 })
        );
    }

    /// Bytes of a TwistStamped whose frame_id field is `len` (u32) followed by `body`.
    fn with_frame_bytes(len: u32, body: &[u8]) -> Vec<u8> {
        let mut b = ENCAPSULATION_CDR_LE.to_vec();
        b.extend(1i32.to_le_bytes());
        b.extend(2u32.to_le_bytes());
        b.extend(len.to_le_bytes());
        b.extend(body);
        while !(b.len() - 4).is_multiple_of(8) {
            b.push(0);
        }
        b.extend([0; 48]);
        b
    }

    #[test]
    fn string_validation() {
        let ok = with_frame_bytes(3, b"ab\0");
        assert_eq!(TwistStamped::decode(&ok).unwrap().header.frame_id, "ab");
        let field = "header.frame_id";
        assert_eq!(
            TwistStamped::decode(&with_frame_bytes(0, b"")),
            Err(DecodeError::MissingNul { field })
        );
        assert_eq!(
            TwistStamped::decode(&with_frame_bytes(3, b"abc")),
            Err(DecodeError::MissingNul { field })
        );
        assert_eq!(
            TwistStamped::decode(&with_frame_bytes(3, b"a\0\0")),
            Err(DecodeError::Invalid {
                field,
                reason: "interior NUL in string"
            })
        );
        assert_eq!(
            TwistStamped::decode(&with_frame_bytes(3, b"\xff\xfe\0")),
            Err(DecodeError::InvalidUtf8 { field })
        );
        let long = vec![b'a'; MAX_STRING_LEN];
        let mut body = long.clone();
        body.push(0);
        let n = body.len() as u32;
        assert_eq!(
            TwistStamped::decode(&with_frame_bytes(n, &body))
                .unwrap()
                .header
                .frame_id
                .len(),
            MAX_STRING_LEN
        );
        body.insert(0, b'a');
        assert_eq!(
            TwistStamped::decode(&with_frame_bytes(n + 1, &body)),
            Err(DecodeError::TooLong {
                what: field,
                len: MAX_STRING_LEN + 1,
                max: MAX_STRING_LEN
            })
        );
        assert!(matches!(
            TwistStamped::decode(&with_frame_bytes(u32::MAX, b"")),
            Err(DecodeError::TooLong { .. })
        ));
    }

    #[test]
    fn value_validation() {
        let mut m = twist_stamped();
        m.header.stamp.nanosec = 1_000_000_000;
        assert_eq!(
            TwistStamped::decode(&m.encode()),
            Err(DecodeError::Invalid {
                field: "header.stamp.nanosec",
                reason: "nanosec must be below 1 000 000 000"
            })
        );
        let mut l = laser_scan(5, true);
        l.intensities.pop();
        assert!(matches!(
            LaserScan::decode(&l.encode()),
            Err(DecodeError::Invalid {
                field: "intensities[]",
                ..
            })
        ));
        let too_many = pose_array(MAX_POSES + 1);
        assert_eq!(
            PoseArray::decode(&too_many.encode()),
            Err(DecodeError::TooLong {
                what: "poses",
                len: MAX_POSES + 1,
                max: MAX_POSES
            })
        );
        assert!(PoseArray::decode(&pose_array(MAX_POSES).encode()).is_ok());
        assert!(LaserScan::decode(&laser_scan(MAX_SCAN_LEN, true).encode()).is_ok());
        assert_eq!(
            LaserScan::decode(&laser_scan(MAX_SCAN_LEN + 1, false).encode()),
            Err(DecodeError::TooLong {
                what: "ranges[]",
                len: MAX_SCAN_LEN + 1,
                max: MAX_SCAN_LEN
            })
        );
    }

    #[test]
    fn huge_declared_lengths() {
        // A LaserScan whose `ranges` count is bogus: rejected before any allocation.
        let l = laser_scan(0, false);
        let bytes = l.encode();
        // the ranges count is the 8 bytes before the end (ranges count, intensities count)
        let at = bytes.len() - 8;
        for (count, tooling) in [(u32::MAX, true), (MAX_SCAN_LEN as u32, false), (1, false)] {
            let mut b = bytes.clone();
            b[at..at + 4].copy_from_slice(&count.to_le_bytes());
            let e = LaserScan::decode(&b).unwrap_err();
            if tooling {
                assert!(matches!(e, DecodeError::TooLong { .. }), "{e}");
            } else {
                assert!(matches!(e, DecodeError::Truncated { .. }), "{e}");
            }
        }
        let p = pose_array(0);
        let mut b = p.encode();
        let at = b.len() - 4;
        b[at..].copy_from_slice(&(MAX_POSES as u32).to_le_bytes());
        assert_eq!(
            PoseArray::decode(&b),
            Err(DecodeError::Truncated {
                needed: MAX_POSES * 56,
                at: b.len()
            })
        );
    }

    #[test]
    fn error_messages() {
        let e = DecodeError::NonFinite {
            field: "twist.linear.x",
        };
        assert_eq!(e.to_string(), "twist.linear.x: non-finite value");
        assert_eq!(
            DecodeError::BadHeader([0, 0, 0, 0]).to_string(),
            "bad encapsulation header [00, 00, 00, 00] (expected 00 01 00 00: CDR little-endian)"
        );
    }
}
