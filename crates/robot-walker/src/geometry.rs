//! World geometry: simple polygons (non-convex allowed), a world of obstacles with point and
//! motion-segment queries, and the reference path with distance, direction and progress.
//!
//! Obstacles are triangulated (ear clipping) into one parry2d [`TriMesh`]; its bounding volume
//! hierarchy makes point and segment queries logarithmic in the number of triangles, so maps with
//! many obstacles stay fast. Nothing of parry leaks out of this module: callers see [`Point`]s
//! (nalgebra) and our own types.

use crate::error::GeometryError;
use parry2d_f64::math::Vector as GlamVector;
use parry2d_f64::query::{PointQuery, Ray, RayCast};
use parry2d_f64::shape::{CompositeShapeRef, TriMesh};

/// A point of the plane, in millimetres.
pub type Point = nalgebra::Vector2<f64>;

/// Twice the signed area of the triangle `(a, b, c)`: positive when counter-clockwise.
fn cross(a: Point, b: Point, c: Point) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Whether `p` lies on the closed segment `[a, b]`, given that the three are collinear.
fn on_collinear_segment(a: Point, b: Point, p: Point) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Whether the closed segments `[a, b]` and `[c, d]` share at least one point (exact predicates
/// on the given coordinates, so touching counts).
pub(crate) fn segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_collinear_segment(c, d, a))
        || (d2 == 0.0 && on_collinear_segment(c, d, b))
        || (d3 == 0.0 && on_collinear_segment(a, b, c))
        || (d4 == 0.0 && on_collinear_segment(a, b, d))
}

/// A simple polygon (edges meet only at shared vertices of neighbouring edges), stored
/// counter-clockwise. Non-convex shapes are fine.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    vertices: Vec<Point>,
}

impl Polygon {
    /// Validates a polygon given by its vertices in order (either orientation; the closing edge
    /// from the last vertex back to the first is implied).
    ///
    /// # Errors
    /// [`GeometryError::TooFewVertices`], [`GeometryError::NonFinite`],
    /// [`GeometryError::RepeatedVertex`], [`GeometryError::ZeroArea`] or
    /// [`GeometryError::SelfIntersecting`].
    ///
    /// ```
    /// use robot_walker::geometry::{Point, Polygon};
    /// let square = Polygon::new(vec![
    ///     Point::new(0.0, 0.0), Point::new(0.0, 10.0), Point::new(10.0, 10.0), Point::new(10.0, 0.0),
    /// ])?;
    /// assert_eq!(square.area(), 100.0); // clockwise input is re-oriented
    /// assert!(square.contains(Point::new(5.0, 5.0)));
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn new(mut vertices: Vec<Point>) -> Result<Self, GeometryError> {
        let n = vertices.len();
        if n < 3 {
            return Err(GeometryError::TooFewVertices { count: n });
        }
        if let Some(index) = vertices.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(GeometryError::NonFinite { index });
        }
        for i in 0..n {
            for j in (i + 1)..n {
                if vertices[i] == vertices[j] {
                    return Err(GeometryError::RepeatedVertex { first: i, second: j });
                }
            }
        }
        // Edges that are not neighbours must be disjoint (checked before the area, so that a
        // bow tie, whose signed area may cancel, is reported as what it is).
        let neighbours = |i: usize, j: usize| j == i + 1 || (i == 0 && j == n - 1);
        for i in 0..n {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            for j in (i + 1)..n {
                if !neighbours(i, j) && segments_intersect(a, b, vertices[j], vertices[(j + 1) % n]) {
                    return Err(GeometryError::SelfIntersecting { first_edge: i, second_edge: j });
                }
            }
        }
        let doubled_area: f64 = (0..n)
            .map(|i| {
                let (a, b) = (vertices[i], vertices[(i + 1) % n]);
                a.x * b.y - b.x * a.y
            })
            .sum();
        // Relative to the bounding box, so a sliver of a large polygon is caught as well.
        let (lo, hi) = bounding_box(&vertices);
        let box_area = (hi.x - lo.x) * (hi.y - lo.y);
        if box_area <= 0.0 || doubled_area.abs() <= 1e-12 * box_area {
            return Err(GeometryError::ZeroArea);
        }
        // Neighbouring edges share exactly their common vertex; collinear and folding back onto
        // each other (a spike) they overlap.
        for i in 0..n {
            let j = (i + 1) % n;
            let (p, shared, q) = (vertices[i], vertices[j], vertices[(j + 1) % n]);
            if cross(p, shared, q) == 0.0 && (p - shared).dot(&(q - shared)) > 0.0 {
                let (first_edge, second_edge) = if j == 0 { (0, n - 1) } else { (i, j) };
                return Err(GeometryError::SelfIntersecting { first_edge, second_edge });
            }
        }
        if doubled_area < 0.0 {
            vertices.reverse();
        }
        Ok(Self { vertices })
    }

    /// The vertices, counter-clockwise.
    pub fn vertices(&self) -> &[Point] {
        &self.vertices
    }

    /// The enclosed area (mm^2).
    pub fn area(&self) -> f64 {
        let n = self.vertices.len();
        0.5 * (0..n)
            .map(|i| {
                let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
                a.x * b.y - b.x * a.y
            })
            .sum::<f64>()
    }

    /// Point-in-polygon by the crossing rule, directly on the vertices (O(n)); the world uses the
    /// triangulation and its BVH instead, this is the independent reference.
    pub fn contains(&self, p: Point) -> bool {
        let n = self.vertices.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            if (a.y > p.y) != (b.y > p.y) {
                let x_cross = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                if p.x < x_cross {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// The vertices with exactly collinear middle vertices dropped (they cannot be ear tips).
    fn without_collinear_vertices(&self) -> Vec<Point> {
        let n = self.vertices.len();
        (0..n)
            .filter(|&i| {
                let prev = self.vertices[(i + n - 1) % n];
                let next = self.vertices[(i + 1) % n];
                cross(prev, self.vertices[i], next) != 0.0
            })
            .map(|i| self.vertices[i])
            .collect()
    }
}

fn bounding_box(points: &[Point]) -> (Point, Point) {
    let mut lo = Point::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Point::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

fn to_glam(p: Point) -> GlamVector {
    GlamVector::new(p.x, p.y)
}

/// Where a motion segment first meets an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentHit {
    /// Index of the obstacle hit.
    pub obstacle: usize,
    /// Fraction of the segment travelled before the contact, in `[0, 1]` (0: starts inside).
    pub fraction: f64,
}

/// The obstacles of a scenario, with fast point and motion-segment queries.
#[derive(Clone)]
pub struct World {
    obstacles: Vec<Polygon>,
    /// All obstacles' triangles in one mesh (with its BVH); `None` when there are no obstacles.
    mesh: Option<TriMesh>,
    /// Obstacle index of each mesh triangle.
    triangle_owner: Vec<usize>,
    /// Bounding box of every obstacle.
    boxes: Vec<(Point, Point)>,
    /// Lower bounds of the distance to the obstacles on a grid, built on the first query: a
    /// point (or a segment start) farther from every obstacle than the query can reach is
    /// answered without the exact test, with the answer the exact test gives.
    clearance: std::sync::OnceLock<Clearance>,
}

/// Cells of the clearance grid over the obstacles' bounding box (square cells; margins come on
/// top), so that long thin maps get cells as fine as compact ones.
const CLEARANCE_CELLS: f64 = 65_536.0;
/// Cells times obstacle vertices at most for building the grid (each cell's distance visits
/// the edges of the obstacles near it): huge worlds get a coarser grid, never a long build.
const CLEARANCE_BUILD_WORK: f64 = 2e8;
/// Cells at least, however large the world.
const CLEARANCE_MIN_CELLS: f64 = 1024.0;
/// Cells per side at most.
const CLEARANCE_MAX_SIDE: usize = 4096;
/// Margin of the grid around the obstacles' bounding box, in cells.
const CLEARANCE_MARGIN_CELLS: usize = 8;
/// Worlds with at most this many obstacles answer [`World::segment_collides`] by testing the
/// edges of every obstacle whose bounding box meets the segment's; larger ones by the ray cast
/// through the triangulation's bounding volume hierarchy.
pub const DIRECT_SEGMENT_TEST_OBSTACLES: usize = 64;
/// Halvings of a segment whose midpoint clearance is too small before the exact test runs.
const CLEARANCE_SPLITS: u32 = 3;

/// A uniform grid of lower bounds on the distance from any point of a cell to the nearest
/// obstacle (the exact distance from the cell's centre minus half its diagonal, minus a
/// rounding allowance; zero where the centre is inside). Outside the grid, the distance to
/// the grid's rectangle plus its margin bounds it (every obstacle lies at least `margin`
/// inside the rectangle).
#[derive(Debug, Clone)]
struct Clearance {
    origin: Point,
    cell: f64,
    inverse_cell: f64,
    nx: usize,
    ny: usize,
    margin: f64,
    lower: Vec<f64>,
}

impl Clearance {
    fn build(obstacles: &[Polygon], boxes: &[(Point, Point)], inside: impl Fn(Point) -> bool) -> Self {
        let (mut lo, mut hi) = (Point::repeat(f64::INFINITY), Point::repeat(f64::NEG_INFINITY));
        for v in obstacles.iter().flat_map(|o| o.vertices()) {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        let size = hi - lo;
        let usable = (CLEARANCE_MAX_SIDE - 2 * CLEARANCE_MARGIN_CELLS) as f64;
        let vertices = obstacles.iter().map(|o| o.vertices().len()).sum::<usize>().max(1) as f64;
        let cells = (CLEARANCE_BUILD_WORK / vertices).clamp(CLEARANCE_MIN_CELLS, CLEARANCE_CELLS);
        let cell = (size.x * size.y / cells).sqrt().max(size.max() / usable);
        let cell = if cell > 0.0 && cell.is_finite() { cell } else { size.max().max(1.0) };
        let margin = CLEARANCE_MARGIN_CELLS as f64 * cell;
        let origin = lo - Point::repeat(margin);
        let cells_for =
            |len: f64| ((len + 2.0 * margin) / cell).ceil().clamp(1.0, CLEARANCE_MAX_SIDE as f64) as usize;
        let (nx, ny) = (cells_for(hi.x - lo.x), cells_for(hi.y - lo.y));
        let half_diagonal = 0.5 * cell * std::f64::consts::SQRT_2;
        let scale = lo.abs().max().max(hi.abs().max()).max(cell);
        let mut lower = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let c = origin + Point::new((i as f64 + 0.5) * cell, (j as f64 + 0.5) * cell);
                let d = if inside(c) { 0.0 } else { boundary_distance(obstacles, boxes, c) };
                // The allowance covers the rounding of the distance and of the cell lookup.
                lower.push((d - half_diagonal - 1e-9 * scale).max(0.0));
            }
        }
        Self { origin, cell, inverse_cell: 1.0 / cell, nx, ny, margin, lower }
    }

    /// A lower bound of the distance from `p` (finite) to every obstacle.
    fn lower_bound(&self, p: Point) -> f64 {
        let q = (p - self.origin) * self.inverse_cell;
        // Truncation is the floor for q >= 0 (and saturates far outside); a point that
        // rounding puts into a neighbouring cell is within the allowance of its bound.
        if q.x >= 0.0 && q.y >= 0.0 {
            let (i, j) = (q.x as usize, q.y as usize);
            if i < self.nx && j < self.ny {
                return self.lower[j * self.nx + i];
            }
        }
        let size = Point::new(self.nx as f64, self.ny as f64) * self.cell;
        let outside = (self.origin - p).sup(&(p - self.origin - size)).sup(&Point::zeros());
        // Outside the rectangle by `outside.norm()`, and the obstacles are `margin` inside it
        // (less the rounding allowance).
        (outside.norm() + self.margin * (1.0 - 1e-9) - 1e-9 * self.cell).max(0.0)
    }
}

/// Distance from `p` to the nearest obstacle edge (the distance to the obstacles for a point
/// outside all of them), skipping polygons whose bounding box is already farther.
fn boundary_distance(obstacles: &[Polygon], boxes: &[(Point, Point)], p: Point) -> f64 {
    let mut best = f64::INFINITY;
    for (polygon, (lo, hi)) in obstacles.iter().zip(boxes) {
        let gap = (lo - p).sup(&(p - hi)).sup(&Point::zeros()).norm();
        if gap >= best {
            continue;
        }
        let v = polygon.vertices();
        for k in 0..v.len() {
            let (a, b) = (v[k], v[(k + 1) % v.len()]);
            let ab = b - a;
            let t = if ab.norm_squared() > 0.0 {
                ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            best = best.min((p - (a + ab * t)).norm());
        }
    }
    best
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("obstacles", &self.obstacles)
            .field("triangles", &self.triangle_owner.len())
            .finish()
    }
}

impl World {
    /// Triangulates the obstacles and builds the acceleration structure.
    ///
    /// # Errors
    /// [`GeometryError::Triangulation`] if ear clipping fails on a polygon (validated simple
    /// polygons always triangulate; this guards against numerically extreme inputs).
    ///
    /// ```
    /// use robot_walker::geometry::{Point, Polygon, World};
    /// let wall = Polygon::new(vec![
    ///     Point::new(100.0, -50.0), Point::new(101.0, -50.0), Point::new(101.0, 50.0), Point::new(100.0, 50.0),
    /// ])?;
    /// let world = World::new(vec![wall])?;
    /// // A 60 mm step across the 1 mm wall is caught although both end points are free.
    /// assert!(world.segment_hit(Point::new(70.0, 0.0), Point::new(130.0, 0.0)).is_some());
    /// assert!(world.obstacle_at(Point::new(70.0, 0.0)).is_none());
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn new(obstacles: Vec<Polygon>) -> Result<Self, GeometryError> {
        let mut vertices = Vec::new();
        let mut indices: Vec<[u32; 3]> = Vec::new();
        let mut triangle_owner = Vec::new();
        for (index, polygon) in obstacles.iter().enumerate() {
            let outline = polygon.without_collinear_vertices();
            let single = TriMesh::from_polygon(outline.iter().copied().map(to_glam).collect())
                .ok_or(GeometryError::Triangulation { obstacle: index })?;
            let offset = u32::try_from(vertices.len()).map_err(|_| GeometryError::TooLarge)?;
            vertices.extend_from_slice(single.vertices());
            for tri in single.indices() {
                indices.push([tri[0] + offset, tri[1] + offset, tri[2] + offset]);
                triangle_owner.push(index);
            }
        }
        let mesh = if indices.is_empty() {
            None
        } else {
            Some(TriMesh::new(vertices, indices).map_err(|_| GeometryError::Triangulation { obstacle: 0 })?)
        };
        let boxes = obstacles.iter().map(|o| bounding_box(o.vertices())).collect();
        Ok(Self { obstacles, mesh, triangle_owner, boxes, clearance: std::sync::OnceLock::new() })
    }

    /// A lower bound of the distance from `p` to every obstacle, from a grid built on the
    /// first call (so it is exact to within a grid cell): a motion segment from `p` shorter
    /// than this cannot touch an obstacle. `0` for a non-finite point; infinite without
    /// obstacles.
    ///
    /// ```
    /// use robot_walker::geometry::{Point, Polygon, World};
    /// let block = Polygon::new(vec![
    ///     Point::new(0.0, 0.0), Point::new(100.0, 0.0), Point::new(100.0, 100.0), Point::new(0.0, 100.0),
    /// ])?;
    /// let world = World::new(vec![block])?;
    /// let c = world.clearance(Point::new(300.0, 50.0));
    /// assert!(c <= 200.0 && c > 190.0);
    /// assert_eq!(world.clearance(Point::new(50.0, 50.0)), 0.0);
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn clearance(&self, p: Point) -> f64 {
        if self.mesh.is_none() {
            return f64::INFINITY;
        }
        if !(p.x.is_finite() && p.y.is_finite()) {
            return 0.0;
        }
        self.clearance_at(p)
    }

    /// Whether the grid shows that the finite segment `[a, b]` touches no obstacle, halving it
    /// up to `splits` times where its midpoint is too close.
    fn clear_by_grid(&self, a: Point, b: Point, splits: u32) -> bool {
        let mid = (a + b) * 0.5;
        let c = self.clearance_at(mid);
        if c > 0.5 * (b - a).norm() * (1.0 + 1e-12) {
            return true;
        }
        splits > 0
            && c > 0.0
            && self.clear_by_grid(a, mid, splits - 1)
            && self.clear_by_grid(mid, b, splits - 1)
    }

    /// [`clearance`](Self::clearance) of a finite point in a world with obstacles.
    fn clearance_at(&self, p: Point) -> f64 {
        let grid = self.clearance.get_or_init(|| {
            Clearance::build(&self.obstacles, &self.boxes, |c| match &self.mesh {
                Some(mesh) => mesh.contains_local_point(to_glam(c)),
                None => false,
            })
        });
        grid.lower_bound(p)
    }

    /// The exact distance from the finite point `p` to the nearest obstacle (0 inside one,
    /// infinite without obstacles); the clearance grid answers points far from every obstacle
    /// with its lower bound when that already exceeds `enough`.
    pub(crate) fn obstacle_distance_at_least(&self, p: Point, enough: f64) -> f64 {
        if self.mesh.is_none() {
            return f64::INFINITY;
        }
        let lower = self.clearance_at(p);
        if lower > enough {
            return lower;
        }
        if self.is_in_obstacle(p) { 0.0 } else { boundary_distance(&self.obstacles, &self.boxes, p) }
    }

    /// The obstacles, as given (counter-clockwise).
    pub fn obstacles(&self) -> &[Polygon] {
        &self.obstacles
    }

    /// Number of triangles of the triangulation (for diagnostics).
    pub fn triangle_count(&self) -> usize {
        self.triangle_owner.len()
    }

    /// The obstacle containing `p` (boundary counts as inside), if any.
    ///
    /// ```
    /// use robot_walker::geometry::{Point, Polygon, World};
    /// let block = Polygon::new(vec![Point::new(0.0, 0.0), Point::new(10.0, 0.0), Point::new(0.0, 10.0)])?;
    /// let world = World::new(vec![block])?;
    /// assert_eq!(world.obstacle_at(Point::new(1.0, 1.0)), Some(0));
    /// assert_eq!(world.obstacle_at(Point::new(9.0, 9.0)), None);
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn obstacle_at(&self, p: Point) -> Option<usize> {
        let mesh = self.mesh.as_ref()?;
        if !(p.x.is_finite() && p.y.is_finite()) || self.clearance_at(p) > 0.0 {
            return None;
        }
        let triangle = CompositeShapeRef(mesh).contains_local_point(to_glam(p))?;
        self.triangle_owner.get(usize::try_from(triangle).ok()?).copied()
    }

    /// Whether `p` is inside (or on the boundary of) any obstacle.
    pub fn is_in_obstacle(&self, p: Point) -> bool {
        match &self.mesh {
            Some(mesh) if p.x.is_finite() && p.y.is_finite() => {
                self.clearance_at(p) <= 0.0 && mesh.contains_local_point(to_glam(p))
            }
            _ => false,
        }
    }

    /// The first contact of the straight motion from `from` to `to` with an obstacle, if any.
    /// The whole segment is tested (not only its end point), so a step cannot tunnel through a
    /// wall thinner than the step. A segment with a non-finite end point is nowhere and hits
    /// nothing: check states for finiteness before (the value function counts them as
    /// collisions).
    ///
    /// ```
    /// use robot_walker::geometry::{Point, Polygon, World};
    /// let block = Polygon::new(vec![
    ///     Point::new(10.0, -5.0), Point::new(20.0, -5.0), Point::new(20.0, 5.0), Point::new(10.0, 5.0),
    /// ])?;
    /// let world = World::new(vec![block])?;
    /// let hit = world.segment_hit(Point::new(0.0, 0.0), Point::new(40.0, 0.0)).unwrap();
    /// assert_eq!(hit.obstacle, 0);
    /// assert!((hit.fraction - 0.25).abs() < 1e-9);
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn segment_hit(&self, from: Point, to: Point) -> Option<SegmentHit> {
        let mesh = self.mesh.as_ref()?;
        // Every point of a segment is within half its length of its midpoint: farther from every
        // obstacle than that, it touches none. Segments (or all their halves, quarters, ...)
        // that pass are answered from the grid, the common case; the others by the exact test.
        if from.x.is_finite()
            && from.y.is_finite()
            && to.x.is_finite()
            && to.y.is_finite()
            && self.clear_by_grid(from, to, CLEARANCE_SPLITS)
        {
            return None;
        }
        self.exact_segment_hit(mesh, from, to)
    }

    /// [`segment_hit`](Self::segment_hit) without the grid: the start's containment, the ray
    /// cast, the end's containment.
    fn exact_segment_hit(&self, mesh: &TriMesh, from: Point, to: Point) -> Option<SegmentHit> {
        if let Some(obstacle) = self.obstacle_at(from) {
            return Some(SegmentHit { obstacle, fraction: 0.0 });
        }
        let direction = to - from;
        if direction.norm_squared() > 0.0 {
            let ray = Ray::new(to_glam(from), to_glam(direction));
            if let Some(hit) = mesh.cast_local_ray_and_get_normal(&ray, 1.0, true) {
                let triangle = usize::try_from(hit.subshape).ok();
                let fraction = hit.time_of_impact.clamp(0.0, 1.0);
                let obstacle = triangle
                    .and_then(|t| self.triangle_owner.get(t).copied())
                    .or_else(|| self.obstacle_at(from + direction * fraction))
                    .unwrap_or(0);
                return Some(SegmentHit { obstacle, fraction });
            }
        }
        // The ray cast excludes a contact exactly at its end; the end point test covers it.
        self.obstacle_at(to).map(|obstacle| SegmentHit { obstacle, fraction: 1.0 })
    }

    /// Whether the straight motion from `from` to `to` touches any obstacle: the question of
    /// [`segment_hit`](Self::segment_hit) without the contact point, answered with exact
    /// orientation predicates on the obstacles' edges where the grid cannot (a segment that
    /// starts outside every obstacle touches one exactly when it meets one of its edges), with
    /// the ray cast only for worlds of more than [`DIRECT_SEGMENT_TEST_OBSTACLES`] obstacles.
    /// Non-finite end points touch nothing, as for `segment_hit`.
    ///
    /// ```
    /// use robot_walker::geometry::{Point, Polygon, World};
    /// let wall = Polygon::new(vec![
    ///     Point::new(100.0, -50.0), Point::new(101.0, -50.0), Point::new(101.0, 50.0), Point::new(100.0, 50.0),
    /// ])?;
    /// let world = World::new(vec![wall])?;
    /// assert!(world.segment_collides(Point::new(70.0, 0.0), Point::new(130.0, 0.0)));
    /// assert!(world.segment_collides(Point::new(70.0, 50.0), Point::new(130.0, 50.0))); // grazes the top edge
    /// assert!(!world.segment_collides(Point::new(70.0, 51.0), Point::new(130.0, 51.0)));
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn segment_collides(&self, from: Point, to: Point) -> bool {
        let Some(mesh) = &self.mesh else { return false };
        if !(from.x.is_finite() && from.y.is_finite() && to.x.is_finite() && to.y.is_finite()) {
            return false;
        }
        if self.clear_by_grid(from, to, CLEARANCE_SPLITS) {
            return false;
        }
        if self.obstacles.len() > DIRECT_SEGMENT_TEST_OBSTACLES {
            return self.exact_segment_hit(mesh, from, to).is_some();
        }
        if self.obstacle_at(from).is_some() {
            return true;
        }
        let (lo, hi) = (from.inf(&to), from.sup(&to));
        self.obstacles.iter().zip(&self.boxes).any(|(polygon, (blo, bhi))| {
            let disjoint = hi.x < blo.x || hi.y < blo.y || lo.x > bhi.x || lo.y > bhi.y;
            !disjoint && {
                let v = polygon.vertices();
                (0..v.len()).any(|k| segments_intersect(from, to, v[k], v[(k + 1) % v.len()]))
            }
        })
    }
}
