//! The state x = (720 laser ranges, local goal direction g) and how it is normalised.
//!
//! Ranges are clipped at 5 m and mapped to `r / 5 − 0.5` (as in the one public APPLE inference
//! file), so the network sees values in [−0.5, 0.5]; g (rad, robot frame) is divided by π.
//! A sample is stored compactly: ranges as whole millimetres after clipping (u16), g as f32.

use serde::{Deserialize, Serialize};

/// Laser beams in a scan (the BARN Jackal's 270° Hokuyo).
pub const BEAMS: usize = 720;
/// Network input width: the beams plus g.
pub const OBS_DIM: usize = BEAMS + 1;

/// How raw observations become network inputs. Saved in every checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Ranges beyond this (m), and non-finite ranges, count as this.
    pub range_clip_m: f32,
}

impl Default for Normalization {
    fn default() -> Self {
        Normalization { range_clip_m: 5.0 }
    }
}

/// One observation in the compact form the dataset stores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompactObservation {
    /// Clipped ranges, mm.
    pub ranges_mm: Vec<u16>,
    /// Local goal direction, rad.
    pub goal_direction: f32,
}

impl Normalization {
    /// Clips and quantises a scan; `ranges` must hold [`BEAMS`] values.
    pub fn compact(&self, ranges: &[f32], goal_direction: f64) -> CompactObservation {
        let clip_mm = self.clip_mm();
        let ranges_mm = ranges
            .iter()
            .map(|&r| if r.is_finite() { (r.max(0.0) * 1000.0).round().min(clip_mm as f32) as u16 } else { clip_mm })
            .collect();
        let g = if goal_direction.is_finite() { goal_direction as f32 } else { 0.0 };
        CompactObservation { ranges_mm, goal_direction: g }
    }

    fn clip_mm(&self) -> u16 {
        (self.range_clip_m * 1000.0).round().clamp(1.0, u16::MAX as f32) as u16
    }

    /// Writes the [`OBS_DIM`] network inputs for a compact observation into `out`.
    pub fn features_into(&self, ranges_mm: &[u16], goal_direction: f32, out: &mut [f32]) {
        debug_assert_eq!(out.len(), ranges_mm.len() + 1);
        let clip_mm = self.clip_mm() as f32;
        for (o, &r) in out.iter_mut().zip(ranges_mm) {
            *o = (r as f32).min(clip_mm) / clip_mm - 0.5;
        }
        out[ranges_mm.len()] = goal_direction / std::f32::consts::PI;
    }

    /// What a policy sees of a planner observation: the compact form (for the dataset) and the
    /// network inputs written into `x` ([`OBS_DIM`] values).
    pub fn observe(&self, obs: &appl_nav::navigator::NavObservation, x: &mut [f32]) -> CompactObservation {
        let c = self.compact(obs.ranges, obs.local_goal_direction);
        self.features_into(&c.ranges_mm, c.goal_direction, x);
        c
    }

    /// The network inputs for a compact observation.
    pub fn features(&self, obs: &CompactObservation) -> Vec<f32> {
        let mut out = vec![0.0; obs.ranges_mm.len() + 1];
        self.features_into(&obs.ranges_mm, obs.goal_direction, &mut out);
        out
    }

    /// Checks the configuration (from a checkpoint or a file).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.range_clip_m.is_finite() && self.range_clip_m > 0.0 && self.range_clip_m <= 65.0) {
            return Err(format!("normalization.range_clip_m is {}, expected a number in (0, 65] m", self.range_clip_m));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_clipped_at_five_metres_and_mapped_to_plus_minus_half() {
        let n = Normalization::default();
        let c = n.compact(&[0.0, 2.5, 5.0, 12.0, f32::INFINITY, f32::NAN], 1.0);
        assert_eq!(c.ranges_mm, vec![0, 2500, 5000, 5000, 5000, 5000]);
        let f = n.features(&c);
        assert_eq!(&f[..6], &[-0.5, 0.0, 0.5, 0.5, 0.5, 0.5]);
        assert!((f[6] - 1.0 / std::f32::consts::PI).abs() < 1e-7);
    }
}
