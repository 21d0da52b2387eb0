//! Curves sampled into points: arcs within a chord error, ellipses and
//! splines (NURBS, or cubic fits through fit points) adaptively.

use nalgebra::{Point2, Vector2};

pub(super) fn arc_samples(c: Point2<f64>, r: f64, a0: f64, sweep: f64, chord_error: f64) -> Vec<Point2<f64>> {
    let half = (1.0 - (chord_error / r).min(1.0)).acos().max(1e-4);
    let n = ((sweep.abs() / (2.0 * half)).ceil() as usize).max(2);
    (0..=n)
        .map(|k| {
            let a = a0 + sweep * k as f64 / n as f64;
            Point2::new(c.x + r * a.cos(), c.y + r * a.sin())
        })
        .collect()
}

/// Samples a parametric curve on [t0, t1] so that no chord strays more than
/// `tol` from the curve (checked at chord midpoints, bisecting as needed).
pub(super) fn sample_curve(f: &dyn Fn(f64) -> Point2<f64>, breaks: &[f64], tol: f64) -> Vec<Point2<f64>> {
    let mut out = vec![f(breaks[0])];
    fn refine(
        f: &dyn Fn(f64) -> Point2<f64>,
        t0: f64,
        p0: Point2<f64>,
        t1: f64,
        p1: Point2<f64>,
        tol: f64,
        depth: u32,
        out: &mut Vec<Point2<f64>>,
    ) {
        let tm = (t0 + t1) / 2.0;
        let pm = f(tm);
        // Quarter points too, so an S-shaped span is not taken for straight.
        let q1 = f((3.0 * t0 + t1) / 4.0);
        let q3 = f((t0 + 3.0 * t1) / 4.0);
        let dev =
            [pm, q1, q3].iter().map(|q| rfa_shared::part::point_segment_distance(q, &p0, &p1)).fold(0.0, f64::max);
        if depth < 24 && dev > tol {
            refine(f, t0, p0, tm, pm, tol, depth + 1, out);
            refine(f, tm, pm, t1, p1, tol, depth + 1, out);
        } else {
            out.push(p1);
        }
    }
    for w in breaks.windows(2) {
        // Four starting spans per break interval: a closed span's chord is a point.
        let ts: Vec<f64> = (0..=4).map(|k| w[0] + (w[1] - w[0]) * k as f64 / 4.0).collect();
        for s in ts.windows(2) {
            let p0 = *out.last().unwrap();
            refine(f, s[0], p0, s[1], f(s[1]), tol, 0, &mut out);
        }
    }
    out
}

/// A NURBS curve (de Boor, homogeneous coordinates).
pub(super) fn nurbs_point(degree: usize, knots: &[f64], ctrl: &[Point2<f64>], weights: &[f64], u: f64) -> Point2<f64> {
    let n = ctrl.len();
    let mut k = degree;
    while k + 1 < n && knots[k + 1] <= u {
        k += 1;
    }
    let mut d: Vec<(Vector2<f64>, f64)> = (0..=degree)
        .map(|j| {
            let i = k + j - degree;
            let w = weights.get(i).copied().unwrap_or(1.0);
            (ctrl[i].coords * w, w)
        })
        .collect();
    for r in 1..=degree {
        for j in (r..=degree).rev() {
            let i = k + j - degree;
            let denom = knots[i + degree + 1 - r] - knots[i];
            let alpha = if denom.abs() < 1e-300 { 0.0 } else { (u - knots[i]) / denom };
            d[j] = (d[j - 1].0 * (1.0 - alpha) + d[j].0 * alpha, d[j - 1].1 * (1.0 - alpha) + d[j].1 * alpha);
        }
    }
    Point2::from(d[degree].0 / d[degree].1)
}

/// A C² cubic through fit points, chord-length parameter, with the given
/// end tangents (zero: natural end).
pub(super) fn fit_cubic(
    pts: &[Point2<f64>],
    t_start: Vector2<f64>,
    t_end: Vector2<f64>,
) -> impl Fn(f64) -> Point2<f64> {
    let n = pts.len();
    let mut s = vec![0.0];
    for w in pts.windows(2) {
        s.push(s.last().unwrap() + (w[1] - w[0]).norm().max(1e-12));
    }
    // Second derivatives M by the tridiagonal system of the cubic spline.
    let solve = |vals: Vec<f64>, d0: Option<f64>, d1: Option<f64>| -> Vec<f64> {
        let h: Vec<f64> = s.windows(2).map(|w| w[1] - w[0]).collect();
        let (mut a, mut b, mut c, mut r) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        match d0 {
            Some(d) => {
                b[0] = 2.0 * h[0];
                c[0] = h[0];
                r[0] = 6.0 * ((vals[1] - vals[0]) / h[0] - d);
            }
            None => b[0] = 1.0,
        }
        for i in 1..n - 1 {
            a[i] = h[i - 1];
            b[i] = 2.0 * (h[i - 1] + h[i]);
            c[i] = h[i];
            r[i] = 6.0 * ((vals[i + 1] - vals[i]) / h[i] - (vals[i] - vals[i - 1]) / h[i - 1]);
        }
        match d1 {
            Some(d) => {
                a[n - 1] = h[n - 2];
                b[n - 1] = 2.0 * h[n - 2];
                r[n - 1] = 6.0 * (d - (vals[n - 1] - vals[n - 2]) / h[n - 2]);
            }
            None => b[n - 1] = 1.0,
        }
        for i in 1..n {
            let m = a[i] / b[i - 1];
            b[i] -= m * c[i - 1];
            r[i] -= m * r[i - 1];
        }
        let mut x = vec![0.0; n];
        x[n - 1] = r[n - 1] / b[n - 1];
        for i in (0..n - 1).rev() {
            x[i] = (r[i] - c[i] * x[i + 1]) / b[i];
        }
        x
    };
    let tangent = |t: Vector2<f64>| (t.norm() > 1e-12).then(|| t.normalize());
    let (ts, te) = (tangent(t_start), tangent(t_end));
    let mx = solve(pts.iter().map(|p| p.x).collect(), ts.map(|t| t.x), te.map(|t| t.x));
    let my = solve(pts.iter().map(|p| p.y).collect(), ts.map(|t| t.y), te.map(|t| t.y));
    let pts = pts.to_vec();
    move |u: f64| {
        let i = s.windows(2).position(|w| u <= w[1]).unwrap_or(n - 2);
        let h = s[i + 1] - s[i];
        let (a, b) = ((s[i + 1] - u) / h, (u - s[i]) / h);
        let f = |v0: f64, v1: f64, m0: f64, m1: f64| {
            a * v0 + b * v1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0
        };
        Point2::new(f(pts[i].x, pts[i + 1].x, mx[i], mx[i + 1]), f(pts[i].y, pts[i + 1].y, my[i], my[i + 1]))
    }
}
