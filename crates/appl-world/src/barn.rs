//! The BARN dataset: its geometry conventions, the Challenge protocol and the 300 embedded worlds.
//!
//! Conventions (see `data/barn/README.md`): cell size 0.15 m; grid row `r` ↔ world
//! `x = −4.425 + 0.15·r`, column `c` ↔ `y = 5.175 + 0.15·c`; the robot drives along +y.

use crate::geometry::{Circle, Pose2};
use crate::grid::{Cell, Grid};
use crate::npy::{self, NpyError};

include!(concat!(env!("OUT_DIR"), "/barn_data.rs"));

/// Number of worlds in the BARN dataset.
pub const WORLD_COUNT: usize = 300;
/// Side of one grid cell and diameter of one obstacle cylinder, metres.
pub const CELL_SIZE: f64 = 0.15;
/// Radius of every BARN obstacle cylinder, metres.
pub const CYLINDER_RADIUS: f64 = 0.075;
/// World x of row 0's cell centre.
pub const ROW0_X: f64 = -4.425;
/// World y of column 0's cell centre.
pub const COL0_Y: f64 = 5.175;

/// The 50 test worlds of the APPLR/APPLE 250/50 protocol.
pub const TEST_WORLDS: [usize; 50] = [
    0, 8, 17, 19, 27, 32, 41, 47, 48, 57, 64, 69, 76, 78, 88, 93, 100, 104, 112, 118, 123, 129, 133, 138, 144, 150,
    159, 163, 168, 175, 184, 189, 193, 201, 208, 214, 218, 226, 229, 237, 240, 246, 256, 258, 265, 270, 277, 284, 290,
    294,
];

/// The 250 training worlds: every world not in [`TEST_WORLDS`], ascending.
pub fn train_worlds() -> Vec<usize> {
    (0..WORLD_COUNT).filter(|i| !TEST_WORLDS.contains(i)).collect()
}

/// World centre of grid cell `(row, col)`.
pub fn cell_center(cell: Cell) -> [f64; 2] {
    [ROW0_X + CELL_SIZE * cell.0 as f64, COL0_Y + CELL_SIZE * cell.1 as f64]
}

/// The BARN Challenge run protocol (`run.py`): start pose, goal, success radius, time limit.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Protocol {
    /// Robot start pose (x m, y m, yaw rad).
    pub start: Pose2,
    /// Goal position, metres.
    pub goal: [f64; 2],
    /// The run succeeds once the robot is within this distance of the goal, metres.
    pub success_radius: f64,
    /// Time limit, seconds, counted from the moment the robot has moved 0.1 m from the start.
    pub time_limit: f64,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            start: Pose2::new(-2.25, 3.0, std::f64::consts::FRAC_PI_2),
            goal: [-2.25, 13.0],
            success_radius: 1.0,
            time_limit: 100.0,
        }
    }
}

/// The 96 cylinders of the containment corridor in front of the field: a back wall at y = 0.075
/// (30 cylinders) and two side walls at x = −0.075 and x = −4.425 for y = 0.225 … 5.025 (33 each).
pub fn containment_cylinders() -> Vec<Circle> {
    let mut out = Vec::with_capacity(96);
    for k in 0..30 {
        out.push(Circle { x: -0.075 - CELL_SIZE * k as f64, y: 0.075, r: CYLINDER_RADIUS });
    }
    for x in [-0.075, -4.425] {
        for k in 0..33 {
            out.push(Circle { x, y: 0.225 + CELL_SIZE * k as f64, r: CYLINDER_RADIUS });
        }
    }
    out
}

/// The raw `.npy` bytes of BARN grid `i` (panics if `i ≥ 300`; use [`load`] for checked access).
pub fn grid_bytes(i: usize) -> &'static [u8] {
    GRID_FILES[i]
}

/// The raw `.npy` bytes of BARN path `i` (panics if `i ≥ 300`).
pub fn path_bytes(i: usize) -> &'static [u8] {
    PATH_FILES[i]
}

/// An error loading an embedded BARN world.
#[derive(Debug, thiserror::Error)]
pub enum BarnError {
    #[error("BARN world {0} does not exist (valid: 0..=299)")]
    OutOfRange(usize),
    #[error("embedded file {file}: {source}")]
    File { file: String, source: NpyError },
}

/// Grid and A* path of BARN world `i`, read from the embedded `.npy` files.
pub fn load(i: usize) -> Result<(Grid, Vec<Cell>), BarnError> {
    if i >= WORLD_COUNT {
        return Err(BarnError::OutOfRange(i));
    }
    let grid = npy::read_grid(GRID_FILES[i])
        .map_err(|source| BarnError::File { file: format!("grid_files/grid_{i}.npy"), source })?;
    let path = npy::read_path(PATH_FILES[i], grid.rows(), grid.cols())
        .map_err(|source| BarnError::File { file: format!("path_files/path_{i}.npy"), source })?;
    Ok((grid, path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_250_train_50_test_disjoint() {
        let train = train_worlds();
        assert_eq!(train.len(), 250);
        assert!(train.iter().all(|i| !TEST_WORLDS.contains(i)));
        assert!(TEST_WORLDS.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn containment_corridor_has_96_cylinders_at_documented_places() {
        let c = containment_cylinders();
        assert_eq!(c.len(), 96);
        // data/barn/README.md: a back wall at y = 0.075 for x = −0.075 … −4.425 and side walls at
        // x = −0.075 and x = −4.425 for y = 0.225 … 5.025, all on the 0.15 m lattice.
        let on_lattice = |v: f64, first: f64, last: f64| {
            let k = (v - first) / 0.15;
            (k - k.round()).abs() < 1e-9 && v >= first.min(last) - 1e-9 && v <= first.max(last) + 1e-9
        };
        let back = c.iter().filter(|c| (c.y - 0.075).abs() < 1e-12 && on_lattice(c.x, -0.075, -4.425)).count();
        let side = |x: f64| c.iter().filter(|c| (c.x - x).abs() < 1e-12 && on_lattice(c.y, 0.225, 5.025)).count();
        assert_eq!((back, side(-0.075), side(-4.425)), (30, 33, 33));
        assert!(c.iter().all(|c| c.r == 0.075));
        // No cylinder twice: the walls meet without overlapping.
        for (i, a) in c.iter().enumerate() {
            assert!(c[i + 1..].iter().all(|b| (a.x - b.x).hypot(a.y - b.y) > 0.1), "{a:?} twice");
        }
    }

    #[test]
    fn every_embedded_world_loads_with_barn_invariants() {
        for i in 0..WORLD_COUNT {
            let (grid, path) = load(i).unwrap();
            assert_eq!((grid.rows(), grid.cols()), (30, 30));
            assert!((0..30).all(|c| grid.get(0, c) && grid.get(29, c)), "world {i} side walls");
            let f = grid.occupied_fraction();
            assert!((0.09..=0.31).contains(&f), "world {i} fill {f}");
            assert_eq!(path[0], path[1], "world {i}: first cell repeated");
            assert_eq!(path[0].1, 0);
            assert_eq!(path.last().unwrap().1, 29);
        }
        assert!(matches!(load(300), Err(BarnError::OutOfRange(300))));
    }

    #[test]
    fn embedded_copy_matches_shared_barn_when_present() {
        let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/barn");
        if !shared.exists() {
            eprintln!("../shared/barn not present; skipping the comparison");
            return;
        }
        for i in 0..WORLD_COUNT {
            let g = std::fs::read(shared.join(format!("grid_files/grid_{i}.npy"))).unwrap();
            let p = std::fs::read(shared.join(format!("path_files/path_{i}.npy"))).unwrap();
            assert_eq!(g, GRID_FILES[i], "grid_{i}.npy differs from ../shared/barn");
            assert_eq!(p, PATH_FILES[i], "path_{i}.npy differs from ../shared/barn");
        }
        let licence = std::fs::read(shared.join("LICENSE-the-barn-challenge.txt")).unwrap();
        let ours = std::fs::read(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/barn/LICENSE-the-barn-challenge.txt"),
        )
        .unwrap();
        assert_eq!(licence, ours);
    }
}
