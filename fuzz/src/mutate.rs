//! Making inputs: a small fast RNG and the mutations a campaign stacks on real messages.

use crate::MAX_INPUT_BYTES;

/// xorshift64*: fast, seedable, the same sequence on every machine.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// From a seed (any value; 0 is mapped to a fixed non-zero state).
    pub fn new(seed: u64) -> Rng {
        Rng(if seed == 0 {
            0x9e37_79b9_7f4a_7c15
        } else {
            seed
        })
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }

    /// A random byte.
    pub fn byte(&mut self) -> u8 {
        self.next_u64() as u8
    }
}

/// 32-bit values that sit on the edges of CDR's lengths and counts (the scan's 360 rays, the
/// decoders' 65 536 element limit, sign and overflow boundaries).
const INTERESTING_U32: [u32; 16] = [
    0,
    1,
    2,
    3,
    4,
    8,
    255,
    256,
    360,
    4096,
    65_535,
    65_536,
    65_537,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
];

/// 64-bit patterns: the floats a decoder must refuse or survive (NaN, ±∞, −0, subnormal, huge),
/// and the largest integers.
const INTERESTING_U64: [u64; 9] = [
    0x7ff8_0000_0000_0000, // NaN
    0x7ff0_0000_0000_0000, // +inf
    0xfff0_0000_0000_0000, // -inf
    0x8000_0000_0000_0000, // -0.0
    0x0000_0000_0000_0001, // smallest subnormal
    0x7fef_ffff_ffff_ffff, // f64::MAX
    0xffff_ffff_ffff_ffff,
    0x7fff_ffff_ffff_ffff,
    0,
];

/// JSON pieces for the telemetry and truth decoders: structure, the fields' names, numbers at
/// and beyond f64's range, deep nesting.
const JSON_TOKENS: [&[u8]; 24] = [
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b":",
    b"\"",
    b"null",
    b"true",
    b"-0",
    b"1e999",
    b"-1e999",
    b"18446744073709551616",
    b"-1",
    b"0.5",
    b"\"tick\":",
    b"\"reward\":",
    b"\"q_values\":[",
    b"\"robots\":[{",
    b"\"x_m\":",
    b"\"prediction\":[1,2,3,4,5]",
    b"\\u0000",
    b"\\ud800",
    b"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
];

/// One to four mutations of `base`, stacked; `other` is another corpus input to splice with;
/// `json` adds the JSON-aware mutations. The result is at most [`MAX_INPUT_BYTES`] long.
pub fn mutate(rng: &mut Rng, base: &[u8], other: &[u8], json: bool) -> Vec<u8> {
    let mut out = base.to_vec();
    let kinds = if json { 13 } else { 11 };
    for _ in 0..=rng.below(4) {
        match rng.below(kinds) {
            0 if !out.is_empty() => {
                let i = rng.below(out.len() as u64) as usize;
                out[i] ^= 1 << rng.below(8);
            }
            1 if !out.is_empty() => {
                let i = rng.below(out.len() as u64) as usize;
                out[i] = rng.byte();
            }
            2 if !out.is_empty() => {
                let i = rng.below(out.len() as u64) as usize;
                out[i] = [0x00, 0xff, 0x7f, 0x80][rng.below(4) as usize];
            }
            3 if out.len() >= 4 => {
                // CDR aligns 4-byte fields from the end of the 4-byte encapsulation header.
                let slots = out.len() / 4;
                let i = 4 * rng.below(slots as u64) as usize;
                let value = INTERESTING_U32[rng.below(16) as usize];
                let value = if rng.below(4) == 0 {
                    value.wrapping_add(rng.below(9) as u32).wrapping_sub(4)
                } else {
                    value
                };
                out[i..i + 4].copy_from_slice(&value.to_le_bytes());
            }
            4 if out.len() >= 8 => {
                let slots = out.len() / 8;
                let i = 8 * rng.below(slots as u64) as usize;
                let value = INTERESTING_U64[rng.below(9) as usize];
                out[i..i + 8].copy_from_slice(&value.to_le_bytes());
            }
            5 if !out.is_empty() => out.truncate(rng.below(out.len() as u64) as usize),
            6 if !out.is_empty() => {
                let from = rng.below(out.len() as u64) as usize;
                let len = 1 + rng.below((out.len() - from) as u64) as usize;
                out.drain(from..from + len.min(out.len() - from));
            }
            7 => {
                let at = rng.below(out.len() as u64 + 1) as usize;
                let len = 1 + rng.below(16) as usize;
                let bytes: Vec<u8> = (0..len).map(|_| rng.byte()).collect();
                out.splice(at..at, bytes);
            }
            8 if !out.is_empty() => {
                let from = rng.below(out.len() as u64) as usize;
                let len = 1 + rng.below((out.len() - from).min(256) as u64) as usize;
                let piece = out[from..from + len].to_vec();
                let at = rng.below(out.len() as u64 + 1) as usize;
                out.splice(at..at, piece);
            }
            9 if !other.is_empty() => {
                let cut = rng.below(out.len() as u64 + 1) as usize;
                let from = rng.below(other.len() as u64) as usize;
                out.truncate(cut);
                out.extend_from_slice(&other[from..]);
            }
            10 if out.len() > 4 => {
                // Repeat the body: a message whose declared counts now lie about its size.
                let body = out[4..].to_vec();
                out.extend_from_slice(&body);
            }
            11 => {
                let token = JSON_TOKENS[rng.below(JSON_TOKENS.len() as u64) as usize];
                let at = rng.below(out.len() as u64 + 1) as usize;
                out.splice(at..at, token.iter().copied());
            }
            12 if !out.is_empty() => {
                // Replace one JSON value's worth of bytes with a token.
                let token = JSON_TOKENS[rng.below(JSON_TOKENS.len() as u64) as usize];
                let from = rng.below(out.len() as u64) as usize;
                let len = (1 + rng.below(8) as usize).min(out.len() - from);
                out.splice(from..from + len, token.iter().copied());
            }
            _ => {}
        }
    }
    out.truncate(MAX_INPUT_BYTES);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_change_their_input_and_stay_bounded() {
        let mut rng = Rng::new(1);
        let base = vec![0u8; 100];
        let big = vec![7u8; MAX_INPUT_BYTES];
        let mut changed = 0;
        for _ in 0..10_000 {
            let m = mutate(&mut rng, &base, &big, true);
            assert!(m.len() <= MAX_INPUT_BYTES);
            changed += usize::from(m != base);
        }
        assert!(changed > 9_000, "{changed}");
    }
}
