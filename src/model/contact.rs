//! Signed distance of a point to a wall polyline (2D, in a sagittal plane).

use super::mesh::{Wall, V2};

/// Signed distance (positive on the tract side, i.e. left of the direction of travel) and the
/// unit normal pointing into the tract at the closest point.
pub fn signed_distance(wall: &Wall, p: V2) -> (f64, V2) {
    let pts = &wall.points;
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
    // At a vertex the side is decided by the average of the adjacent normals.
    let normal = if s <= 0.0 && i > 0 {
        (left_normal(i - 1) + left_normal(i)).normalize()
    } else if s >= 1.0 && i + 2 < pts.len() {
        (left_normal(i) + left_normal(i + 1)).normalize()
    } else {
        left_normal(i)
    };
    let best = (dist2.sqrt(), c, normal);
    let (dist, c, normal) = best;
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
