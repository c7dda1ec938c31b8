//! costmap_2d's layered costmap with the Jackal's two plugins: an obstacle layer fed by the laser
//! (marking and ray-trace clearing) and an inflation layer (spec §1.3, §1.5, §1.6).

use crate::costmap::{Costmap2D, FREE, INSCRIBED, LETHAL, NO_INFORMATION, PolygonFill, oriented_footprint};
use serde::{Deserialize, Serialize};

/// One costmap's configuration (units: metres, Hz). Defaults: the Jackal's local costmap.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostmapConfig {
    /// Map size, m (whole metres in ROS 1).
    pub width: f64,
    pub height: f64,
    /// Cell size, m.
    pub resolution: f64,
    /// Origin of a static map, m (the lattice anchor of a rolling one).
    pub origin: [f64; 2],
    /// Follow the robot (`rolling_window`).
    pub rolling_window: bool,
    /// Update rate, Hz.
    pub update_frequency: f64,
    /// Laser returns nearer than this mark obstacles, m.
    pub obstacle_range: f64,
    /// Rays clear free space up to this range, m.
    pub raytrace_range: f64,
    /// Clear the obstacle layer under the robot's footprint.
    pub footprint_clearing_enabled: bool,
    /// `inflation_radius`, m.
    pub inflation_radius: f64,
    /// `cost_scaling_factor`.
    pub cost_scaling_factor: f64,
    /// Which costmap_2d version's polygon fill to reproduce (footprint clearing).
    pub polygon_fill: PolygonFill,
}

impl Default for CostmapConfig {
    fn default() -> Self {
        Self::jackal_local()
    }
}

impl CostmapConfig {
    /// `local_costmap`: 10 × 10 m rolling at 0.05 m, 20 Hz.
    pub fn jackal_local() -> Self {
        Self {
            width: 10.0,
            height: 10.0,
            resolution: 0.05,
            origin: [0.0, 0.0],
            rolling_window: true,
            update_frequency: 20.0,
            obstacle_range: 2.5,
            raytrace_range: 3.0,
            footprint_clearing_enabled: true,
            inflation_radius: 0.30,
            cost_scaling_factor: 10.0,
            polygon_fill: PolygonFill::Melodic,
        }
    }

    /// `global_costmap`: 40 × 40 m static at 0.05 m, origin (−20, −20), 10 Hz (BARN / ros_jackal).
    pub fn jackal_global() -> Self {
        Self {
            width: 40.0,
            height: 40.0,
            origin: [-20.0, -20.0],
            rolling_window: false,
            update_frequency: 10.0,
            ..Self::jackal_local()
        }
    }
}

/// A laser scan projected into the costmap frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LaserPoints {
    /// Sensor origin.
    pub origin: [f64; 2],
    /// One point per valid return (finite and inside the scan's range window).
    pub points: Vec<[f64; 2]>,
}

/// Bounds being grown by the layers (`updateBounds`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min_x: f64,
    pub min_y: f64,
    pub max_x: f64,
    pub max_y: f64,
}

impl Bounds {
    pub const EMPTY: Bounds = Bounds { min_x: 1e30, min_y: 1e30, max_x: -1e30, max_y: -1e30 };
    #[inline]
    fn touch(&mut self, x: f64, y: f64) {
        self.min_x = self.min_x.min(x);
        self.min_y = self.min_y.min(y);
        self.max_x = self.max_x.max(x);
        self.max_y = self.max_y.max(y);
    }
}

/// The obstacle layer: a persistent grid marked and cleared by the laser.
#[derive(Clone, Debug)]
pub struct ObstacleLayer {
    grid: Costmap2D,
    transformed_footprint: Vec<[f64; 2]>,
    extra_bounds: Option<Bounds>,
}

impl ObstacleLayer {
    pub fn grid(&self) -> &Costmap2D {
        &self.grid
    }

    fn update_bounds(
        &mut self,
        cfg: &CostmapConfig,
        robot: [f64; 3],
        footprint: &[[f64; 2]],
        scan: &LaserPoints,
        b: &mut Bounds,
    ) {
        if cfg.rolling_window {
            let g = &self.grid;
            let (ox, oy) = (robot[0] - g.size_in_meters_x() / 2.0, robot[1] - g.size_in_meters_y() / 2.0);
            self.grid.update_origin(ox, oy);
        }
        if let Some(extra) = self.extra_bounds.take() {
            b.touch(extra.min_x, extra.min_y);
            b.touch(extra.max_x, extra.max_y);
        }
        self.raytrace_freespace(cfg, scan, b);
        // Marking.
        let sq_range = cfg.obstacle_range * cfg.obstacle_range;
        for p in &scan.points {
            let (dx, dy) = (p[0] - scan.origin[0], p[1] - scan.origin[1]);
            if dx * dx + dy * dy >= sq_range {
                continue;
            }
            if let Some((mx, my)) = self.grid.world_to_map(p[0], p[1]) {
                self.grid.set_cost(mx, my, LETHAL);
                b.touch(p[0], p[1]);
            }
        }
        // updateFootprint.
        if cfg.footprint_clearing_enabled {
            self.transformed_footprint = oriented_footprint(footprint, robot[0], robot[1], robot[2]);
            for p in &self.transformed_footprint {
                b.touch(p[0], p[1]);
            }
        }
    }

    fn raytrace_freespace(&mut self, cfg: &CostmapConfig, scan: &LaserPoints, b: &mut Bounds) {
        let [ox, oy] = scan.origin;
        let Some((x0, y0)) = self.grid.world_to_map(ox, oy) else {
            return; // sensor origin off the map: skip the whole observation
        };
        let origin = self.grid.origin();
        let res = self.grid.resolution();
        let map_end_x = origin[0] + self.grid.size_x() as f64 * res;
        let map_end_y = origin[1] + self.grid.size_y() as f64 * res;
        b.touch(ox, oy);
        let cell_range = self.grid.cell_distance(cfg.raytrace_range);
        for p in &scan.points {
            let (mut wx, mut wy) = (p[0], p[1]);
            let (a, bb) = (wx - ox, wy - oy);
            if wx < origin[0] {
                let t = (origin[0] - ox) / a;
                wx = origin[0];
                wy = oy + bb * t;
            }
            if wy < origin[1] {
                let t = (origin[1] - oy) / bb;
                wx = ox + a * t;
                wy = origin[1];
            }
            if wx > map_end_x {
                let t = (map_end_x - ox) / a;
                wx = map_end_x - 0.001;
                wy = oy + bb * t;
            }
            if wy > map_end_y {
                let t = (map_end_y - oy) / bb;
                wx = ox + a * t;
                wy = map_end_y - 0.001;
            }
            let Some((x1, y1)) = self.grid.world_to_map(wx, wy) else { continue };
            let data = self.grid.data_mut().as_mut_ptr();
            // The trace stays on the map: both endpoints are on it and the line lies between them.
            let n = self.grid.size_x() * self.grid.size_y();
            self.grid.raytrace_line(x0, y0, x1, y1, cell_range, |k| {
                debug_assert!(k < n);
                // SAFETY: k indexes a cell between two on-map endpoints, so k < n.
                unsafe { *data.add(k) = FREE };
            });
            // updateRaytraceBounds
            let (dx, dy) = (wx - ox, wy - oy);
            let range = cfg.raytrace_range;
            // Well inside the range `min(range / hypot, 1)` is exactly 1 (the margin dwarfs the
            // rounding of the squares and of hypot), so most rays skip the libm call.
            let scale =
                if dx * dx + dy * dy <= range * range * (1.0 - 1e-9) { 1.0 } else { (range / dx.hypot(dy)).min(1.0) };
            b.touch(ox + dx * scale, oy + dy * scale);
        }
    }

    fn update_costs(
        &mut self,
        cfg: &CostmapConfig,
        master: &mut Costmap2D,
        x0: usize,
        y0: usize,
        xn: usize,
        yn: usize,
    ) {
        if cfg.footprint_clearing_enabled {
            let fp = std::mem::take(&mut self.transformed_footprint);
            self.grid.set_convex_polygon_cost(&fp, FREE, cfg.polygon_fill);
            self.transformed_footprint = fp;
        }
        // combination_method 1 (Maximum): skip unknown layer cells; write when master is unknown or
        // lower. Written as a select per cell so that the row loop vectorises.
        let sx = master.size_x();
        let layer = self.grid.data();
        let out = master.data_mut();
        for y in y0..yn {
            let row = y * sx + x0..y * sx + xn;
            for (o, &v) in out[row.clone()].iter_mut().zip(&layer[row]) {
                let old = *o;
                let take = (v != NO_INFORMATION) & ((old == NO_INFORMATION) | (old < v));
                *o = if take { v } else { old };
            }
        }
    }

    /// ClearCostmapRecovery on this layer: every cell outside the open square of side
    /// `reset_distance` around the robot becomes unknown, then the whole map is rebuilt.
    pub fn clear_outside(&mut self, robot: [f64; 2], reset_distance: f64) {
        let g = &mut self.grid;
        let half = reset_distance / 2.0;
        let (sx0, sy0) = g.world_to_map_no_bounds(robot[0] - half, robot[1] - half);
        let (sx1, sy1) = g.world_to_map_no_bounds(robot[0] + half, robot[1] + half);
        for y in 0..g.size_y() {
            for x in 0..g.size_x() {
                let (xi, yi) = (x as i64, y as i64);
                let inside = xi > sx0 && xi < sx1 && yi > sy0 && yi < sy1;
                if !inside {
                    g.set_cost(x, y, NO_INFORMATION);
                }
            }
        }
        let o = g.origin();
        let (w, h) = (g.size_x() as f64 * g.resolution(), g.size_y() as f64 * g.resolution());
        self.extra_bounds = Some(Bounds { min_x: o[0], min_y: o[1], max_x: o[0] + w, max_y: o[1] + h });
    }
}

/// The inflation layer: costs decaying from lethal cells, propagated in distance order.
#[derive(Clone, Debug)]
pub struct InflationLayer {
    inflation_radius: f64,
    cost_scaling_factor: f64,
    inscribed_radius: f64,
    resolution: f64,
    cell_radius: usize,
    /// `(R+2)²` tables indexed `[dx·(R+2) + dy]`.
    distance: Vec<f64>,
    cost: Vec<u8>,
    /// Rank of each distinct distance ≤ R (bins), `u16::MAX` beyond.
    rank: Vec<u16>,
    bins: Vec<Vec<(u32, u16, u16)>>,
    seen: Vec<u32>,
    seen_generation: u32,
    need_reinflation: bool,
    last_bounds: Bounds,
}

impl InflationLayer {
    pub fn new(inflation_radius: f64, cost_scaling_factor: f64, inscribed_radius: f64, resolution: f64) -> Self {
        let mut layer = Self {
            inflation_radius,
            cost_scaling_factor,
            inscribed_radius,
            resolution,
            cell_radius: 0,
            distance: vec![],
            cost: vec![],
            rank: vec![],
            bins: vec![],
            seen: vec![],
            seen_generation: 0,
            need_reinflation: true,
            last_bounds: Bounds::EMPTY,
        };
        layer.compute_caches();
        layer
    }

    /// The cost of a cell `d` cells from the nearest lethal cell (`computeCost`).
    pub fn cost_at(&self, d: f64) -> u8 {
        compute_cost(d, self.resolution, self.inscribed_radius, self.cost_scaling_factor)
    }

    pub fn inflation_radius(&self) -> f64 {
        self.inflation_radius
    }

    /// dynamic_reconfigure of `inflation_radius`: new kernel, and the next update re-inflates the
    /// whole map.
    pub fn set_inflation_radius(&mut self, radius: f64) {
        if radius != self.inflation_radius {
            self.inflation_radius = radius;
            self.compute_caches();
            self.need_reinflation = true;
        }
    }

    fn compute_caches(&mut self) {
        let r = (self.inflation_radius / self.resolution).ceil().max(0.0) as usize;
        self.cell_radius = r;
        let n = r + 2;
        self.distance = vec![0.0; n * n];
        self.cost = vec![0; n * n];
        for i in 0..n {
            for j in 0..n {
                let d = (i as f64).hypot(j as f64);
                self.distance[i * n + j] = d;
                self.cost[i * n + j] = self.cost_at(d);
            }
        }
        let mut distinct: Vec<f64> = self.distance.iter().copied().filter(|&d| d <= r as f64).collect();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        self.rank = self
            .distance
            .iter()
            .map(|d| distinct.binary_search_by(|x| x.total_cmp(d)).map_or(u16::MAX, |k| k as u16))
            .collect();
        self.bins = vec![Vec::new(); distinct.len()];
    }

    fn update_bounds(&mut self, b: &mut Bounds) {
        if self.need_reinflation {
            self.last_bounds = *b;
            let m = f32::MAX as f64;
            *b = Bounds { min_x: -m, min_y: -m, max_x: m, max_y: m };
            self.need_reinflation = false;
        } else {
            let tmp = self.last_bounds;
            self.last_bounds = *b;
            let r = self.inflation_radius;
            *b = Bounds {
                min_x: tmp.min_x.min(b.min_x) - r,
                min_y: tmp.min_y.min(b.min_y) - r,
                max_x: tmp.max_x.max(b.max_x) + r,
                max_y: tmp.max_y.max(b.max_y) + r,
            };
        }
    }

    fn update_costs(&mut self, master: &mut Costmap2D, x0: usize, y0: usize, xn: usize, yn: usize) {
        let r = self.cell_radius;
        if r == 0 {
            return;
        }
        let (sx, sy) = (master.size_x(), master.size_y());
        if self.seen.len() != sx * sy {
            self.seen = vec![0; sx * sy];
            self.seen_generation = 0;
        }
        self.seen_generation = self.seen_generation.wrapping_add(1);
        if self.seen_generation == 0 {
            self.seen.fill(0);
            self.seen_generation = 1;
        }
        let generation = self.seen_generation;
        let min_i = x0.saturating_sub(r);
        let min_j = y0.saturating_sub(r);
        let max_i = (xn + r).min(sx);
        let max_j = (yn + r).min(sy);
        let data = master.data_mut();
        for j in min_j..max_j {
            // Lethal cells are sparse: memchr finds them a vector at a time.
            let row = j * sx + min_i;
            for at in memchr::memchr_iter(LETHAL, &data[row..j * sx + max_i]) {
                self.bins[0].push(((row + at) as u32, (min_i + at) as u16, j as u16));
            }
        }
        let n = r + 2;
        let radius = r as f64;
        for current in 0..self.bins.len() {
            let mut at = 0;
            while at < self.bins[current].len() {
                let (k, src_x, src_y) = self.bins[current][at];
                at += 1;
                let k = k as usize;
                if self.seen[k] == generation {
                    continue;
                }
                self.seen[k] = generation;
                let (mx, my) = (k % sx, k / sx);
                let (dx, dy) = (mx.abs_diff(src_x as usize), my.abs_diff(src_y as usize));
                let cost = self.cost[dx * n + dy];
                let old = data[k];
                data[k] = if old == NO_INFORMATION && cost >= INSCRIBED { cost } else { old.max(cost) };
                let mut enqueue = |nk: usize, nx: usize, ny: usize| {
                    if self.seen[nk] == generation {
                        return;
                    }
                    let cell = nx.abs_diff(src_x as usize) * n + ny.abs_diff(src_y as usize);
                    if self.distance[cell] > radius {
                        return;
                    }
                    let rank = self.rank[cell] as usize;
                    self.bins[rank].push((nk as u32, src_x, src_y));
                };
                if mx > 0 {
                    enqueue(k - 1, mx - 1, my);
                }
                if my > 0 {
                    enqueue(k - sx, mx, my - 1);
                }
                if mx + 1 < sx {
                    enqueue(k + 1, mx + 1, my);
                }
                if my + 1 < sy {
                    enqueue(k + sx, mx, my + 1);
                }
            }
        }
        // Entries pushed into bins already passed are never processed (as with ROS's ordered map).
        for bin in &mut self.bins {
            bin.clear();
        }
    }
}

/// `computeCost` for a distance `d` in cells.
pub fn compute_cost(d: f64, resolution: f64, inscribed_radius: f64, scaling: f64) -> u8 {
    if d == 0.0 {
        LETHAL
    } else if d * resolution <= inscribed_radius {
        INSCRIBED
    } else {
        let factor = (-scaling * (d * resolution - inscribed_radius)).exp();
        ((INSCRIBED - 1) as f64 * factor) as u8
    }
}

/// A costmap with its obstacle and inflation layers (Costmap2DROS + LayeredCostmap).
#[derive(Clone, Debug)]
pub struct LayeredCostmap {
    cfg: CostmapConfig,
    master: Costmap2D,
    obstacles: ObstacleLayer,
    inflation: InflationLayer,
    footprint: Vec<[f64; 2]>,
    /// Cells of the master that may have changed since [`LayeredCostmap::take_dirty`] was last
    /// called: `[x0, xn) × [y0, yn)`.
    dirty: Option<[usize; 4]>,
}

impl LayeredCostmap {
    /// `footprint` is the padded footprint polygon; `inscribed_radius` its inscribed radius.
    pub fn new(cfg: CostmapConfig, footprint: Vec<[f64; 2]>, inscribed_radius: f64) -> Self {
        let w = (cfg.width / cfg.resolution) as usize;
        let h = (cfg.height / cfg.resolution) as usize;
        let master = Costmap2D::new(w, h, cfg.resolution, cfg.origin, FREE);
        let obstacles = ObstacleLayer { grid: master.clone(), transformed_footprint: vec![], extra_bounds: None };
        let inflation =
            InflationLayer::new(cfg.inflation_radius, cfg.cost_scaling_factor, inscribed_radius, cfg.resolution);
        let dirty = Some([0, 0, master.size_x(), master.size_y()]);
        Self { cfg, master, obstacles, inflation, footprint, dirty }
    }

    /// The window of master cells written since the last call (for consumers that cache a
    /// translation of the map, like navfn).
    pub fn take_dirty(&mut self) -> Option<[usize; 4]> {
        self.dirty.take()
    }

    fn mark_dirty(&mut self, w: [usize; 4]) {
        self.dirty = Some(match self.dirty {
            None => w,
            Some(d) => [d[0].min(w[0]), d[1].min(w[1]), d[2].max(w[2]), d[3].max(w[3])],
        });
    }

    pub fn config(&self) -> &CostmapConfig {
        &self.cfg
    }
    pub fn master(&self) -> &Costmap2D {
        &self.master
    }
    /// For navfn's documented side effect on the live global costmap.
    pub fn master_mut(&mut self) -> &mut Costmap2D {
        &mut self.master
    }
    pub fn obstacles(&self) -> &ObstacleLayer {
        &self.obstacles
    }
    pub fn obstacles_mut(&mut self) -> &mut ObstacleLayer {
        &mut self.obstacles
    }
    pub fn footprint(&self) -> &[[f64; 2]] {
        &self.footprint
    }

    /// dynamic_reconfigure of the inflater layer.
    pub fn set_inflation_radius(&mut self, radius: f64) {
        self.cfg.inflation_radius = radius;
        self.inflation.set_inflation_radius(radius);
    }

    /// One `updateMap` at robot pose `(x, y, yaw)` with the latest scan.
    pub fn update(&mut self, robot: [f64; 3], scan: &LaserPoints) {
        if self.cfg.rolling_window {
            let m = &self.master;
            let (ox, oy) = (robot[0] - m.size_in_meters_x() / 2.0, robot[1] - m.size_in_meters_y() / 2.0);
            self.master.update_origin(ox, oy);
        }
        let mut b = Bounds::EMPTY;
        self.obstacles.update_bounds(&self.cfg, robot, &self.footprint, scan, &mut b);
        self.inflation.update_bounds(&mut b);
        let (x0, y0) = self.master.world_to_map_enforce_bounds(b.min_x, b.min_y);
        let (xn, yn) = self.master.world_to_map_enforce_bounds(b.max_x, b.max_y);
        let xn = (xn + 1).min(self.master.size_x());
        let yn = (yn + 1).min(self.master.size_y());
        if xn < x0 || yn < y0 {
            return;
        }
        self.master.reset_window(x0, y0, xn, yn);
        self.obstacles.update_costs(&self.cfg, &mut self.master, x0, y0, xn, yn);
        self.inflation.update_costs(&mut self.master, x0, y0, xn, yn);
        // Inflation seeds up to R outside the window and writes up to R beyond its seeds.
        let reach = 2 * self.inflation.cell_radius + 1;
        let (sx, sy) = (self.master.size_x(), self.master.size_y());
        let window = [x0.saturating_sub(reach), y0.saturating_sub(reach), (xn + reach).min(sx), (yn + reach).min(sy)];
        if self.cfg.rolling_window {
            // The origin may have moved: everything can differ.
            self.mark_dirty([0, 0, sx, sy]);
        } else {
            self.mark_dirty(window);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jackal_footprint() -> (Vec<[f64; 2]>, f64) {
        let raw = [[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]];
        let padded = crate::costmap::pad_footprint(&raw, 0.1);
        let (r_in, _) = crate::costmap::footprint_radii(&padded);
        (padded, r_in)
    }

    /// A static `side × side` m costmap at the origin with the Jackal's local-costmap settings.
    fn static_map(side: f64, fp: Vec<[f64; 2]>, r_in: f64) -> LayeredCostmap {
        let cfg = CostmapConfig {
            rolling_window: false,
            width: side,
            height: side,
            origin: [0.0, 0.0],
            ..CostmapConfig::jackal_local()
        };
        LayeredCostmap::new(cfg, fp, r_in)
    }

    #[test]
    fn inflation_costs_match_the_specs_jackal_table() {
        let (_, r_in) = jackal_footprint();
        let layer = InflationLayer::new(0.3, 10.0, r_in, 0.05);
        assert_eq!(layer.cell_radius, 6);
        assert_eq!(layer.cost_at(0.0), 254);
        assert_eq!(layer.cost_at(5.0990195135927845), 253); // √26 · 0.05 = 0.255 ≤ 0.265
        assert_eq!(layer.cost_at(29f64.sqrt()), 241);
        assert_eq!(layer.cost_at(32f64.sqrt()), 210);
        assert_eq!(layer.cost_at(34f64.sqrt()), 193);
        assert_eq!(layer.cost_at(6.0), 177);
    }

    #[test]
    fn one_obstacle_point_inflates_to_the_radius() {
        let (fp, r_in) = jackal_footprint();
        let mut map = static_map(4.0, fp, r_in);
        // Sensor at (0.5, 2.025), one return at (2.025, 2.025): cell (40, 40).
        let scan = LaserPoints { origin: [0.5, 2.025], points: vec![[2.025, 2.025]] };
        map.update([0.2, 2.0, 0.0], &scan);
        let m = map.master();
        assert_eq!(m.cost(40, 40), LETHAL);
        assert_eq!(m.cost(45, 40), INSCRIBED); // 5 cells = 0.25 m ≤ r_in
        assert_eq!(m.cost(46, 40), 177); // 6 cells = 0.30 m
        assert_eq!(m.cost(47, 40), 0);
        assert_eq!(m.cost(45, 42), 241); // √29 cells
        // The ray from the sensor cleared its way and nothing else is lethal.
        assert_eq!(m.data().iter().filter(|&&v| v == LETHAL).count(), 1);
    }

    #[test]
    fn returns_beyond_obstacle_range_clear_but_do_not_mark() {
        let (fp, r_in) = jackal_footprint();
        let mut map = static_map(6.0, fp, r_in);
        map.update([0.5, 3.0, 0.0], &LaserPoints { origin: [0.5, 3.0], points: vec![[2.5, 3.0]] });
        assert_eq!(map.master().cost(50, 60), LETHAL);
        // 2.75 m away: beyond obstacle_range 2.5, within raytrace_range 3.0 → clears (50, 60).
        map.update([0.5, 3.0, 0.0], &LaserPoints { origin: [0.25, 3.0], points: vec![[3.0, 3.0]] });
        assert_eq!(map.master().cost(50, 60), FREE);
        assert!(map.master().data().iter().all(|&v| v != LETHAL));
    }

    #[test]
    fn changing_the_inflation_radius_reinflates_everything() {
        let (fp, r_in) = jackal_footprint();
        let mut map = static_map(4.0, fp, r_in);
        let scan = LaserPoints { origin: [0.5, 2.025], points: vec![[2.025, 2.025]] };
        map.update([0.2, 2.0, 0.0], &scan);
        assert_eq!(map.master().cost(47, 40), 0);
        assert_eq!(map.master().cost(48, 40), 0);
        // The robot moves 1.6 m away and sees nothing: two updates later the update window (this
        // and the last update's bounds, grown by ρ) no longer reaches the obstacle at (40, 40).
        let away = LaserPoints { origin: [0.5, 0.4], points: vec![] };
        for _ in 0..2 {
            map.update([0.2, 0.4, 0.0], &away);
        }
        map.set_inflation_radius(0.55);
        // Only a re-inflation of the whole map can change the cells around the obstacle now.
        // ρ = 0.55 reaches ceil(0.55 / 0.05) = 11 cells; d cells away costs
        // trunc(252·e^(−10·(0.05·d − 0.265))).
        map.update([0.2, 0.4, 0.0], &away);
        let m = map.master();
        assert_eq!(m.cost(40, 40), LETHAL);
        assert_eq!(m.cost(46, 40), 177); // 0.30 m: the same kernel value as before
        assert_eq!(m.cost(47, 40), 107); // 0.35 m: 252·e^(−0.85) = 107.7
        assert_eq!(m.cost(48, 40), 65); // 0.40 m: 252·e^(−1.35) = 65.3
        assert_eq!(m.cost(51, 40), 14); // 0.55 m: 252·e^(−2.85) = 14.6
        assert_eq!(m.cost(52, 40), 0);
        assert_eq!(m.cost(40, 51), 14); // and in every direction
    }
}
