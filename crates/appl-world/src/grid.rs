//! Occupancy grids in BARN's `[row, col]` convention (`true` = obstacle cell).

use serde::{Deserialize, Serialize};

/// A `rows × cols` obstacle grid stored row-major.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grid {
    rows: usize,
    cols: usize,
    cells: Vec<bool>,
}

/// A grid cell `(row, col)`.
pub type Cell = (usize, usize);

impl Grid {
    /// An all-free grid.
    pub fn new(rows: usize, cols: usize) -> Self {
        Self { rows, cols, cells: vec![false; rows * cols] }
    }

    /// Builds a grid from row-major cells; `None` when the length does not match.
    pub fn from_cells(rows: usize, cols: usize, cells: Vec<bool>) -> Option<Self> {
        (cells.len() == rows * cols).then_some(Self { rows, cols, cells })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }

    #[inline]
    pub fn get(&self, r: usize, c: usize) -> bool {
        self.cells[r * self.cols + c]
    }

    /// Occupancy at signed coordinates; `outside` is returned off the grid.
    #[inline]
    pub fn get_or(&self, r: isize, c: isize, outside: bool) -> bool {
        if r < 0 || c < 0 || r as usize >= self.rows || c as usize >= self.cols {
            outside
        } else {
            self.get(r as usize, c as usize)
        }
    }

    #[inline]
    pub fn set(&mut self, r: usize, c: usize, v: bool) {
        self.cells[r * self.cols + c] = v;
    }

    pub fn cells(&self) -> &[bool] {
        &self.cells
    }

    /// Fraction of occupied cells.
    pub fn occupied_fraction(&self) -> f64 {
        self.cells.iter().filter(|&&v| v).count() as f64 / self.cells.len().max(1) as f64
    }

    /// Dilates obstacles by `k` cells in every direction (a (2k+1)² square), BARN's C-space.
    pub fn dilate_square(&self, k: usize) -> Grid {
        let mut out = Grid::new(self.rows, self.cols);
        for r in 0..self.rows {
            for c in 0..self.cols {
                if self.get(r, c) {
                    for rr in r.saturating_sub(k)..=(r + k).min(self.rows - 1) {
                        for cc in c.saturating_sub(k)..=(c + k).min(self.cols - 1) {
                            out.set(rr, cc, true);
                        }
                    }
                }
            }
        }
        out
    }

    /// True when the obstacle cell has at least one free 8-neighbour or lies on the grid border.
    /// These are the cells the BARN world files contain a cylinder for.
    pub fn is_boundary_obstacle(&self, r: usize, c: usize) -> bool {
        if !self.get(r, c) {
            return false;
        }
        if r == 0 || c == 0 || r + 1 == self.rows || c + 1 == self.cols {
            return true;
        }
        NEIGHBOURS_8.iter().any(|&(dr, dc)| !self.get((r as isize + dr) as usize, (c as isize + dc) as usize))
    }

    /// Renders the grid as text, `#` for obstacles, one line per row.
    pub fn to_text(&self) -> String {
        let mut s = String::with_capacity(self.rows * (self.cols + 1));
        for r in 0..self.rows {
            for c in 0..self.cols {
                s.push(if self.get(r, c) { '#' } else { '.' });
            }
            s.push('\n');
        }
        s
    }

    /// Parses the format of [`Grid::to_text`] (tests and hand-made worlds).
    pub fn from_text(text: &str) -> Option<Grid> {
        let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        let cols = lines.first()?.chars().count();
        let mut cells = Vec::with_capacity(lines.len() * cols);
        for l in &lines {
            if l.chars().count() != cols {
                return None;
            }
            for ch in l.chars() {
                cells.push(match ch {
                    '#' | '1' => true,
                    '.' | '0' => false,
                    _ => return None,
                });
            }
        }
        Grid::from_cells(lines.len(), cols, cells)
    }
}

/// The 8-neighbourhood offsets `(dr, dc)`.
pub const NEIGHBOURS_8: [(isize, isize); 8] = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_obstacles_exclude_blob_interiors() {
        let g = Grid::from_text(
            ".....\n\
             .###.\n\
             .###.\n\
             .###.\n\
             .....",
        )
        .unwrap();
        assert!(!g.is_boundary_obstacle(2, 2));
        assert!(g.is_boundary_obstacle(1, 1));
        assert!(g.is_boundary_obstacle(2, 1));
        assert!(!g.is_boundary_obstacle(0, 0));
    }

    #[test]
    fn dilation_is_a_square() {
        let mut g = Grid::new(7, 7);
        g.set(3, 3, true);
        let d = g.dilate_square(2);
        assert_eq!(d.cells().iter().filter(|&&v| v).count(), 25);
        assert!(d.get(1, 1) && d.get(5, 5) && !d.get(0, 3));
    }
}
