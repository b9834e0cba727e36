//! The frontal lidar zones: which rays belong where, and their minima.
//!
//! Ray `i` of an `n`-ray scan points `i · 360 / n` degrees counter-clockwise from the robot's
//! heading (ray 0 straight ahead; with 360 rays ray 359 is −1°). Its signed angle is taken in
//! `(−180°, 180°]`. The frontal zone is `[−h, +h]` inclusive (`h` = 70° by default: rays 290..=359
//! and 0..=70, 141 rays), split into three equal thirds by the angle of the ray itself:
//!
//! | zone   | angle            | rays (360-ray scan, h = 70°) | count |
//! |--------|------------------|------------------------------|-------|
//! | right  | `[−h, −h/3)`     | 290..=336 (−70°..−24°)       | 47    |
//! | centre | `[−h/3, +h/3]`   | 337..=359 and 0..=23         | 47    |
//! | left   | `(+h/3, +h]`     | 24..=70 (+24°..+70°)         | 47    |
//!
//! A ray exactly on a third boundary (impossible with 1° rays and h = 70°) belongs to the centre.

use serde::{Deserialize, Serialize};

/// The paper's frontal half-angle: the frontal zone is −70°..+70°.
pub const FRONTAL_HALF_ANGLE_DEG: f64 = 70.0;

/// Angles closer than this (degrees) to a zone boundary count as on it.
const ANGLE_TOLERANCE_DEG: f64 = 1e-9;

/// One third of the frontal zone, seen from the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Zone {
    /// Negative angles (clockwise of the heading): `[−h, −h/3)`.
    Right,
    /// Around the heading: `[−h/3, +h/3]`.
    Centre,
    /// Positive angles (counter-clockwise of the heading): `(+h/3, +h]`.
    Left,
}

impl Zone {
    /// Index in the state vector's zone triple `[right, centre, left]`.
    pub const fn index(self) -> usize {
        match self {
            Zone::Right => 0,
            Zone::Centre => 1,
            Zone::Left => 2,
        }
    }
}

/// Signed angle of ray `index` of an `n_rays` scan, in degrees, in `(−180, 180]`.
pub fn ray_angle_deg(index: usize, n_rays: usize) -> f64 {
    let a = index as f64 * 360.0 / n_rays as f64;
    if a > 180.0 {
        a - 360.0
    } else {
        a
    }
}

/// The frontal zone ray `index` of an `n_rays` scan belongs to, if any.
pub fn zone_of_ray(index: usize, n_rays: usize, half_angle_deg: f64) -> Option<Zone> {
    let a = ray_angle_deg(index, n_rays);
    if a.abs() > half_angle_deg + ANGLE_TOLERANCE_DEG {
        return None;
    }
    let third = half_angle_deg / 3.0;
    Some(if a < -third - ANGLE_TOLERANCE_DEG {
        Zone::Right
    } else if a > third + ANGLE_TOLERANCE_DEG {
        Zone::Left
    } else {
        Zone::Centre
    })
}

/// Minimum range of each frontal zone `[right, centre, left]`, half-angle `half_angle_deg`.
///
/// NaN rays are ignored; a zone without any (valid) ray reads `f64::INFINITY`.
pub fn zone_minima_with(scan: &[f32], half_angle_deg: f64) -> [f64; 3] {
    let mut minima = [f64::INFINITY; 3];
    for (index, &range) in scan.iter().enumerate() {
        if let Some(zone) = zone_of_ray(index, scan.len(), half_angle_deg) {
            // f64::min ignores a NaN operand.
            minima[zone.index()] = minima[zone.index()].min(f64::from(range));
        }
    }
    minima
}

/// Minimum range of each frontal zone `[right, centre, left]` over −70°..+70°.
///
/// See the module documentation for the exact rays. NaN rays are ignored; a zone without any
/// (valid) ray reads `f64::INFINITY`.
pub fn zone_minima(scan: &[f32]) -> [f64; 3] {
    zone_minima_with(scan, FRONTAL_HALF_ANGLE_DEG)
}

/// Minimum range over the frontal zone −70°..+70° (the reward's and the reflex's distance).
///
/// NaN rays are ignored; `f64::INFINITY` if there is no valid frontal ray.
pub fn frontal_min_m(scan: &[f32]) -> f64 {
    frontal_min_with(scan, FRONTAL_HALF_ANGLE_DEG)
}

/// Minimum range over the frontal zone `[−half_angle_deg, +half_angle_deg]`.
pub fn frontal_min_with(scan: &[f32], half_angle_deg: f64) -> f64 {
    zone_minima_with(scan, half_angle_deg)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_membership_360() {
        let of = |i| zone_of_ray(i, 360, FRONTAL_HALF_ANGLE_DEG);
        let count = |z| (0..360).filter(|&i| of(i) == Some(z)).count();
        assert_eq!(count(Zone::Right), 47);
        assert_eq!(count(Zone::Centre), 47);
        assert_eq!(count(Zone::Left), 47);
        assert_eq!(of(0), Some(Zone::Centre));
        assert_eq!(of(23), Some(Zone::Centre));
        assert_eq!(of(24), Some(Zone::Left));
        assert_eq!(of(70), Some(Zone::Left));
        assert_eq!(of(71), None);
        assert_eq!(of(180), None);
        assert_eq!(of(289), None);
        assert_eq!(of(290), Some(Zone::Right));
        assert_eq!(of(336), Some(Zone::Right));
        assert_eq!(of(337), Some(Zone::Centre));
        assert_eq!(of(359), Some(Zone::Centre));
        assert_eq!(ray_angle_deg(359, 360), -1.0);
        assert_eq!(ray_angle_deg(180, 360), 180.0);
    }

    #[test]
    fn boundary_ray_goes_to_centre() {
        // h = 60°: rays ±20° sit exactly on the thirds, ±60° on the edge.
        assert_eq!(zone_of_ray(20, 360, 60.0), Some(Zone::Centre));
        assert_eq!(zone_of_ray(340, 360, 60.0), Some(Zone::Centre));
        assert_eq!(zone_of_ray(60, 360, 60.0), Some(Zone::Left));
        assert_eq!(zone_of_ray(300, 360, 60.0), Some(Zone::Right));
        assert_eq!(zone_of_ray(61, 360, 60.0), None);
    }

    #[test]
    fn crafted_scan_minima() {
        let mut scan = vec![3.5f32; 360];
        // Rear obstacles must not count.
        scan[180] = 0.12;
        scan[71] = 0.13;
        scan[289] = 0.14;
        // One distinct minimum per zone, each at a zone edge.
        scan[290] = 1.0; // right, −70°
        scan[336] = 0.9; // right, −24°
        scan[337] = 0.8; // centre, −23°
        scan[23] = 0.7; // centre, +23°
        scan[24] = 0.6; // left, +24°
        scan[70] = 0.65; // left, +70°
        let m = zone_minima(&scan);
        assert_eq!(m, [0.9f32 as f64, 0.7f32 as f64, 0.6f32 as f64]);
        assert_eq!(frontal_min_m(&scan), 0.6f32 as f64);
        scan[24] = 3.5;
        scan[70] = 3.5;
        assert_eq!(zone_minima(&scan)[2], 3.5);
    }

    #[test]
    fn nan_and_empty() {
        let mut scan = vec![2.0f32; 360];
        scan[0] = f32::NAN;
        assert_eq!(zone_minima(&scan)[1], 2.0);
        assert_eq!(frontal_min_m(&[]), f64::INFINITY);
    }
}
