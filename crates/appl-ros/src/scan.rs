//! A sensor_msgs/LaserScan of any size and field of view, resampled to the beams the learners
//! were trained on: the simulator's laser ([`appl_sim::LaserConfig`], 720 beams over 270°).
//!
//! Each target beam takes the nearest return among the source beams inside its own angular bin
//! (half a target spacing either side), so a denser scan keeps its closest obstacle per bin
//! rather than a random one; a bin with no source beam (a sparser scan) takes the source beam
//! nearest in angle. Target beams outside the source's field of view see nothing (+∞, which the
//! normalisation clips at its maximum range, as the simulator's own no-return). Source returns
//! outside `[range_min, range_max]` and ±∞ count as no return, as laser_geometry drops them.
//! A scan with the simulator's own geometry comes through unchanged.

use appl_sim::LaserConfig;

/// The fields of a LaserScan that matter here.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanInput<'a> {
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: &'a [f32],
}

/// Why a scan cannot be used. Each says what was wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScanError {
    #[error("scan has no ranges")]
    Empty,
    #[error("scan range {index} is NaN ({count} of {len} ranges are)")]
    NotANumber { index: usize, count: usize, len: usize },
    #[error("scan geometry is not usable: {0}")]
    Geometry(String),
    #[error(
        "scan has {len} ranges, but angle_min {angle_min}, angle_max {angle_max} and angle_increment {angle_increment} make {expected}"
    )]
    WrongSize { len: usize, expected: usize, angle_min: f32, angle_max: f32, angle_increment: f32 },
}

/// The beams the models expect, as the simulator lays them out.
pub fn target_angles(laser: &LaserConfig) -> Vec<f64> {
    (0..laser.beams).map(|i| laser.beam_angle(i)).collect()
}

/// Checks `scan` and resamples it onto `target` (beam angles, rad, increasing and evenly spaced).
pub fn resample(scan: &ScanInput, target: &[f64]) -> Result<Vec<f32>, ScanError> {
    let len = scan.ranges.len();
    if len == 0 {
        return Err(ScanError::Empty);
    }
    if let Some(index) = scan.ranges.iter().position(|r| r.is_nan()) {
        let count = scan.ranges.iter().filter(|r| r.is_nan()).count();
        return Err(ScanError::NotANumber { index, count, len });
    }
    let (a0, a1, inc) = (scan.angle_min as f64, scan.angle_max as f64, scan.angle_increment as f64);
    if !(a0.is_finite() && a1.is_finite() && inc.is_finite()) {
        return Err(ScanError::Geometry(format!("angle_min {a0}, angle_max {a1}, angle_increment {inc}")));
    }
    if len > 1 && inc <= 0.0 {
        return Err(ScanError::Geometry(format!(
            "angle_increment {inc} must be positive (a reversed scan is not supported)"
        )));
    }
    if !(scan.range_min.is_finite() && scan.range_max.is_finite() && scan.range_min < scan.range_max) {
        return Err(ScanError::Geometry(format!("range_min {} and range_max {}", scan.range_min, scan.range_max)));
    }
    if len > 1 {
        // Drivers differ by one beam in whether angle_max is included; more is a wrong header.
        let expected = ((a1 - a0) / inc).round() as i64 + 1;
        if (expected - len as i64).abs() > 1 {
            return Err(ScanError::WrongSize {
                len,
                expected: expected.max(0) as usize,
                angle_min: scan.angle_min,
                angle_max: scan.angle_max,
                angle_increment: scan.angle_increment,
            });
        }
    }
    let valid = |r: f32| r.is_finite() && r >= scan.range_min && r <= scan.range_max;
    let source_angle = |j: usize| a0 + j as f64 * inc;
    let half_source = if len > 1 { inc / 2.0 } else { f64::EPSILON };
    let (lo, hi) = (a0 - half_source, source_angle(len - 1) + half_source);
    let half_target = if target.len() > 1 { (target[1] - target[0]).abs() / 2.0 } else { half_source };
    let index_of = |a: f64| if len > 1 { (a - a0) / inc } else { 0.0 };
    Ok(target
        .iter()
        .map(|&a| {
            if a < lo || a > hi {
                return f32::INFINITY;
            }
            // Source beams strictly inside this beam's bin; the tiny margin keeps a beam that
            // sits exactly on a bin edge in one bin only, whatever f32 did to the angles.
            let first = (index_of(a - half_target) + 1e-6).ceil().max(0.0) as usize;
            let last = ((index_of(a + half_target) - 1e-6).floor().min((len - 1) as f64)).max(-1.0);
            let mut nearest = f32::INFINITY;
            if last >= first as f64 {
                for &r in &scan.ranges[first..=last as usize] {
                    if valid(r) && r < nearest {
                        nearest = r;
                    }
                }
                return nearest;
            }
            let j = index_of(a).round().clamp(0.0, (len - 1) as f64) as usize;
            let r = scan.ranges[j];
            if valid(r) { r } else { f32::INFINITY }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim_scan(ranges: &[f32]) -> ScanInput<'_> {
        let l = LaserConfig::default();
        ScanInput {
            angle_min: l.min_angle as f32,
            angle_max: l.max_angle as f32,
            angle_increment: ((l.max_angle - l.min_angle) / (l.beams - 1) as f64) as f32,
            range_min: l.range_min as f32,
            range_max: l.range_max as f32,
            ranges,
        }
    }

    #[test]
    fn the_simulators_own_scan_comes_through_unchanged() {
        let target = target_angles(&LaserConfig::default());
        let ranges: Vec<f32> = (0..720).map(|i| 0.2 + (i % 37) as f32 * 0.13).collect();
        assert_eq!(resample(&sim_scan(&ranges), &target).unwrap(), ranges);
    }

    #[test]
    fn a_denser_scan_keeps_the_nearest_return_of_each_bin() {
        let target = target_angles(&LaserConfig::default());
        let l = LaserConfig::default();
        // 1440 beams over the same 270°: pairs (and a few triples) fall in each target bin.
        let n = 1439;
        let ranges: Vec<f32> = (0..=n).map(|j| if j % 2 == 0 { 4.0 } else { 1.0 }).collect();
        let scan = ScanInput { angle_increment: ((l.max_angle - l.min_angle) / n as f64) as f32, ..sim_scan(&ranges) };
        let out = resample(&scan, &target).unwrap();
        assert_eq!(out.len(), 720);
        // Every interior bin holds an odd (1 m) beam.
        assert!(out[1..719].iter().all(|&r| r == 1.0), "{:?}", &out[..10]);
    }

    #[test]
    fn a_narrower_sparser_scan_fills_its_field_of_view_and_sees_nothing_beyond() {
        let target = target_angles(&LaserConfig::default());
        // 180° in 1° steps, all at 2 m except straight ahead.
        let mut ranges = vec![2.0f32; 181];
        ranges[90] = 0.5;
        let scan = ScanInput {
            angle_min: -std::f32::consts::FRAC_PI_2,
            angle_max: std::f32::consts::FRAC_PI_2,
            angle_increment: std::f32::consts::PI / 180.0,
            range_min: 0.05,
            range_max: 10.0,
            ranges: &ranges,
        };
        let out = resample(&scan, &target).unwrap();
        for (a, r) in target.iter().zip(&out) {
            if a.abs() > std::f64::consts::FRAC_PI_2 + 0.01 {
                assert_eq!(*r, f32::INFINITY, "beam at {a}");
            } else if a.abs() < 0.005 {
                assert_eq!(*r, 0.5, "beam at {a}");
            } else if a.abs() > 0.03 && a.abs() < 1.5 {
                assert_eq!(*r, 2.0, "beam at {a}");
            }
        }
    }

    #[test]
    fn returns_outside_the_range_window_are_no_returns() {
        let target = target_angles(&LaserConfig::default());
        let mut ranges = vec![1.0f32; 720];
        ranges[10] = 0.01;
        ranges[11] = 99.0;
        ranges[12] = f32::NEG_INFINITY;
        let out = resample(&sim_scan(&ranges), &target).unwrap();
        assert_eq!(&out[9..14], &[1.0, f32::INFINITY, f32::INFINITY, f32::INFINITY, 1.0]);
    }

    #[test]
    fn bad_scans_are_typed_errors() {
        let target = target_angles(&LaserConfig::default());
        let mut ranges = vec![1.0f32; 720];
        ranges[5] = f32::NAN;
        ranges[7] = f32::NAN;
        assert_eq!(resample(&sim_scan(&ranges), &target), Err(ScanError::NotANumber { index: 5, count: 2, len: 720 }));
        assert_eq!(resample(&sim_scan(&[]), &target), Err(ScanError::Empty));
        let short = vec![1.0f32; 100];
        assert!(matches!(
            resample(&sim_scan(&short), &target),
            Err(ScanError::WrongSize { len: 100, expected: 720, .. })
        ));
        let ok = vec![1.0f32; 720];
        let reversed = ScanInput { angle_increment: -0.01, ..sim_scan(&ok) };
        assert!(matches!(resample(&reversed, &target), Err(ScanError::Geometry(_))));
        let no_window = ScanInput { range_max: f32::NAN, ..sim_scan(&ok) };
        assert!(matches!(resample(&no_window, &target), Err(ScanError::Geometry(_))));
    }
}
