//! A generated office floor plan at a real building's scale, for the shipped demo.
//!
//! The building is a rectangle with an outer wall, two long corridors along x joined by three
//! cross corridors (two loops, as in Wean Hall), and rooms of random widths between them and
//! the outer wall. Most rooms have a door onto a corridor and some furniture; some doors are
//! shut. Outside the building is unknown (-1). Values are the probability that a cell is
//! free, as in `wean.dat`: 1 free, 0 wall or furniture.
//!
//! [`Layout::Twin`] makes the same kind of building an exact look-alike of itself: the
//! north half is the south half turned by 180 degrees (corridors, rooms, doors, furniture
//! and pillars), so every pose has a twin, turned about the building's centre, that sees
//! exactly the same scan. One feature breaks the symmetry: two cabinets against the walls of
//! the south corridor, 13-15 m either side of the centre, which the north corridor lacks.
//! A robot in the middle of either long corridor (where the `symmetric` scenario starts)
//! with a laser that sees 8 m cannot tell its corridor from the other one until it has
//! driven a few metres towards either end.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Size and randomness of a floor plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorPlanConfig {
    /// Width of the plan, m.
    pub width_m: f64,
    /// Height of the plan, m.
    pub height_m: f64,
    /// Side of a cell, cm.
    pub resolution_cm: f64,
    /// Seed of the random layout.
    pub seed: u64,
    /// What kind of building.
    pub layout: Layout,
}

/// The kinds of building [`generate`] makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Layout {
    /// An office floor with irregular rooms (the shipped demo's map).
    #[default]
    Office,
    /// The office turned into its own look-alike (see the module's overview): the
    /// `symmetric` scenario's test of global localization.
    Twin,
}

impl Layout {
    /// Every layout, in the order of [`Layout::NAMES`].
    pub const ALL: [Layout; 2] = [Self::Office, Self::Twin];
    /// The layouts' names as the command line spells them.
    pub const NAMES: [&'static str; 2] = ["office", "twin"];

    /// The name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Office => "office",
            Self::Twin => "twin",
        }
    }
}

impl std::str::FromStr for Layout {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| format!("unknown layout {s:?} (expected one of {:?})", Self::NAMES))
    }
}

impl Default for FloorPlanConfig {
    /// 40 m x 25 m at 10 cm: 400 x 250 cells.
    fn default() -> Self {
        Self {
            width_m: 40.0,
            height_m: 25.0,
            resolution_cm: 10.0,
            seed: 2024,
            layout: Layout::Office,
        }
    }
}

/// A generated map in the robotlog convention (`free[y * width + x]`, row 0 = y 0).
#[derive(Clone, Debug, PartialEq)]
pub struct FloorPlan {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Side of a cell, cm.
    pub resolution_cm: f64,
    /// Probability that each cell is free, row-major (row 0 lowest y).
    pub free_probability: Vec<f32>,
}

/// A half-open cell rectangle `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Rect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Rect {
    fn new(x0: usize, y0: usize, x1: usize, y1: usize) -> Self {
        Self {
            x0,
            y0,
            x1: x1.max(x0),
            y1: y1.max(y0),
        }
    }
}

/// The side of a room its door is on.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Side {
    South,
    North,
}

const WALL: f32 = 0.0;
const FREE: f32 = 1.0;
const UNKNOWN: f32 = -1.0;

struct Canvas {
    width: usize,
    height: usize,
    cells: Vec<f32>,
}

impl Canvas {
    fn fill(&mut self, r: Rect, v: f32) {
        for y in r.y0..r.y1.min(self.height) {
            for x in r.x0..r.x1.min(self.width) {
                self.cells[y * self.width + x] = v;
            }
        }
    }

    /// A one-cell wall around the rectangle's border.
    fn outline(&mut self, r: Rect) {
        if r.x1 <= r.x0 || r.y1 <= r.y0 {
            return;
        }
        self.fill(Rect::new(r.x0, r.y0, r.x1, r.y0 + 1), WALL);
        self.fill(Rect::new(r.x0, r.y1 - 1, r.x1, r.y1), WALL);
        self.fill(Rect::new(r.x0, r.y0, r.x0 + 1, r.y1), WALL);
        self.fill(Rect::new(r.x1 - 1, r.y0, r.x1, r.y1), WALL);
    }
}

/// Generates the floor plan. The same config gives the same map.
pub fn generate(config: &FloorPlanConfig) -> FloorPlan {
    let res = config.resolution_cm;
    let cells = |m: f64| (m * 100.0 / res).round() as usize;
    let twin = config.layout == Layout::Twin;
    let (mut width, mut height) = (
        cells(config.width_m).max(60),
        cells(config.height_m).max(60),
    );
    if twin {
        // Even sides, so the turn maps cells onto cells and the centre cross corridor can
        // sit exactly in the middle.
        width += width % 2;
        height += height % 2;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut c = Canvas {
        width,
        height,
        cells: vec![UNKNOWN; width * height],
    };

    // The building: 1 m of unknown around it, a 20 cm outer wall.
    let margin = cells(1.0);
    let outer = Rect::new(margin, margin, width - margin, height - margin);
    c.fill(outer, WALL);
    let inside = Rect::new(outer.x0 + 2, outer.y0 + 2, outer.x1 - 2, outer.y1 - 2);
    c.fill(inside, FREE);

    // Corridors: two along x over the whole building, at about 28% and 70% of its depth.
    let depth = inside.y1 - inside.y0;
    let corridor_w = |rng: &mut ChaCha8Rng| cells(rng.random_range(2.0..2.5));
    let south_w = corridor_w(&mut rng);
    let mut north_w = corridor_w(&mut rng);
    let south_y0 = inside.y0 + depth * 28 / 100 + rng.random_range(0..cells(1.0));
    let mut north_y0 = inside.y0 + depth * 68 / 100 + rng.random_range(0..cells(1.0));
    if twin {
        // The north corridor is the south one turned about the centre.
        north_w = south_w;
        north_y0 = height - (south_y0 + south_w);
    }
    let south = Rect::new(inside.x0, south_y0, inside.x1, south_y0 + south_w);
    let north = Rect::new(inside.x0, north_y0, inside.x1, north_y0 + north_w);
    // Cross corridors join them: near each end and off-centre in the middle, so the two
    // loops differ.
    let span = inside.x1 - inside.x0;
    let cross_xs = [
        inside.x0 + span * 12 / 100 + rng.random_range(0..cells(1.5)),
        inside.x0 + span * 45 / 100 + rng.random_range(0..cells(3.0)),
        inside.x0 + span * 85 / 100 + rng.random_range(0..cells(1.5)),
    ];
    let mut cross: Vec<Rect> = cross_xs
        .iter()
        .map(|&x| Rect::new(x, south.y1, x + corridor_w(&mut rng), north.y0))
        .collect();
    if twin {
        // Cross corridors that are their own turned copies: one in the middle and a pair
        // at the same distance from either end (the south half of each is copied onto the
        // north half of its partner).
        let w = cross[0].x1 - cross[0].x0;
        let w = w - w % 2;
        let x0 = cross[0].x0;
        cross = [x0, (width - w) / 2, width - x0 - w]
            .iter()
            .map(|&x| Rect::new(x, south.y1, x + w, north.y0))
            .collect();
    }

    // Room blocks: south of the south corridor, north of the north corridor, and the parts of
    // the middle band between cross corridors (split into a south and a north row).
    let mut rooms: Vec<(Rect, Side)> = Vec::new();
    let split_row =
        |rng: &mut ChaCha8Rng, block: Rect, door: Side, rooms: &mut Vec<(Rect, Side)>| {
            let mut x = block.x0;
            while x < block.x1 {
                let mut w = cells(rng.random_range(3.0..6.5));
                if block.x1 - x < w + cells(2.5) {
                    w = block.x1 - x;
                }
                rooms.push((Rect::new(x, block.y0, x + w, block.y1), door));
                x += w;
            }
        };
    split_row(
        &mut rng,
        Rect::new(inside.x0, inside.y0, inside.x1, south.y0),
        Side::North,
        &mut rooms,
    );
    split_row(
        &mut rng,
        Rect::new(inside.x0, north.y1, inside.x1, inside.y1),
        Side::South,
        &mut rooms,
    );
    let mut band_x = inside.x0;
    let mid_y = (south.y1 + north.y0) / 2;
    for corridor in cross
        .iter()
        .copied()
        .chain(std::iter::once(Rect::new(inside.x1, 0, inside.x1, 0)))
    {
        if corridor.x0 > band_x + cells(2.0) {
            let lab = rng.random_bool(0.25);
            if lab {
                // One large open room over the whole band, doors on both corridors.
                rooms.push((
                    Rect::new(band_x, south.y1, corridor.x0, north.y0),
                    Side::South,
                ));
                rooms.push((
                    Rect::new(band_x, south.y1, corridor.x0, north.y0),
                    Side::North,
                ));
            } else {
                split_row(
                    &mut rng,
                    Rect::new(band_x, south.y1, corridor.x0, mid_y),
                    Side::South,
                    &mut rooms,
                );
                split_row(
                    &mut rng,
                    Rect::new(band_x, mid_y, corridor.x0, north.y0),
                    Side::North,
                    &mut rooms,
                );
            }
        }
        band_x = corridor.x1;
    }

    // Walls around every room, then doors and furniture.
    for &(room, _) in &rooms {
        c.outline(room);
    }
    for (i, &(room, door)) in rooms.iter().enumerate() {
        let shared_lab =
            i + 1 < rooms.len() && rooms[i + 1].0 == room || i > 0 && rooms[i - 1].0 == room;
        // Most rooms have one door, some a wide opening or a second door, some are shut.
        let kind: f64 = rng.random();
        let widths_m: &[f64] = if shared_lab {
            &[1.6]
        } else if kind < 0.2 {
            &[]
        } else if kind < 0.3 {
            &[2.4]
        } else if kind < 0.4 {
            &[1.0, 1.0]
        } else {
            &[1.1]
        };
        let mut doors = Vec::new();
        for &width_m in widths_m {
            let inner = (room.x1 - room.x0).saturating_sub(4);
            let door_w = cells(width_m + rng.random_range(0.0..0.3)).min(inner);
            let slack = inner - door_w;
            let dx = room.x0
                + 2
                + if slack > 0 {
                    rng.random_range(0..=slack)
                } else {
                    0
                };
            let y = match door {
                Side::South => room.y0,
                Side::North => room.y1 - 1,
            };
            c.fill(Rect::new(dx, y, dx + door_w, y + 1), FREE);
            doors.push((dx, dx + door_w));
        }
        if !(shared_lab && door == Side::North) {
            furnish(&mut c, room, door, &doors, &mut rng, cells(1.0));
        }
    }
    // Keep the corridors clear of room walls that were drawn over them.
    for r in [south, north].iter().chain(cross.iter()) {
        c.fill(*r, FREE);
    }
    // A few pillars along the long corridors' walls, irregularly spaced.
    for r in [south, north] {
        let mut x = r.x0 + cells(rng.random_range(3.0..6.0));
        while x + 3 < r.x1 {
            let y = if rng.random_bool(0.5) { r.y0 } else { r.y1 - 3 };
            c.fill(Rect::new(x, y, x + 3, y + 3), WALL);
            x += cells(rng.random_range(4.0..9.0));
        }
    }
    if twin {
        make_twin(&mut c, south, cells(13.0));
    }
    FloorPlan {
        width,
        height,
        resolution_cm: res,
        free_probability: c.cells,
    }
}

/// Copies the south half onto the north half turned by 180 degrees (in row-major order
/// that turn is the reversal of the cell array), then puts the one asymmetric feature
/// into the south corridor: a cabinet (1.2 m x 0.5 m) against a solid stretch of its wall
/// (no door, no pillar) about `offset` cells either side of the centre.
fn make_twin(c: &mut Canvas, south: Rect, offset: usize) {
    let n = c.cells.len();
    for i in n / 2..n {
        c.cells[i] = c.cells[n - 1 - i];
    }
    let (len, depth) = (12, 5);
    let centre = c.width / 2;
    for side in [-1i64, 1] {
        // Walk outwards from the nominal place to the first stretch of wall with no door,
        // on the corridor's south side, else its north side.
        'search: for shift in 0..c.width / 4 {
            let x0 = (centre as i64 + side * (offset + shift) as i64) as usize - len / 2;
            for (wall_y, y0) in [(south.y0 - 1, south.y0), (south.y1, south.y1 - depth)] {
                let solid = (x0 - 1..x0 + len + 1).all(|x| c.cells[wall_y * c.width + x] == WALL);
                let clear = (y0..y0 + depth)
                    .all(|y| (x0..x0 + len).all(|x| c.cells[y * c.width + x] == FREE));
                if solid && clear {
                    c.fill(Rect::new(x0, y0, x0 + len, y0 + depth), WALL);
                    break 'search;
                }
            }
        }
    }
}

/// Desks, tables and shelves: up to five boxes, against a wall or free-standing, never in
/// the 1.5 m in front of a door (so every open room can be entered).
fn furnish(
    c: &mut Canvas,
    room: Rect,
    door: Side,
    doors: &[(usize, usize)],
    rng: &mut ChaCha8Rng,
    metre: usize,
) {
    let (w, h) = (room.x1 - room.x0, room.y1 - room.y0);
    if w < 3 * metre || h < 3 * metre {
        return;
    }
    let door_y = match door {
        Side::South => room.y0,
        Side::North => room.y1 - 1,
    };
    let keep_clear = |r: &Rect| {
        doors.iter().any(|&(x0, x1)| {
            let zone_x = (x0.saturating_sub(metre / 2), x1 + metre / 2);
            let zone_y = (door_y.saturating_sub(metre * 3 / 2), door_y + metre * 3 / 2);
            r.x0 < zone_x.1 && r.x1 > zone_x.0 && r.y0 < zone_y.1 && r.y1 > zone_y.0
        })
    };
    for _ in 0..rng.random_range(1..=5) {
        let (bw, bh) = match rng.random_range(0..3) {
            // A desk.
            0 => (
                rng.random_range(metre * 8 / 10..=metre * 16 / 10),
                rng.random_range(metre * 5 / 10..=metre * 8 / 10),
            ),
            // A shelf: long and thin, either way round.
            1 if rng.random_bool(0.5) => (
                rng.random_range(metre * 3 / 10..=metre * 5 / 10),
                rng.random_range(metre..=metre * 25 / 10),
            ),
            1 => (
                rng.random_range(metre..=metre * 25 / 10),
                rng.random_range(metre * 3 / 10..=metre * 5 / 10),
            ),
            // A table.
            _ => (
                rng.random_range(metre..=metre * 2),
                rng.random_range(metre * 7 / 10..=metre * 12 / 10),
            ),
        };
        let (bw, bh) = (bw.min(w - 2 * metre), bh.min(h - 2 * metre));
        let x0 = room.x0 + 1 + rng.random_range(0..=(w - 2 - bw));
        let y0 = room.y0 + 1 + rng.random_range(0..=(h - 2 - bh));
        // Snap to the nearest wall unless it is a free-standing table.
        let (x0, y0) = if rng.random_bool(0.7) {
            let gaps = [
                x0 - room.x0 - 1,
                room.x1 - 1 - (x0 + bw),
                y0 - room.y0 - 1,
                room.y1 - 1 - (y0 + bh),
            ];
            match (0..4).min_by_key(|&k| gaps[k]).unwrap_or(0) {
                0 => (room.x0 + 1, y0),
                1 => (room.x1 - 1 - bw, y0),
                2 => (x0, room.y0 + 1),
                _ => (x0, room.y1 - 1 - bh),
            }
        } else {
            (x0, y0)
        };
        let item = Rect::new(x0, y0, x0 + bw, y0 + bh);
        if !keep_clear(&item) {
            c.fill(item, WALL);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_with_corridors_rooms_and_unknown_outside() {
        let config = FloorPlanConfig::default();
        let a = generate(&config);
        assert_eq!(a, generate(&config));
        assert_ne!(a, generate(&FloorPlanConfig { seed: 7, ..config }));
        assert_eq!((a.width, a.height), (400, 250));
        let at = |x: usize, y: usize| a.free_probability[y * a.width + x];
        assert_eq!(at(0, 0), UNKNOWN);
        assert_eq!(at(a.width - 1, a.height / 2), UNKNOWN);
        let free = a.free_probability.iter().filter(|&&v| v == FREE).count() as f64;
        let walls = a.free_probability.iter().filter(|&&v| v == WALL).count() as f64;
        let total = (a.width * a.height) as f64;
        assert!(
            free / total > 0.6 && walls / total > 0.05,
            "free {free} walls {walls}"
        );
        assert!(
            a.free_probability
                .iter()
                .all(|&v| v == FREE || v == WALL || v == UNKNOWN)
        );
    }

    #[test]
    fn the_twin_is_its_own_half_turn_but_for_two_cabinets_in_the_south_corridor() {
        let config = FloorPlanConfig {
            layout: Layout::Twin,
            ..FloorPlanConfig::default()
        };
        let a = generate(&config);
        assert_eq!(a, generate(&config));
        assert_ne!(a, generate(&FloorPlanConfig::default()));
        let n = a.free_probability.len();
        let differ: Vec<usize> = (0..n)
            .filter(|&i| a.free_probability[i] != a.free_probability[n - 1 - i])
            .collect();
        // Each cabinet (12 x 5 cells) is a wall where its twin place is free: both the
        // cabinet's cells and their turned copies differ.
        assert_eq!(differ.len(), 2 * 2 * 12 * 5, "{} cells", differ.len());
        let (w, h) = (a.width, a.height);
        let cabinets: Vec<(usize, usize)> = differ
            .iter()
            .map(|&i| (i % w, i / w))
            .filter(|&(x, y)| y < h / 2 && a.free_probability[y * w + x] == WALL)
            .collect();
        assert_eq!(cabinets.len(), 2 * 12 * 5);
        // One on either side of the centre, at least 10 m from it.
        let centre = w as f64 / 2.0;
        assert!(cabinets.iter().any(|&(x, _)| centre - x as f64 > 100.0));
        assert!(cabinets.iter().any(|&(x, _)| x as f64 - centre > 100.0));
        assert!(
            cabinets
                .iter()
                .all(|&(x, _)| (x as f64 - centre).abs() > 100.0)
        );
    }
}
