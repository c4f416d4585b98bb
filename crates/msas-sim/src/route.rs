//! Routes: smooth paths in the local plane, parameterised by arc length, that may fork at a
//! switch into two paths sharing their first part (thesis Figure 1.1).

use crate::geometry::Vec3;

/// A path sampled every [`STEP_M`] of arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    points: Vec<[f64; 2]>,
}

/// Resampling step of a path, m.
pub const STEP_M: f64 = 0.25;

fn catmull_rom(p: &[[f64; 2]], samples_per_segment: usize) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    let at = |i: isize| p[i.clamp(0, p.len() as isize - 1) as usize];
    for i in 0..p.len().saturating_sub(1) {
        let (p0, p1, p2, p3) = (
            at(i as isize - 1),
            at(i as isize),
            at(i as isize + 1),
            at(i as isize + 2),
        );
        for k in 0..samples_per_segment {
            let t = k as f64 / samples_per_segment as f64;
            let (t2, t3) = (t * t, t * t * t);
            let c = |a: f64, b: f64, c: f64, d: f64| {
                0.5 * (2.0 * b
                    + (-a + c) * t
                    + (2.0 * a - 5.0 * b + 4.0 * c - d) * t2
                    + (-a + 3.0 * b - 3.0 * c + d) * t3)
            };
            out.push([c(p0[0], p1[0], p2[0], p3[0]), c(p0[1], p1[1], p2[1], p3[1])]);
        }
    }
    if let Some(last) = p.last() {
        out.push(*last);
    }
    out
}

impl Path {
    /// A smooth path through control points (east, north in metres), cut at `length_m`.
    pub fn through(control: &[[f64; 2]], length_m: f64) -> Self {
        Path::resampled(&catmull_rom(control, 400), length_m)
    }

    /// The polyline `dense` (points much closer than [`STEP_M`]) resampled by arc length,
    /// cut at `length_m`.
    pub fn resampled(dense: &[[f64; 2]], length_m: f64) -> Self {
        let mut points = vec![dense[0]];
        let mut travelled = 0.0;
        let mut next = STEP_M;
        for w in dense.windows(2) {
            let (a, b) = (w[0], w[1]);
            let seg = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            while seg > 0.0 && travelled + seg >= next && next <= length_m + 1e-9 {
                let f = (next - travelled) / seg;
                points.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
                next += STEP_M;
            }
            travelled += seg;
        }
        Path { points }
    }

    /// Arc length, m.
    pub fn length_m(&self) -> f64 {
        (self.points.len().saturating_sub(1)) as f64 * STEP_M
    }

    /// Position (east, north) and heading (radians clockwise from north) at arc length `s`.
    pub fn pose(&self, s_m: f64) -> ([f64; 2], f64) {
        let last = self.points.len().saturating_sub(1);
        let x = (s_m / STEP_M).clamp(0.0, last as f64);
        let i = (x.floor() as usize).min(last.saturating_sub(1));
        let f = x - i as f64;
        let (a, b) = (self.points[i], self.points[(i + 1).min(last)]);
        let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
        (p, (b[0] - a[0]).atan2(b[1] - a[1]))
    }

    /// The point `lateral_m` to the right of the path at arc length `s` (z = height).
    pub fn offset_point(&self, s_m: f64, lateral_m: f64, height_m: f64) -> Vec3 {
        let (p, heading) = self.pose(s_m);
        let (sh, ch) = heading.sin_cos();
        // Right of a heading ψ is (cos ψ, −sin ψ).
        [p[0] + lateral_m * ch, p[1] - lateral_m * sh, height_m]
    }

    /// The path `lateral_m` to the right of this one (a parallel track), resampled by its own
    /// arc length.
    pub fn parallel(&self, lateral_m: f64) -> Path {
        let dense: Vec<[f64; 2]> = (0..=self.points.len().saturating_sub(1) * 4)
            .map(|k| {
                let p = self.offset_point(k as f64 * STEP_M / 4.0, lateral_m, 0.0);
                [p[0], p[1]]
            })
            .collect();
        Path::resampled(&dense, f64::INFINITY)
    }

    /// The sampled points.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }
}

/// The default test route: about 360 m of road with gentle bends, optionally forking after
/// about 130 m into a second branch of the same length that turns south.
pub fn default_paths(length_m: f64, fork: bool) -> Vec<Path> {
    let main = [
        [0.0, 0.0],
        [60.0, 8.0],
        [130.0, -6.0],
        [200.0, 4.0],
        [270.0, 25.0],
        [330.0, 20.0],
        [420.0, 35.0],
    ];
    // Longer routes repeat the pattern further on (the routes up to 400 m keep exactly the
    // control points they always had, and so their fields).
    let mut control = main.to_vec();
    let mut k = 1.0;
    while length_m > 400.0 && (k - 1.0) * 420.0 < length_m + 420.0 {
        control.extend(
            main[1..]
                .iter()
                .map(|p| [p[0] + k * 420.0, p[1] + k * 35.0]),
        );
        k += 1.0;
    }
    let mut paths = vec![Path::through(&control, length_m)];
    if fork {
        let branch = [
            [0.0, 0.0],
            [60.0, 8.0],
            [130.0, -6.0],
            [200.0, 4.0],
            [255.0, -20.0],
            [300.0, -60.0],
            [340.0, -110.0],
        ];
        paths.push(Path::through(&branch, length_m));
    }
    paths
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_resampled_by_arc_length() {
        let p = Path::through(&[[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]], 150.0);
        assert!((p.length_m() - 150.0).abs() < STEP_M);
        let (at, heading) = p.pose(50.0);
        assert!((at[0] - 50.0).abs() < 1e-6 && at[1].abs() < 1e-6);
        assert!((heading - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        let right = p.offset_point(50.0, 1.0, 0.0);
        assert!(
            (right[1] + 1.0).abs() < 1e-6,
            "right of east is south: {right:?}"
        );
    }

    #[test]
    fn a_fork_shares_its_first_part() {
        let paths = default_paths(360.0, true);
        for s in [0.0, 60.0, 120.0] {
            let (a, _) = paths[0].pose(s);
            let (b, _) = paths[1].pose(s);
            assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
        }
        let (a, _) = paths[0].pose(340.0);
        let (b, _) = paths[1].pose(340.0);
        assert!(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() > 50.0);
    }
}
