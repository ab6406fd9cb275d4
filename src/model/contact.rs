//! Signed distance of a point to a wall polyline (2D, in a sagittal plane).

use super::mesh::{Wall, V2};

/// Signed distance (positive on the tract side, i.e. left of the direction of travel) and the
/// unit normal pointing into the tract at the closest point.
pub fn signed_distance(wall: &Wall, p: V2) -> (f64, V2) {
    let pts = &wall.points;
    // Closest segment by squared distance; the normal is worked out for the winner only.
    let mut best = (f64::INFINITY, 0usize, 0.0f64, V2::zeros());
    for i in 0..pts.len() - 1 {
        let (a, b) = (pts[i], pts[i + 1]);
        let e = b - a;
        let len2 = e.norm_squared();
        let s = if len2 > 0.0 {
            ((p - a).dot(&e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let c = a + e * s;
        let dist2 = (p - c).norm_squared();
        if dist2 < best.0 {
            best = (dist2, i, s, c);
        }
    }
    let (dist2, i, s, c) = best;
    finish(pts, p, dist2, i, s, c)
}

/// One wall segment with the quantities [`signed_distance`] derives from its end points.
#[derive(Debug, Clone, Copy)]
struct IndexedSegment {
    a: V2,
    e: V2,
    len2: f64,
    lo: V2,
    hi: V2,
}

/// A wall prepared for repeated [`signed_distance`] queries: the segments' edge vectors and
/// bounding boxes are computed once, and the closest-segment search computes the exact
/// distance only for segments whose box can beat the best one so far (most of a tongue
/// node's 19 segments are far away). Bitwise the result of [`signed_distance`] (tested):
/// the same arithmetic for every segment it does not skip, and a skipped segment could not
/// have become the closest one.
#[derive(Debug, Clone)]
pub struct WallIndex {
    wall: Wall,
    segments: Vec<IndexedSegment>,
    /// Every point finite (and at least one segment): the pruned search applies.
    pruned: bool,
}

impl WallIndex {
    /// Prepare `wall` (segment vectors and bounding boxes, computed once).
    pub fn new(wall: &Wall) -> WallIndex {
        let pts = &wall.points;
        let segments: Vec<IndexedSegment> = pts
            .windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let e = b - a;
                IndexedSegment {
                    a,
                    e,
                    len2: e.norm_squared(),
                    lo: V2::new(a.x.min(b.x), a.y.min(b.y)),
                    hi: V2::new(a.x.max(b.x), a.y.max(b.y)),
                }
            })
            .collect();
        let pruned = !segments.is_empty() && pts.iter().all(|p| p.x.is_finite() && p.y.is_finite());
        WallIndex {
            wall: wall.clone(),
            segments,
            pruned,
        }
    }

    /// [`signed_distance`] to this wall.
    pub fn signed_distance(&self, p: V2) -> (f64, V2) {
        if !(self.pruned && p.x.is_finite() && p.y.is_finite()) {
            return signed_distance(&self.wall, p);
        }
        let segs = &self.segments;
        // Squared distance from p to a segment's bounding box: a lower bound of its distance
        // to the segment. Plain comparisons rather than `f64::max`: every value is finite
        // here, and they compile to bare max instructions without the NaN handling.
        let larger = |a: f64, b: f64| if a > b { a } else { b };
        let bound = |g: &IndexedSegment| {
            let dx = larger(larger(g.lo.x - p.x, p.x - g.hi.x), 0.0);
            let dy = larger(larger(g.lo.y - p.y, p.y - g.hi.y), 0.0);
            dx * dx + dy * dy
        };
        let mut first = 0;
        let mut nearest = f64::INFINITY;
        for (i, g) in segs.iter().enumerate() {
            let b = bound(g);
            if b < nearest {
                nearest = b;
                first = i;
            }
        }
        let exact = |i: usize| {
            let g = &segs[i];
            let s = if g.len2 > 0.0 {
                ((p - g.a).dot(&g.e) / g.len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let c = g.a + g.e * s;
            ((p - c).norm_squared(), s, c)
        };
        // Start from the segment with the nearest box, then visit the others; the winner is
        // the first segment (lowest index) of least squared distance, as in the plain scan.
        let (d2, s, c) = exact(first);
        let mut best = (d2, first, s, c);
        for i in 0..segs.len() {
            // Skip only when the box is clearly farther than the best distance: the slack
            // covers the rounding of both computed distances (~1e-15 cm at these sizes).
            // (Recomputing the bound is cheaper than storing it.)
            if i == first || bound(&segs[i]) > best.0 * (1.0 + 1e-6) + 1e-18 {
                continue;
            }
            let (d2, s, c) = exact(i);
            if d2 < best.0 || (d2 == best.0 && i < best.1) {
                best = (d2, i, s, c);
            }
        }
        let (dist2, i, s, c) = best;
        finish(&self.wall.points, p, dist2, i, s, c)
    }
}

/// The signed distance and normal from the closest segment `i` (parameter `s`, point `c`).
fn finish(pts: &[V2], p: V2, dist2: f64, i: usize, s: f64, c: V2) -> (f64, V2) {
    let left_normal = |i: usize| {
        let d = pts[i + 1] - pts[i];
        let n = V2::new(-d.y, d.x);
        let len = n.norm();
        if len > 0.0 {
            n / len
        } else {
            V2::new(0.0, 1.0)
        }
    };
    // At a vertex the side is decided by the average of the adjacent normals.
    let normal = if s <= 0.0 && i > 0 {
        (left_normal(i - 1) + left_normal(i)).normalize()
    } else if s >= 1.0 && i + 2 < pts.len() {
        (left_normal(i) + left_normal(i + 1)).normalize()
    } else {
        left_normal(i)
    };
    let dist = dist2.sqrt();
    let sign = if (p - c).dot(&normal) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    (sign * dist, normal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexed_wall_gives_bitwise_the_plain_distance() {
        // A palate-like zigzag with a repeated point (zero-length segment) and many probes,
        // some exactly on vertices and segments.
        let mut points: Vec<V2> = (0..20)
            .map(|k| {
                let t = k as f64 * 0.37;
                V2::new(3.0 - t, 1.0 + 0.8 * (1.7 * t).sin())
            })
            .collect();
        points.insert(7, points[7]);
        let wall = Wall { points };
        let index = WallIndex::new(&wall);
        let mut probes: Vec<V2> = wall.points.clone();
        probes.push((wall.points[3] + wall.points[4]) * 0.5);
        for i in 0..400 {
            let (u, v) = (i as f64 * 0.6180339887, i as f64 * 0.7548776662);
            probes.push(V2::new(-5.0 + 10.0 * u.fract(), -2.0 + 5.0 * v.fract()));
        }
        for p in probes {
            let (d0, n0) = signed_distance(&wall, p);
            let (d1, n1) = index.signed_distance(p);
            assert_eq!(d0.to_bits(), d1.to_bits(), "{p:?}");
            assert_eq!(n0.x.to_bits(), n1.x.to_bits(), "{p:?}");
            assert_eq!(n0.y.to_bits(), n1.y.to_bits(), "{p:?}");
        }
    }

    #[test]
    fn sides_of_a_palate_like_wall() {
        // Travel backwards along a roof: the tract (left side) is below it.
        let wall = Wall {
            points: vec![V2::new(0.0, 1.0), V2::new(-2.0, 1.0), V2::new(-3.0, -2.0)],
        };
        let (d, n) = signed_distance(&wall, V2::new(-1.0, 0.5));
        assert!((d - 0.5).abs() < 1e-12 && n.y < -0.99);
        let (d, _) = signed_distance(&wall, V2::new(-1.0, 1.2));
        assert!((d + 0.2).abs() < 1e-12);
        // In front of the descending part: inside.
        let (d, _) = signed_distance(&wall, V2::new(-2.0, -1.0));
        assert!(d > 0.0);
    }
}
