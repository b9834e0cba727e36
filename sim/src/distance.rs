//! Distances between points without a `hypot` where a squared distance decides — bit for bit
//! the answers of the `hypot` expressions they replace.
//!
//! `f64::hypot` (glibc's) costs several times `dx² + dy²`, and the world asks O(N²) distance
//! questions per substep (the contact-free shortcut, the closest pair of robots) and per lidar
//! instant (the frontal clearance, the rays that can reach a circle): with 32 robots `hypot` was a
//! fifth of a step. A squared distance answers "is this farther than t?" whenever it is farther
//! from t² than its rounding can explain; only the rest, a band of relative width
//! [`SQUARED_MARGIN`] around t², falls back to the exact expression.
//!
//! Why the answers cannot change: `dx² + dy²` and `hypot` each carry a relative error of a few
//! 1e-16, and the callers' own expressions (`hypot − r > g`) add rounding of the same relative
//! order on metre-sized values; a squared distance beyond t²(1 ± 1e-9) is ≥ 5·10⁻¹⁰·t away from
//! t, some 10⁶ times more than all of that.

/// The relative band around t² in which [`beyond`] says "cannot tell".
const SQUARED_MARGIN: f64 = 1e-9;

/// Whether the distance of `(dx, dy)` from the origin is greater than `threshold_m`, when its
/// square tells for certain; `None` inside the band around `threshold_m` (or for a threshold
/// ≤ 0), where the caller computes its exact expression.
pub(crate) fn beyond(dx: f64, dy: f64, threshold_m: f64) -> Option<bool> {
    if threshold_m <= 0.0 {
        return None;
    }
    let squared = dx * dx + dy * dy;
    let threshold_squared = threshold_m * threshold_m;
    if squared > threshold_squared * (1.0 + SQUARED_MARGIN) {
        Some(true)
    } else if squared < threshold_squared * (1.0 - SQUARED_MARGIN) {
        Some(false)
    } else {
        None
    }
}

/// The smallest `hypot` of `offsets`, bit for bit the minimum of every `hypot` (∞ when empty),
/// computing `hypot` only for the offsets whose square is within the band of the smallest
/// square: any other is certainly longer.
pub(crate) fn min_hypot(offsets: impl Iterator<Item = [f64; 2]> + Clone) -> f64 {
    let min_squared = offsets
        .clone()
        .map(|[dx, dy]| dx * dx + dy * dy)
        .fold(f64::INFINITY, f64::min);
    let candidates = min_squared * (1.0 + SQUARED_MARGIN);
    offsets
        .filter(|[dx, dy]| dx * dx + dy * dy <= candidates)
        .map(|[dx, dy]| dx.hypot(dy))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A coordinate difference in a 5 m arena, with exact ties and zero among them.
    fn coordinate() -> impl Strategy<Value = f64> {
        prop_oneof![-5.0f64..5.0, Just(0.0), Just(0.3), Just(-0.3)]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]

        #[test]
        fn beyond_agrees_with_hypot_wherever_it_answers(
            dx in coordinate(),
            dy in coordinate(),
            threshold_m in prop_oneof![0.0f64..8.0, Just(0.3), Just(0.0), Just(-1.0)],
            // The hard cases: the distance itself, one ulp either side, a hair away.
            near in 0u8..6,
            nudge in -1e-8f64..1e-8,
        ) {
            let h = dx.hypot(dy);
            let threshold_m = match near {
                0 => h,
                1 => h.next_up(),
                2 => h.next_down(),
                3 => h + nudge,
                _ => threshold_m,
            };
            if let Some(answer) = beyond(dx, dy, threshold_m) {
                prop_assert_eq!(answer, h > threshold_m, "threshold {}", threshold_m);
            }
        }

        #[test]
        fn min_hypot_is_the_minimum_of_every_hypot(
            offsets in prop::collection::vec((coordinate(), coordinate()), 0..40),
            ties in 0usize..4,
        ) {
            let mut offsets: Vec<[f64; 2]> = offsets.into_iter().map(|(x, y)| [x, y]).collect();
            // Near-ties: the same distance by other coordinates, and swapped coordinates.
            for k in 0..ties.min(offsets.len()) {
                let [x, y] = offsets[k];
                offsets.push([y, x]);
                offsets.push([-x, y * (1.0 + 1e-15)]);
            }
            let exact = offsets.iter().map(|[x, y]| x.hypot(*y)).fold(f64::INFINITY, f64::min);
            prop_assert_eq!(min_hypot(offsets.iter().copied()).to_bits(), exact.to_bits());
        }
    }

    #[test]
    fn the_band_is_left_to_the_caller() {
        assert_eq!(beyond(3.0, 4.0, 5.0), None);
        assert_eq!(beyond(3.0, 4.0, 4.9), Some(true));
        assert_eq!(beyond(3.0, 4.0, 5.1), Some(false));
        assert_eq!(beyond(3.0, 4.0, 0.0), None);
        assert_eq!(min_hypot(std::iter::empty()), f64::INFINITY);
    }
}
