//! Reference implementations written from `shared/design/ros-navigation-spec.md` for the tests
//! in `reference.rs`. They share no code with the product beyond plain data (cost values, the
//! footprint, a plan): their own grid conversions, line iterator, searches and loops.

pub mod local;
pub mod navfn;

/// A costmap as plain data, with spec §1.1's checked world → cell conversion.
#[derive(Clone, Debug)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    pub resolution: f64,
    pub origin: [f64; 2],
    pub data: Vec<u8>,
}

impl Grid {
    pub fn world_to_map(&self, wx: f64, wy: f64) -> Option<(usize, usize)> {
        if wx < self.origin[0] || wy < self.origin[1] {
            return None;
        }
        let i = ((wx - self.origin[0]) / self.resolution) as usize;
        let j = ((wy - self.origin[1]) / self.resolution) as usize;
        (i < self.nx && j < self.ny).then_some((i, j))
    }

    pub fn at(&self, (i, j): (usize, usize)) -> u8 {
        self.data[j * self.nx + i]
    }
}
