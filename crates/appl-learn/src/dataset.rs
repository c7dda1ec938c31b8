//! The dataset of (x_t, θ_t, e_t), stored compactly: 720 ranges as u16 millimetres, g as f32,
//! the chosen library index or the applied θ (box-normalised, 8 × f32), and the feedback value
//! with its level. About 1.5 kB a sample, so 2.5 M samples take ≈ 3.7 GB.

use crate::observation::{CompactObservation, Normalization, OBS_DIM};
use appl_nav::params::DIM;
use rand::Rng;

/// What was chosen for a period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Library index (discrete APPLE).
    Set(u16),
    /// θ in box coordinates, each in [−1, 1] (continuous APPLE).
    Theta([f32; DIM]),
}

/// One labelled sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub obs: CompactObservation,
    pub action: Action,
    /// The feedback value (continuous), m/s.
    pub value: f32,
    /// Its level (discrete feedback; 0 for continuous).
    pub level: u16,
}

/// A ring buffer of samples; when full, the oldest are overwritten.
pub struct Dataset {
    beams: usize,
    capacity: usize,
    len: usize,
    next: usize,
    ranges_mm: Vec<u16>,
    goal: Vec<f32>,
    set: Vec<u16>,
    theta: Vec<f32>,
    value: Vec<f32>,
    level: Vec<u16>,
}

/// A minibatch ready for a network.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    pub size: usize,
    /// size × OBS_DIM features.
    pub x: Vec<f32>,
    pub set: Vec<u32>,
    /// size × DIM box coordinates.
    pub theta: Vec<f32>,
    pub value: Vec<f32>,
    pub level: Vec<u32>,
}

impl Dataset {
    /// Room for `capacity` samples is reserved up front (only pages written become resident),
    /// so filling it never reallocates: no transient copy doubles the peak memory.
    pub fn new(beams: usize, capacity: usize) -> Dataset {
        let capacity = capacity.max(1);
        Dataset {
            beams,
            capacity,
            len: 0,
            next: 0,
            ranges_mm: Vec::with_capacity(capacity * beams),
            goal: Vec::with_capacity(capacity),
            set: Vec::with_capacity(capacity),
            theta: Vec::with_capacity(capacity * DIM),
            value: Vec::with_capacity(capacity),
            level: Vec::with_capacity(capacity),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes held by the stored samples.
    pub fn bytes(&self) -> usize {
        self.ranges_mm.len() * 2
            + (self.goal.len() + self.theta.len() + self.value.len()) * 4
            + (self.set.len() + self.level.len()) * 2
    }

    pub fn push(&mut self, s: &Sample) {
        assert_eq!(s.obs.ranges_mm.len(), self.beams, "a scan of {} beams", self.beams);
        let (set, theta) = match s.action {
            Action::Set(k) => (k, [0.0; DIM]),
            Action::Theta(t) => (0, t),
        };
        if self.len < self.capacity {
            self.ranges_mm.extend_from_slice(&s.obs.ranges_mm);
            self.goal.push(s.obs.goal_direction);
            self.set.push(set);
            self.theta.extend_from_slice(&theta);
            self.value.push(s.value);
            self.level.push(s.level);
            self.len += 1;
        } else {
            let i = self.next;
            self.ranges_mm[i * self.beams..(i + 1) * self.beams].copy_from_slice(&s.obs.ranges_mm);
            self.goal[i] = s.obs.goal_direction;
            self.set[i] = set;
            self.theta[i * DIM..(i + 1) * DIM].copy_from_slice(&theta);
            self.value[i] = s.value;
            self.level[i] = s.level;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// `size` samples drawn uniformly with replacement.
    pub fn batch(&self, size: usize, norm: &Normalization, rng: &mut impl Rng) -> Batch {
        assert!(!self.is_empty(), "a batch from an empty dataset");
        let idx: Vec<usize> = (0..size).map(|_| rng.random_range(0..self.len)).collect();
        self.gather(&idx, norm)
    }

    /// The samples at `idx`, in that order.
    pub fn gather(&self, idx: &[usize], norm: &Normalization) -> Batch {
        let mut b = Batch { size: idx.len(), x: vec![0.0; idx.len() * OBS_DIM], ..Batch::default() };
        for (row, &i) in idx.iter().enumerate() {
            let ranges = &self.ranges_mm[i * self.beams..(i + 1) * self.beams];
            norm.features_into(ranges, self.goal[i], &mut b.x[row * (self.beams + 1)..(row + 1) * (self.beams + 1)]);
            b.set.push(self.set[i] as u32);
            b.theta.extend_from_slice(&self.theta[i * DIM..(i + 1) * DIM]);
            b.value.push(self.value[i]);
            b.level.push(self.level[i] as u32);
        }
        b
    }
}

/// A sample as a checkpoint's dataset chunk stores it (appended in the order samples were pushed,
/// so pushing them again rebuilds the ring exactly): the action's kind (u8: 0 a library index, 1
/// a θ), the ranges (u16 mm each), g (f32), the index (u16), θ (8 × f32), the value (f32) and the
/// level (u16), little-endian. The header's first size is the beam count.
impl crate::chunks::ChunkRecord for Sample {
    const MAGIC: [u8; 8] = *b"appl-ds1";

    fn dims(&self) -> [u32; 2] {
        [self.obs.ranges_mm.len() as u32, 0]
    }

    fn record_len([beams, _]: [u32; 2]) -> usize {
        1 + 2 * beams as usize + 4 + 2 + 4 * DIM + 4 + 2
    }

    fn encode(&self, out: &mut Vec<u8>) {
        let (kind, set, theta) = match self.action {
            Action::Set(k) => (0u8, k, [0.0; DIM]),
            Action::Theta(t) => (1u8, 0, t),
        };
        out.push(kind);
        for r in &self.obs.ranges_mm {
            out.extend_from_slice(&r.to_le_bytes());
        }
        out.extend_from_slice(&self.obs.goal_direction.to_le_bytes());
        out.extend_from_slice(&set.to_le_bytes());
        for t in theta {
            out.extend_from_slice(&t.to_le_bytes());
        }
        out.extend_from_slice(&self.value.to_le_bytes());
        out.extend_from_slice(&self.level.to_le_bytes());
    }

    fn decode(record: &[u8], [beams, _]: [u32; 2]) -> Result<Sample, String> {
        let mut r = crate::chunks::Fields::new(&record[1..]);
        let ranges_mm = (0..beams).map(|_| r.u16()).collect();
        let goal_direction = r.f32();
        let set = r.u16();
        let theta: [f32; DIM] = std::array::from_fn(|_| r.f32());
        let value = r.f32();
        let level = r.u16();
        let action = match record[0] {
            0 => Action::Set(set),
            1 => Action::Theta(theta),
            k => return Err(format!("an action of kind {k}, expected 0 (index) or 1 (θ)")),
        };
        Ok(Sample { obs: CompactObservation { ranges_mm, goal_direction }, action, value, level })
    }
}

/// A batch of uniform random observations, sets, θ and feedback (tests of the update paths).
#[cfg(test)]
pub(crate) fn random_batch(size: usize, sets: usize, levels: usize, rng: &mut impl Rng) -> Batch {
    Batch {
        size,
        x: (0..size * OBS_DIM).map(|_| rng.random_range(-0.5..0.5)).collect(),
        set: (0..size).map(|_| rng.random_range(0..sets as u32)).collect(),
        theta: (0..size * DIM).map(|_| rng.random_range(-1.0..1.0)).collect(),
        value: (0..size).map(|_| rng.random_range(0.0..2.0)).collect(),
        level: (0..size).map(|_| rng.random_range(0..levels as u32)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(v: f32) -> Sample {
        Sample {
            obs: CompactObservation { ranges_mm: vec![1000; 720], goal_direction: 0.0 },
            action: Action::Set(1),
            value: v,
            level: 0,
        }
    }

    #[test]
    fn samples_survive_a_chunk_record_bit_for_bit() {
        use crate::chunks::ChunkRecord;
        let mut a = sample(1.25);
        a.obs.ranges_mm[7] = 65535;
        a.obs.goal_direction = -0.1;
        a.level = 2;
        let b =
            Sample { action: Action::Theta(std::array::from_fn(|i| i as f32 * -0.125)), ..sample(f32::MIN_POSITIVE) };
        let dims = a.dims();
        let mut bytes = Vec::new();
        for s in [&a, &b] {
            s.encode(&mut bytes);
        }
        let len = Sample::record_len(dims);
        assert_eq!(bytes.len(), 2 * len);
        let records: Vec<Sample> = bytes.chunks(len).map(|r| Sample::decode(r, dims).unwrap()).collect();
        assert_eq!(records, vec![a, b]);
        let mut bad = bytes[..len].to_vec();
        bad[0] = 9;
        assert!(Sample::decode(&bad, dims).unwrap_err().contains("kind 9"));
    }

    #[test]
    fn a_full_dataset_overwrites_its_oldest_samples() {
        let mut d = Dataset::new(720, 3);
        for v in 0..5 {
            d.push(&sample(v as f32));
        }
        assert_eq!(d.len(), 3);
        let b = d.gather(&[0, 1, 2], &Normalization::default());
        assert_eq!(b.value, vec![3.0, 4.0, 2.0]);
        assert_eq!(b.x.len(), 3 * 721);
        assert!((b.x[0] - (-0.3)).abs() < 1e-6);
    }
}
