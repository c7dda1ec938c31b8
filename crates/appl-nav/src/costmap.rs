//! costmap_2d: the grid, its coordinate conventions, line tracing and polygon filling, exactly as
//! ROS 1 does them (spec §1.1–§1.5, §1.7).

/// Free space.
pub const FREE: u8 = 0;
/// Within the inscribed radius of an obstacle cell.
pub const INSCRIBED: u8 = 253;
/// An obstacle cell.
pub const LETHAL: u8 = 254;
/// Unknown (only with `track_unknown_space`, or cleared by a recovery inside a layer).
pub const NO_INFORMATION: u8 = 255;

/// A 2-D grid of costs with an origin and resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Costmap2D {
    size_x: usize,
    size_y: usize,
    resolution: f64,
    origin: [f64; 2],
    default_value: u8,
    data: Vec<u8>,
}

impl Costmap2D {
    pub fn new(size_x: usize, size_y: usize, resolution: f64, origin: [f64; 2], default_value: u8) -> Self {
        Self { size_x, size_y, resolution, origin, default_value, data: vec![default_value; size_x * size_y] }
    }

    pub fn size_x(&self) -> usize {
        self.size_x
    }
    pub fn size_y(&self) -> usize {
        self.size_y
    }
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }
    pub fn default_value(&self) -> u8 {
        self.default_value
    }

    #[inline]
    pub fn index(&self, mx: usize, my: usize) -> usize {
        my * self.size_x + mx
    }
    #[inline]
    pub fn cost(&self, mx: usize, my: usize) -> u8 {
        self.data[my * self.size_x + mx]
    }
    #[inline]
    pub fn set_cost(&mut self, mx: usize, my: usize, v: u8) {
        self.data[my * self.size_x + mx] = v;
    }

    /// `cellDistance`: `max(0, ceil(d / r))` in f64, rounding error included (1.05 / 0.15 is
    /// 7.000000000000001, so 8 cells).
    pub fn cell_distance(&self, world_dist: f64) -> usize {
        (world_dist / self.resolution).ceil().max(0.0) as usize
    }

    /// `getSizeInMetersX`: `(W − 1 + 0.5)·r` **[quirk]**.
    pub fn size_in_meters_x(&self) -> f64 {
        (self.size_x as f64 - 1.0 + 0.5) * self.resolution
    }
    pub fn size_in_meters_y(&self) -> f64 {
        (self.size_y as f64 - 1.0 + 0.5) * self.resolution
    }

    /// `worldToMap` (checked).
    #[inline]
    pub fn world_to_map(&self, wx: f64, wy: f64) -> Option<(usize, usize)> {
        if wx < self.origin[0] || wy < self.origin[1] {
            return None;
        }
        let mx = ((wx - self.origin[0]) / self.resolution) as usize;
        let my = ((wy - self.origin[1]) / self.resolution) as usize;
        (mx < self.size_x && my < self.size_y).then_some((mx, my))
    }

    /// `worldToMapNoBounds`: truncation toward zero, no checks.
    pub fn world_to_map_no_bounds(&self, wx: f64, wy: f64) -> (i64, i64) {
        (((wx - self.origin[0]) / self.resolution) as i64, ((wy - self.origin[1]) / self.resolution) as i64)
    }

    /// `worldToMapEnforceBounds`: clamped.
    pub fn world_to_map_enforce_bounds(&self, wx: f64, wy: f64) -> (usize, usize) {
        let clamp = |w: f64, o: f64, n: usize| {
            if w < o {
                0
            } else if w >= self.resolution * n as f64 + o {
                n - 1
            } else {
                ((w - o) / self.resolution) as usize
            }
        };
        (clamp(wx, self.origin[0], self.size_x), clamp(wy, self.origin[1], self.size_y))
    }

    /// `mapToWorld`: the cell centre.
    #[inline]
    pub fn map_to_world(&self, mx: usize, my: usize) -> (f64, f64) {
        (self.origin[0] + (mx as f64 + 0.5) * self.resolution, self.origin[1] + (my as f64 + 0.5) * self.resolution)
    }

    /// Resets the window `[x0, xn) × [y0, yn)` to the default value.
    pub fn reset_window(&mut self, x0: usize, y0: usize, xn: usize, yn: usize) {
        let d = self.default_value;
        for y in y0..yn {
            let row = y * self.size_x;
            self.data[row + x0..row + xn].fill(d);
        }
    }

    /// Resets the whole map to the default value.
    pub fn reset_all(&mut self) {
        let d = self.default_value;
        self.data.fill(d);
    }

    /// `updateOrigin` (rolling window): shift by whole cells (truncated toward zero, so the window
    /// lags by up to one cell **[quirk]**), keep the overlap, reset the rest.
    pub fn update_origin(&mut self, new_ox: f64, new_oy: f64) {
        let cx = ((new_ox - self.origin[0]) / self.resolution) as i64;
        let cy = ((new_oy - self.origin[1]) / self.resolution) as i64;
        if cx == 0 && cy == 0 {
            return;
        }
        let new_origin = [self.origin[0] + cx as f64 * self.resolution, self.origin[1] + cy as f64 * self.resolution];
        let (w, h) = (self.size_x as i64, self.size_y as i64);
        let lx = cx.clamp(0, w);
        let ly = cy.clamp(0, h);
        let ux = (cx + w).clamp(0, w);
        let uy = (cy + h).clamp(0, h);
        let (cw, ch) = ((ux - lx) as usize, (uy - ly) as usize);
        let mut keep = vec![0u8; cw * ch];
        for y in 0..ch {
            let src = (ly as usize + y) * self.size_x + lx as usize;
            keep[y * cw..(y + 1) * cw].copy_from_slice(&self.data[src..src + cw]);
        }
        self.reset_all();
        self.origin = new_origin;
        let (sx, sy) = ((lx - cx) as usize, (ly - cy) as usize);
        for y in 0..ch {
            let dst = (sy + y) * self.size_x + sx;
            self.data[dst..dst + cw].copy_from_slice(&keep[y * cw..(y + 1) * cw]);
        }
    }

    /// Traces the costmap_2d Bresenham variant from `(x0, y0)` to `(x1, y1)`, at most
    /// `max_length` cells along the dominant axis, calling `at` on each cell index.
    pub fn raytrace_line(
        &self,
        x0: usize,
        y0: usize,
        x1: usize,
        y1: usize,
        max_length: usize,
        mut at: impl FnMut(usize),
    ) {
        let dx = x1 as i64 - x0 as i64;
        let dy = y1 as i64 - y0 as i64;
        let abs_dx = dx.unsigned_abs() as i64;
        let abs_dy = dy.unsigned_abs() as i64;
        let offset_dx = dx.signum();
        let offset_dy = dy.signum() * self.size_x as i64;
        let mut offset = (y0 * self.size_x + x0) as i64;
        let dist = (dx as f64).hypot(dy as f64);
        let scale = if dist == 0.0 { 1.0 } else { (max_length as f64 / dist).min(1.0) };
        let (abs_da, abs_db, offset_a, offset_b) = if abs_dx >= abs_dy {
            (abs_dx, abs_dy, offset_dx, offset_dy)
        } else {
            (abs_dy, abs_dx, offset_dy, offset_dx)
        };
        let mut error_b = abs_da / 2;
        let end = ((scale * abs_da as f64) as i64).min(abs_da);
        for _ in 0..end {
            at(offset as usize);
            offset += offset_a;
            error_b += abs_db;
            if error_b >= abs_da {
                offset += offset_b;
                error_b -= abs_da;
            }
        }
        at(offset as usize);
    }

    /// Cells of the polygon outline (consecutive vertices, then the closing edge), full lines.
    pub fn polygon_outline_cells(&self, polygon: &[(usize, usize)], cells: &mut Vec<(usize, usize)>) {
        let sx = self.size_x;
        let mut push = |k: usize| cells.push((k % sx, k / sx));
        for w in polygon.windows(2) {
            self.raytrace_line(w[0].0, w[0].1, w[1].0, w[1].1, usize::MAX, &mut push);
        }
        if let (Some(&last), Some(&first)) = (polygon.last(), polygon.first()) {
            self.raytrace_line(last.0, last.1, first.0, first.1, usize::MAX, &mut push);
        }
    }

    /// `setConvexPolygonCost`: fills the polygon (world vertices) with `value`; nothing when any
    /// vertex is off the map.
    pub fn set_convex_polygon_cost(&mut self, polygon: &[[f64; 2]], value: u8, fill: PolygonFill) -> bool {
        let mut map_polygon = Vec::with_capacity(polygon.len());
        for p in polygon {
            match self.world_to_map(p[0], p[1]) {
                Some(c) => map_polygon.push(c),
                None => return false,
            }
        }
        let mut cells = Vec::new();
        self.convex_fill_cells(&map_polygon, &mut cells, fill);
        for (x, y) in cells {
            self.set_cost(x, y, value);
        }
        true
    }

    /// `convexFillCells`: outline, then column fill, replicating costmap_2d's algorithm.
    pub fn convex_fill_cells(&self, polygon: &[(usize, usize)], cells: &mut Vec<(usize, usize)>, fill: PolygonFill) {
        if polygon.len() < 3 {
            return;
        }
        self.polygon_outline_cells(polygon, cells);
        column_fill(cells, fill == PolygonFill::Noetic);
    }
}

/// Which version of costmap_2d's polygon column fill to reproduce.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolygonFill {
    /// navigation 1.16.7 (melodic, the BARN container): each column stops one short of its maximum y.
    #[default]
    Melodic,
    /// noetic-devel: the maximum y is included.
    Noetic,
}

/// The shared column-fill of costmap_2d's `convexFillCells` and base_local_planner's
/// `getFillCells`: sort the outline by x (a stable exchange sort, as the C++ does), then for each
/// column take the pair at the cursor and any further cells of that column, and fill from the
/// smallest to the largest y (`inclusive` decides whether the largest is included).
pub fn column_fill(cells: &mut Vec<(usize, usize)>, inclusive: bool) {
    if cells.is_empty() {
        return;
    }
    let mut i = 0;
    while i + 1 < cells.len() {
        if cells[i].0 > cells[i + 1].0 {
            cells.swap(i, i + 1);
            i = i.saturating_sub(1);
        } else {
            i += 1;
        }
    }
    let outline_len = cells.len();
    let (min_x, max_x) = (cells[0].0, cells[outline_len - 1].0);
    let mut i = 0;
    for x in min_x..=max_x {
        if i + 1 >= outline_len {
            break;
        }
        let (mut min_pt, mut max_pt) =
            if cells[i].1 < cells[i + 1].1 { (cells[i], cells[i + 1]) } else { (cells[i + 1], cells[i]) };
        i += 2;
        while i < outline_len && cells[i].0 == x {
            if cells[i].1 < min_pt.1 {
                min_pt = cells[i];
            } else if cells[i].1 > max_pt.1 {
                max_pt = cells[i];
            }
            i += 1;
        }
        let end = if inclusive { max_pt.1 + 1 } else { max_pt.1 };
        for y in min_pt.1..end {
            cells.push((x, y));
        }
    }
}

/// base_local_planner's line iterator (both endpoints included), as cells.
pub fn line_cells(x0: i64, y0: i64, x1: i64, y1: i64, mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    let deltax = (x1 - x0).abs();
    let deltay = (y1 - y0).abs();
    let (mut x, mut y) = (x0, y0);
    let (mut xinc1, mut xinc2) = if x1 >= x0 { (1, 1) } else { (-1, -1) };
    let (mut yinc1, mut yinc2) = if y1 >= y0 { (1, 1) } else { (-1, -1) };
    // The dominant axis steps every pixel (inc2), the other one when the numerator overflows (inc1).
    if deltax >= deltay {
        xinc1 = 0;
        yinc2 = 0;
    } else {
        xinc2 = 0;
        yinc1 = 0;
    }
    let (den, numadd) = if deltax >= deltay { (deltax, deltay) } else { (deltay, deltax) };
    let (mut num, numpixels) = (den / 2, den);
    for _ in 0..=numpixels {
        if !visit(x, y) {
            return false;
        }
        num += numadd;
        if num >= den {
            num -= den;
            x += xinc1;
            y += yinc1;
        }
        x += xinc2;
        y += yinc2;
    }
    true
}

/// `padFootprint`: move each vertex outward by `padding` along the signs of its coordinates.
pub fn pad_footprint(footprint: &[[f64; 2]], padding: f64) -> Vec<[f64; 2]> {
    let sign = |v: f64| {
        if v < 0.0 {
            -1.0
        } else if v > 0.0 {
            1.0
        } else {
            0.0
        }
    };
    footprint.iter().map(|p| [p[0] + sign(p[0]) * padding, p[1] + sign(p[1]) * padding]).collect()
}

/// `calculateMinAndMaxDistances`: inscribed and circumscribed radii of a footprint polygon.
pub fn footprint_radii(footprint: &[[f64; 2]]) -> (f64, f64) {
    let mut min = f64::MAX;
    let mut max = 0.0f64;
    let n = footprint.len();
    for i in 0..n {
        let p = footprint[i];
        let q = footprint[(i + 1) % n];
        let vertex = p[0].hypot(p[1]);
        let edge = appl_world::geometry::point_segment_dist2([0.0, 0.0], p, q).sqrt();
        min = min.min(vertex).min(edge);
        max = max.max(vertex).max(edge);
    }
    (min, max)
}

/// Rotates and translates a footprint to `(x, y, θ)`.
pub fn oriented_footprint(footprint: &[[f64; 2]], x: f64, y: f64, theta: f64) -> Vec<[f64; 2]> {
    let (s, c) = theta.sin_cos();
    footprint.iter().map(|p| [x + p[0] * c - p[1] * s, y + p[0] * s + p[1] * c]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_distance_has_the_floating_point_rounding_of_ros() {
        let m = Costmap2D::new(10, 10, 0.05, [0.0, 0.0], FREE);
        assert_eq!(m.cell_distance(0.3), 6); // 5.999999999999999
        // The spec's example claims 0.55 / 0.05 = 11.000000000000002; in IEEE f64 it is exactly 11.
        assert_eq!(m.cell_distance(0.55), 11);
        assert_eq!(m.cell_distance(-1.0), 0);
        let coarse = Costmap2D::new(10, 10, 0.15, [0.0, 0.0], FREE);
        assert_eq!(coarse.cell_distance(1.05), 8); // 7.000000000000001
    }

    #[test]
    fn conversions_truncate_toward_zero() {
        let m = Costmap2D::new(200, 200, 0.05, [-5.0, -5.0], FREE);
        assert_eq!(m.world_to_map(-5.0, -5.0), Some((0, 0)));
        assert_eq!(m.world_to_map(-5.01, 0.0), None);
        assert_eq!(m.world_to_map(4.9999, 0.0).unwrap().0, 199);
        assert_eq!(m.world_to_map(5.0, 0.0), None);
        assert_eq!(m.world_to_map_no_bounds(-5.04, 0.0).0, 0); // (ox − r, ox) maps to column 0
        assert_eq!(m.world_to_map_enforce_bounds(100.0, -100.0), (199, 0));
        assert!((m.size_in_meters_x() - 9.975).abs() < 1e-12);
    }

    #[test]
    fn raytrace_visits_start_and_end_and_respects_the_length_limit() {
        let m = Costmap2D::new(20, 20, 0.05, [0.0, 0.0], FREE);
        let mut cells = vec![];
        m.raytrace_line(0, 0, 5, 2, usize::MAX, |k| cells.push((k % 20, k / 20)));
        assert_eq!(cells, vec![(0, 0), (1, 0), (2, 1), (3, 1), (4, 2), (5, 2)]);
        let mut n = 0;
        m.raytrace_line(0, 0, 10, 0, 4, |_| n += 1);
        assert_eq!(n, 5); // 4 steps plus the final visit
    }

    #[test]
    fn rolling_origin_keeps_the_overlap() {
        let mut m = Costmap2D::new(10, 10, 1.0, [0.0, 0.0], FREE);
        m.set_cost(5, 5, LETHAL);
        m.update_origin(2.7, -1.2); // shifts by (2, −1) cells
        assert_eq!(m.origin(), [2.0, -1.0]);
        assert_eq!(m.cost(3, 6), LETHAL);
        assert_eq!(m.data().iter().filter(|&&v| v == LETHAL).count(), 1);
    }

    #[test]
    fn jackal_padded_footprint_radii() {
        let raw = [[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]];
        let padded = pad_footprint(&raw, 0.1);
        let (r_in, r_circ) = footprint_radii(&padded);
        assert!((r_in - 0.265).abs() < 1e-12);
        assert!((r_circ - 0.31f64.hypot(0.265)).abs() < 1e-12);
    }

    #[test]
    fn noetic_fill_lists_each_columns_top_cell_once_more_and_covers_the_same_cells() {
        let m = Costmap2D::new(20, 20, 1.0, [0.0, 0.0], FREE);
        // A triangle whose columns have different tops. Its outline, traced by hand (spec §1.5):
        //   (1,1)→(5,3): (1,1) (2,2) (3,2) (4,3) (5,3)
        //   (5,3)→(1,5): (5,3) (4,4) (3,4) (2,5) (1,5)
        //   (1,5)→(1,1): (1,5) (1,4) (1,3) (1,2) (1,1)
        // so columns 1…5 span y 1–5, 2–5, 2–4, 3–4 and 3–3.
        let triangle = [(1, 1), (5, 3), (1, 5)];
        let fill = |mode| {
            let mut cells = vec![];
            m.convex_fill_cells(&triangle, &mut cells, mode);
            cells
        };
        let (melodic, noetic) = (fill(PolygonFill::Melodic), fill(PolygonFill::Noetic));
        // 15 outline cells, then the column runs: Melodic stops below each top (4 + 3 + 2 + 1 + 0
        // cells), Noetic includes it (one more per column).
        assert_eq!((melodic.len(), noetic.len()), (25, 30));
        let mut extra = noetic.clone();
        for c in &melodic {
            let k = extra.iter().position(|e| e == c).expect("Noetic lists every cell Melodic does");
            extra.remove(k);
        }
        assert_eq!(extra, vec![(1, 5), (2, 5), (3, 4), (4, 4), (5, 3)], "each column's top, once more");
        // Each top is an outline cell already, so both cover the same 15 cells (and a costmap
        // filled with either is the same).
        let covered: std::collections::BTreeSet<(usize, usize)> =
            [(1, 1..=5), (2, 2..=5), (3, 2..=4), (4, 3..=4), (5, 3..=3)]
                .into_iter()
                .flat_map(|(x, ys)| ys.map(move |y| (x, y)))
                .collect();
        assert_eq!(melodic.iter().copied().collect::<std::collections::BTreeSet<_>>(), covered);
        assert_eq!(noetic.iter().copied().collect::<std::collections::BTreeSet<_>>(), covered);
        let world_triangle = [[1.5, 1.5], [5.5, 3.5], [1.5, 5.5]];
        let (mut a, mut b) = (m.clone(), m.clone());
        assert!(a.set_convex_polygon_cost(&world_triangle, LETHAL, PolygonFill::Melodic));
        assert!(b.set_convex_polygon_cost(&world_triangle, LETHAL, PolygonFill::Noetic));
        assert_eq!(a, b);
        assert_eq!(a.data().iter().filter(|&&v| v == LETHAL).count(), 15);
    }
}
