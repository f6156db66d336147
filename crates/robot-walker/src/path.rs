//! The reference path: a polyline with arc length, closest-point projection, path direction at
//! the closest point and progress, globally or within an arc-length window (for paths that come
//! back near themselves, where the globally closest point can lie on the wrong branch).

use crate::error::GeometryError;
use crate::geometry::Point;

/// The closest point of the reference path to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathProjection {
    /// The closest point on the path.
    pub closest: Point,
    /// Euclidean distance from the query point to `closest` (mm).
    pub distance: f64,
    /// Direction of the path at the closest point (rad, in `(-pi, pi]`). On a segment's interior
    /// this is the segment's direction; at a corner it is the tangent of the circle around the
    /// corner through the query point, which turns continuously from one segment's direction to
    /// the next as the query point moves around the outside of the corner.
    pub direction: f64,
    /// Arc length from the path's start to `closest` (mm): the progress along the path.
    pub progress: f64,
    /// Index of the segment (from vertex `segment` to `segment + 1`) holding `closest`.
    pub segment: usize,
}

/// A validated reference path: at least two points, consecutive points distinct.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferencePath {
    points: Vec<Point>,
    /// Arc length at each vertex; `cumulative[0] == 0`.
    cumulative: Vec<f64>,
    /// Unit direction of each segment.
    tangents: Vec<Point>,
}

impl ReferencePath {
    /// Validates a polyline.
    ///
    /// # Errors
    /// [`GeometryError::EmptyPath`], [`GeometryError::SinglePointPath`],
    /// [`GeometryError::NonFinite`] or [`GeometryError::RepeatedPathPoint`] (two consecutive points
    /// equal, i.e. a zero-length segment).
    ///
    /// ```
    /// use robot_walker::{geometry::Point, path::ReferencePath};
    /// let path = ReferencePath::new(vec![Point::new(0.0, 0.0), Point::new(100.0, 0.0), Point::new(100.0, 50.0)])?;
    /// assert_eq!(path.length(), 150.0);
    /// let p = path.project(Point::new(40.0, 10.0));
    /// assert_eq!((p.distance, p.progress, p.direction), (10.0, 40.0, 0.0));
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn new(points: Vec<Point>) -> Result<Self, GeometryError> {
        match points.len() {
            0 => return Err(GeometryError::EmptyPath),
            1 => return Err(GeometryError::SinglePointPath),
            _ => {}
        }
        if let Some(index) = points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(GeometryError::NonFinite { index });
        }
        let mut cumulative = Vec::with_capacity(points.len());
        let mut tangents = Vec::with_capacity(points.len() - 1);
        cumulative.push(0.0);
        for (i, pair) in points.windows(2).enumerate() {
            let delta = pair[1] - pair[0];
            let length = delta.norm();
            if length <= 0.0 {
                return Err(GeometryError::RepeatedPathPoint { index: i + 1 });
            }
            tangents.push(delta / length);
            cumulative.push(cumulative[i] + length);
        }
        Ok(Self { points, cumulative, tangents })
    }

    /// The vertices of the polyline.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Total arc length (mm).
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// Number of segments (`points().len() - 1`).
    pub fn segment_count(&self) -> usize {
        self.tangents.len()
    }

    /// The point at arc length `s` (clamped to `[0, length]`).
    pub fn point_at(&self, s: f64) -> Point {
        let s = s.clamp(0.0, self.length());
        let j = self.segment_at(s);
        self.points[j] + self.tangents[j] * (s - self.cumulative[j])
    }

    /// Index of the segment holding arc length `s` (clamped).
    fn segment_at(&self, s: f64) -> usize {
        // `partition_point` finds the first vertex with cumulative > s.
        let after = self.cumulative.partition_point(|&c| c <= s);
        after.saturating_sub(1).min(self.segment_count() - 1)
    }

    /// The closest point over the whole path. On ties (equidistant points on different
    /// branches) the one with the smaller arc length wins.
    pub fn project(&self, p: Point) -> PathProjection {
        self.project_segments(p, 0, self.segment_count() - 1)
    }

    /// The closest point among the segments that overlap the arc-length window `[from, to]`
    /// (clamped to the path). Use this when the robot's previous progress is known, so that a
    /// branch of the path that passes close by later (or passed earlier) is not picked.
    ///
    /// ```
    /// use robot_walker::{geometry::Point, path::ReferencePath};
    /// // A hairpin: out along y = 0, back along y = 100.
    /// let path = ReferencePath::new(vec![
    ///     Point::new(0.0, 0.0), Point::new(1000.0, 0.0), Point::new(1000.0, 100.0), Point::new(0.0, 100.0),
    /// ])?;
    /// let robot = Point::new(500.0, 60.0); // nearer the way back
    /// assert_eq!(path.project(robot).progress, 1600.0);
    /// let near_start = path.project_in_window(robot, 300.0, 700.0);
    /// assert_eq!((near_start.progress, near_start.distance), (500.0, 60.0));
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn project_in_window(&self, p: Point, from: f64, to: f64) -> PathProjection {
        let (from, to) = if from <= to { (from, to) } else { (to, from) };
        let first = self.segment_at(from);
        let last = self.segment_at(to);
        // A window boundary exactly on a vertex also admits the segment ending there.
        let first = if first > 0 && self.cumulative[first] >= from { first - 1 } else { first };
        self.project_segments(p, first, last)
    }

    fn project_segments(&self, p: Point, first: usize, last: usize) -> PathProjection {
        let mut best_j = first;
        let mut best_t = 0.0;
        let mut best_d2 = f64::INFINITY;
        for j in first..=last.min(self.segment_count() - 1) {
            let a = self.points[j];
            let length = self.cumulative[j + 1] - self.cumulative[j];
            let t = ((p - a).dot(&self.tangents[j]) / length).clamp(0.0, 1.0);
            let closest = a + self.tangents[j] * (t * length);
            let d2 = (p - closest).norm_squared();
            if d2 < best_d2 {
                (best_j, best_t, best_d2) = (j, t, d2);
            }
        }
        let j = best_j;
        let length = self.cumulative[j + 1] - self.cumulative[j];
        let closest = self.points[j] + self.tangents[j] * (best_t * length);
        // Which interior corner (if any) is the closest point?
        let corner = if best_t >= 1.0 && j + 1 < self.segment_count() {
            Some(j + 1)
        } else if best_t <= 0.0 && j > 0 {
            Some(j)
        } else {
            None
        };
        let tangent = match corner {
            None => self.tangents[j],
            Some(v) => self.corner_tangent(v, p),
        };
        PathProjection {
            closest,
            distance: best_d2.sqrt(),
            direction: tangent.y.atan2(tangent.x),
            progress: self.cumulative[j] + best_t * length,
            segment: j,
        }
    }

    /// Path direction seen from `p` whose closest path point is the interior vertex `v`.
    fn corner_tangent(&self, v: usize, p: Point) -> Point {
        let incoming = self.tangents[v - 1];
        let outgoing = self.tangents[v];
        let bisector = incoming + outgoing;
        let radial = p - self.points[v];
        if radial.norm_squared() > 0.0 {
            let perpendicular = Point::new(-radial.y, radial.x);
            // Orient along the direction of travel.
            let reference = if bisector.norm_squared() > 0.0 { bisector } else { outgoing };
            let sign = if perpendicular.dot(&reference) >= 0.0 { 1.0 } else { -1.0 };
            perpendicular.normalize() * sign
        } else if bisector.norm_squared() > 0.0 {
            bisector.normalize()
        } else {
            outgoing
        }
    }
}

/// Follows a robot along the path in closed loop: each update searches only near the previous
/// progress, so a path that comes back near itself does not make the progress jump branches.
#[derive(Debug, Clone, PartialEq)]
pub struct PathTracker {
    progress: f64,
    best_progress: f64,
    behind: f64,
    ahead: f64,
}

impl PathTracker {
    /// Default search window behind and ahead of the previous progress (mm): several 60 mm
    /// steps, far less than any loop of a sensible path.
    pub const DEFAULT_WINDOW: f64 = 300.0;

    /// A tracker starting at progress `start` (usually `path.project(start_position).progress`)
    /// that searches `[progress - behind, progress + ahead]`.
    ///
    /// ```
    /// use robot_walker::{geometry::Point, path::{PathTracker, ReferencePath}};
    /// let path = ReferencePath::new(vec![
    ///     Point::new(0.0, 0.0), Point::new(1000.0, 0.0), Point::new(1000.0, 100.0), Point::new(0.0, 100.0),
    /// ])?;
    /// let mut tracker = PathTracker::new(0.0, 300.0, 300.0);
    /// for x in [60.0, 120.0, 180.0] {
    ///     tracker.update(&path, Point::new(x, 55.0)); // closer to the return branch
    /// }
    /// assert_eq!(tracker.progress(), 180.0);
    /// # Ok::<(), robot_walker::GeometryError>(())
    /// ```
    pub fn new(start: f64, behind: f64, ahead: f64) -> Self {
        Self { progress: start, best_progress: start, behind: behind.abs(), ahead: ahead.abs() }
    }

    /// Projects `p` within the window around the previous progress and moves the window there.
    pub fn update(&mut self, path: &ReferencePath, p: Point) -> PathProjection {
        let projection = path.project_in_window(p, self.progress - self.behind, self.progress + self.ahead);
        self.progress = projection.progress;
        self.best_progress = self.best_progress.max(projection.progress);
        projection
    }

    /// Progress of the last update (mm).
    pub fn progress(&self) -> f64 {
        self.progress
    }

    /// Largest progress seen so far (mm).
    pub fn best_progress(&self) -> f64 {
        self.best_progress
    }
}
