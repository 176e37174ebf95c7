//! Covering capsules for link collision geometry.
//!
//! A point set is covered by one capsule along a principal (PCA) axis: the axis line is placed
//! at the centre of the smallest circle enclosing the points' projections onto the plane
//! perpendicular to the axis, the radius is then traded against the segment length to minimise
//! volume, and the segment ends are pulled in as far as every point allows. Splits into two or
//! three capsules along the main axis (each part with its own PCA) are kept only when they cut
//! the total volume by at least 15 %. Every point is then checked to lie within its capsule set:
//! coverage is a guarantee, not an estimate.
//!
//! [`fit_capsules`] covers the input *points*. [`fit_mesh_capsules`] (used for mesh geometry)
//! covers the whole surface: one capsule is convex, so covering the vertices covers the mesh;
//! for a split, triangles are clipped at the split planes and each part's capsule covers the
//! clipped pieces' corners, hence the pieces.

use std::panic::{catch_unwind, AssertUnwindSafe};

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use super::mesh::{load_mesh, Mesh};
use super::parse::{Collision, Geometry, UrdfChain};
use super::MAX_COORD;
use crate::error::{Error, Result};

type V3 = Vector3<f64>;

/// Distance slack allowed by the coverage guarantee.
pub const COVER_TOLERANCE: f64 = 1e-9;
/// A split is kept only if it brings the total volume down to this fraction or less.
const SPLIT_GAIN: f64 = 0.85;
/// Split thresholds tried along the main axis (uniformly spaced).
const SPLIT_STEPS: usize = 20;
/// Points used while searching for splits (the chosen split is refitted on all points).
const SEARCH_POINTS: usize = 2000;
/// Above this many points the radius/length trade-off is not optimised (too slow).
const RADIUS_OPT_POINTS: usize = 200_000;

/// A capsule: all points within `radius` of the segment `a`–`b` (in the link frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitCapsule {
    pub a: [f64; 3],
    pub b: [f64; 3],
    pub radius: f64,
}

impl FitCapsule {
    /// Length of the segment (excluding the caps).
    pub fn length(&self) -> f64 {
        (v3(self.b) - v3(self.a)).norm()
    }

    /// `π r² L + 4/3 π r³`.
    pub fn volume(&self) -> f64 {
        let r = self.radius;
        std::f64::consts::PI * r * r * (self.length() + 4.0 / 3.0 * r)
    }

    /// Distance from `p` to the segment (not to the surface).
    pub fn segment_distance(&self, p: [f64; 3]) -> f64 {
        segment_distance(v3(self.a), v3(self.b), v3(p))
    }

    /// Whether `p` lies within `radius + tol` of the segment.
    pub fn contains(&self, p: [f64; 3], tol: f64) -> bool {
        self.segment_distance(p) <= self.radius + tol
    }
}

/// How tight a capsule set is compared with the convex hull of the points it covers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Volume of the union of the capsules: exact for one capsule, otherwise estimated on a
    /// deterministic 64³ grid of cell centres over the capsules' bounding box.
    pub capsule_volume: f64,
    /// Sum of the capsules' volumes (counts overlaps twice).
    pub capsule_volume_sum: f64,
    /// Volume of the points' convex hull; 0 when there is none (fewer than 4 points, coplanar).
    pub hull_volume: f64,
}

/// The capsules of one link, in its frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkCapsules {
    pub link: String,
    pub capsules: Vec<FitCapsule>,
}

fn v3(p: [f64; 3]) -> V3 {
    V3::new(p[0], p[1], p[2])
}

fn arr(v: V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn segment_distance(a: V3, b: V3, p: V3) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let s = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * s)).norm()
}

fn check_max_capsules(max_capsules: usize) -> Result<()> {
    if (1..=3).contains(&max_capsules) {
        Ok(())
    } else {
        Err(Error::invalid("max_capsules", format!("must be 1, 2 or 3, got {max_capsules}")))
    }
}

/// Covers `points` with at most `max_capsules` (1..=3) capsules; see the module docs.
pub fn fit_capsules(points: &[[f64; 3]], max_capsules: usize) -> Result<Vec<FitCapsule>> {
    fit_checked(points, &[], max_capsules)
}

/// Like [`fit_capsules`] for a triangle mesh (vertices already in the link frame), but split
/// parts are cut out of the *triangles*, clipped exactly at the split planes, so the capsule set
/// covers the whole surface (and, for a closed mesh, the solid), not only the vertices.
pub fn fit_mesh_capsules(mesh: &Mesh, max_capsules: usize) -> Result<Vec<FitCapsule>> {
    let n = mesh.vertices.len();
    if let Some(t) = mesh.triangles.iter().position(|t| t.iter().any(|&i| i as usize >= n)) {
        return Err(Error::invalid(
            "fit_mesh_capsules",
            format!("triangle {t} indexes past the {n} vertices"),
        ));
    }
    fit_checked(&mesh.vertices, &mesh.triangles, max_capsules)
}

fn fit_checked(points: &[[f64; 3]], triangles: &[[u32; 3]], max_capsules: usize) -> Result<Vec<FitCapsule>> {
    check_max_capsules(max_capsules)?;
    if points.is_empty() {
        return Err(Error::invalid("fit_capsules points", "no points to cover"));
    }
    for (i, p) in points.iter().enumerate() {
        for (c, &x) in p.iter().enumerate() {
            if !x.is_finite() {
                return Err(Error::NonFinite {
                    what: "fit_capsules points".into(),
                    index: 3 * i + c,
                    value: x,
                });
            }
            if x.abs() > MAX_COORD {
                return Err(Error::invalid(
                    "fit_capsules points",
                    format!("point {i} coordinate {x} exceeds {MAX_COORD}"),
                ));
            }
        }
    }
    let pts: Vec<V3> = points.iter().map(|&p| v3(p)).collect();
    let mut best = vec![fit_single(&pts, true)];
    let mut best_volume = total_volume(&best);
    let mut best_parts: Vec<Vec<V3>> = Vec::new();
    if max_capsules >= 2 && pts.len() >= 2 {
        let axis = principal_axes(&pts, centroid(&pts))[0];
        let (two, three) = search_splits(&pts, triangles, axis, max_capsules);
        for cuts in [two, three].into_iter().flatten() {
            let mut parts = split_parts(&pts, triangles, axis, &cuts);
            parts.retain(|p| !p.is_empty());
            let fits: Vec<Capsule> = parts.iter().map(|p| fit_single(p, true)).collect();
            let volume = total_volume(&fits);
            if fits.len() > best.len() && volume <= SPLIT_GAIN * best_volume {
                best = fits;
                best_volume = volume;
                best_parts = parts;
            }
        }
    }
    verify_coverage(&pts, &best)?;
    for part in &best_parts {
        verify_coverage(part, &best)?;
    }
    Ok(best.iter().map(|c| c.to_fit()).collect())
}

/// The point sets of the slabs between the axial `cuts` (ascending). Every point goes to its
/// slab; every triangle is clipped to each slab it crosses and the clipped polygon's corners
/// join that slab, so each slab's convex hull contains the surface inside it. Slabs may be
/// empty.
fn split_parts(points: &[V3], triangles: &[[u32; 3]], axis: V3, cuts: &[f64]) -> Vec<Vec<V3>> {
    let slab_of = |t: f64| cuts.iter().filter(|&&c| t >= c).count();
    let mut parts: Vec<Vec<V3>> = vec![Vec::new(); cuts.len() + 1];
    for p in points {
        if let Some(part) = parts.get_mut(slab_of(p.dot(&axis))) {
            part.push(*p);
        }
    }
    for tri in triangles {
        let (Some(a), Some(b), Some(c)) =
            (points.get(tri[0] as usize), points.get(tri[1] as usize), points.get(tri[2] as usize))
        else {
            continue;
        };
        let ts = [a.dot(&axis), b.dot(&axis), c.dot(&axis)];
        let (s0, s1) = (slab_of(ts[0].min(ts[1]).min(ts[2])), slab_of(ts[0].max(ts[1]).max(ts[2])));
        if s0 == s1 {
            continue; // wholly inside one slab: its corners are already there
        }
        for k in s0..=s1 {
            let lo = if k == 0 {
                f64::NEG_INFINITY
            } else {
                cuts.get(k - 1).copied().unwrap_or(f64::NEG_INFINITY)
            };
            let hi = cuts.get(k).copied().unwrap_or(f64::INFINITY);
            let poly = clip(&clip(&[*a, *b, *c], axis, lo, true), axis, hi, false);
            if let Some(part) = parts.get_mut(k) {
                part.extend(poly);
            }
        }
    }
    parts
}

/// Sutherland–Hodgman: keeps the part of `poly` with `p·axis >= c` (`keep_above`) or `<= c`.
fn clip(poly: &[V3], axis: V3, c: f64, keep_above: bool) -> Vec<V3> {
    if !c.is_finite() {
        return poly.to_vec();
    }
    let inside = |t: f64| if keep_above { t >= c } else { t <= c };
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (i, &p) in poly.iter().enumerate() {
        let q = poly.get((i + 1) % poly.len()).copied().unwrap_or(p);
        let (tp, tq) = (p.dot(&axis), q.dot(&axis));
        if inside(tp) {
            out.push(p);
        }
        if inside(tp) != inside(tq) && tq != tp {
            out.push(p + (q - p) * ((c - tp) / (tq - tp)));
        }
    }
    out
}

fn verify_coverage(points: &[V3], capsules: &[Capsule]) -> Result<()> {
    for (i, p) in points.iter().enumerate() {
        if !capsules.iter().any(|c| segment_distance(c.a, c.b, *p) <= c.radius + COVER_TOLERANCE) {
            return Err(Error::invalid(
                "fit_capsules",
                format!(
                    "internal error: point {i} ({}, {}, {}) is not covered by the fitted capsules",
                    p.x, p.y, p.z
                ),
            ));
        }
    }
    Ok(())
}

/// Internal capsule with nalgebra vectors.
#[derive(Debug, Clone, Copy)]
struct Capsule {
    a: V3,
    b: V3,
    radius: f64,
}

impl Capsule {
    fn volume(&self) -> f64 {
        self.to_fit().volume()
    }

    fn to_fit(self) -> FitCapsule {
        FitCapsule { a: arr(self.a), b: arr(self.b), radius: self.radius }
    }
}

fn total_volume(capsules: &[Capsule]) -> f64 {
    capsules.iter().map(Capsule::volume).sum()
}

fn centroid(points: &[V3]) -> V3 {
    let sum = points.iter().fold(V3::zeros(), |acc, p| acc + p);
    sum / points.len().max(1) as f64
}

/// Unit eigenvectors of the covariance, largest eigenvalue first (the identity axes when the
/// decomposition is degenerate).
fn principal_axes(points: &[V3], c: V3) -> [V3; 3] {
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    cov /= points.len().max(1) as f64;
    let fallback = [V3::x(), V3::y(), V3::z()];
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| {
        eig.eigenvalues[j].partial_cmp(&eig.eigenvalues[i]).unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut axes = fallback;
    for (slot, &k) in axes.iter_mut().zip(order.iter()) {
        let v: V3 = eig.eigenvectors.column(k).into_owned();
        let n = v.norm();
        if !(n.is_finite() && n > 1e-12) {
            return fallback;
        }
        *slot = v / n;
    }
    axes
}

/// The smallest capsule found over the three principal axes (the radius/length trade-off is
/// optimised for the best axis only).
fn fit_single(points: &[V3], optimise_radius: bool) -> Capsule {
    let c = centroid(points);
    let by_volume = |x: &(V3, Capsule), y: &(V3, Capsule)| {
        x.1.volume().partial_cmp(&y.1.volume()).unwrap_or(std::cmp::Ordering::Equal)
    };
    let best =
        principal_axes(points, c).iter().map(|&u| (u, fit_along(points, c, u, false))).min_by(by_volume);
    match best {
        Some((u, _)) if optimise_radius && points.len() <= RADIUS_OPT_POINTS => fit_along(points, c, u, true),
        Some((_, capsule)) => capsule,
        None => Capsule { a: c, b: c, radius: 0.0 },
    }
}

/// Two unit vectors completing `u` to an orthonormal basis.
fn perpendicular_basis(u: V3) -> (V3, V3) {
    let helper = if u.x.abs() < 0.9 { V3::x() } else { V3::y() };
    let e1 = u.cross(&helper).normalize();
    (e1, u.cross(&e1))
}

/// Axial coordinate and distance to the line (`base`, `u`) of every point.
fn line_coordinates(points: &[V3], base: V3, u: V3) -> Vec<(f64, f64)> {
    points
        .iter()
        .map(|p| {
            let d = p - base;
            let t = d.dot(&u);
            (t, (d - u * t).norm())
        })
        .collect()
}

/// The shortest segment on the line for radius `r` (which must be ≥ every distance):
/// `[min(t + h), max(t − h)]` with `h = sqrt(r² − d²)`, collapsed to its midpoint when empty.
fn segment_for_radius(coords: &[(f64, f64)], r: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(t, d) in coords {
        let h = (r * r - d * d).max(0.0).sqrt();
        lo = lo.min(t + h);
        hi = hi.max(t - h);
    }
    if lo > hi {
        let mid = 0.5 * (lo + hi);
        (mid, mid)
    } else {
        (lo, hi)
    }
}

fn capsule_volume(r: f64, length: f64) -> f64 {
    std::f64::consts::PI * r * r * (length + 4.0 / 3.0 * r)
}

/// The tightest capsule with axis direction `u`.
fn fit_along(points: &[V3], c: V3, u: V3, optimise_radius: bool) -> Capsule {
    let (e1, e2) = perpendicular_basis(u);
    let planar: Vec<(f64, f64)> = points.iter().map(|p| ((p - c).dot(&e1), (p - c).dot(&e2))).collect();
    let (cx, cy) = min_enclosing_circle(&planar);
    let base = c + e1 * cx + e2 * cy;
    let coords = line_coordinates(points, base, u);
    let r_min = coords.iter().fold(0.0f64, |m, &(_, d)| m.max(d));
    // Inflate a hair so rounding in `segment_for_radius` cannot uncover a point.
    let inflate = |r: f64| r * (1.0 + 1e-12) + 1e-12;
    let mut r = inflate(r_min);
    if optimise_radius {
        r = best_radius(&coords, r);
    }
    let (lo, hi) = segment_for_radius(&coords, r);
    Capsule { a: base + u * lo, b: base + u * hi, radius: r }
}

/// Trades radius against length: the radius in `[r_min, r_ball]` that minimises the volume
/// (a coarse scan, then a golden-section refinement around the best sample).
fn best_radius(coords: &[(f64, f64)], r_min: f64) -> f64 {
    let volume = |r: f64| {
        let (lo, hi) = segment_for_radius(coords, r);
        capsule_volume(r, hi - lo)
    };
    let (t0, t1) =
        coords.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(t, _)| (a.min(t), b.max(t)));
    let mid = 0.5 * (t0 + t1);
    let r_ball =
        coords.iter().fold(r_min, |m, &(t, d)| m.max(((t - mid).powi(2) + d * d).sqrt() * (1.0 + 1e-12)));
    const SAMPLES: usize = 16;
    let at = |k: usize| r_min + (r_ball - r_min) * k as f64 / SAMPLES as f64;
    let mut best = (volume(r_min), r_min);
    for k in 1..=SAMPLES {
        let v = volume(at(k));
        if v < best.0 {
            best = (v, at(k));
        }
    }
    // Golden-section search in the bracket around the best sample, one evaluation per step.
    let step = (r_ball - r_min) / SAMPLES as f64;
    let (mut lo, mut hi) = ((best.1 - step).max(r_min), (best.1 + step).min(r_ball));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (volume(x1), volume(x2));
    for _ in 0..20 {
        if f1 < f2 {
            (hi, x2, f2) = (x2, x1, f1);
            x1 = hi - g * (hi - lo);
            f1 = volume(x1);
        } else {
            (lo, x1, f1) = (x1, x2, f2);
            x2 = lo + g * (hi - lo);
            f2 = volume(x2);
        }
    }
    for (v, r) in [(f1, x1), (f2, x2)] {
        if v < best.0 && r >= r_min {
            best = (v, r);
        }
    }
    best.1
}

/// Centre of the smallest circle enclosing `pts` (Welzl, iterative, deterministic shuffle).
/// Only the centre is returned: the caller measures the radius exactly.
fn min_enclosing_circle(pts: &[(f64, f64)]) -> (f64, f64) {
    let mut p = pts.to_vec();
    deterministic_shuffle(&mut p);
    let Some(&first) = p.first() else { return (0.0, 0.0) };
    let d2 = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
    let outside = |c: (f64, f64), r2: f64, q: (f64, f64)| d2(c, q) > r2 * (1.0 + 1e-10) + 1e-300;
    let (mut c, mut r2) = (first, 0.0);
    for i in 1..p.len() {
        if !outside(c, r2, p[i]) {
            continue;
        }
        (c, r2) = (p[i], 0.0);
        for j in 0..i {
            if !outside(c, r2, p[j]) {
                continue;
            }
            c = ((p[i].0 + p[j].0) * 0.5, (p[i].1 + p[j].1) * 0.5);
            r2 = d2(c, p[i]);
            for k in 0..j {
                if outside(c, r2, p[k]) {
                    c = circle_through(p[i], p[j], p[k]);
                    r2 = d2(c, p[i]).max(d2(c, p[j])).max(d2(c, p[k]));
                }
            }
        }
    }
    c
}

/// Centre of the smallest circle through/around three points (circumcircle, or the widest
/// pair's diameter circle when they are (nearly) collinear).
fn circle_through(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> (f64, f64) {
    let (bx, by, cx, cy) = (b.0 - a.0, b.1 - a.1, c.0 - a.0, c.1 - a.1);
    let d = 2.0 * (bx * cy - by * cx);
    let scale = (bx * bx + by * by).max(cx * cx + cy * cy);
    if d.abs() > 1e-12 * scale && d.is_finite() {
        let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
        let ux = (cy * b2 - by * c2) / d;
        let uy = (bx * c2 - cx * b2) / d;
        return (a.0 + ux, a.1 + uy);
    }
    let d2 = |p: (f64, f64), q: (f64, f64)| (p.0 - q.0).powi(2) + (p.1 - q.1).powi(2);
    let pairs = [(a, b), (a, c), (b, c)];
    let (p, q) = pairs
        .iter()
        .copied()
        .max_by(|x, y| d2(x.0, x.1).partial_cmp(&d2(y.0, y.1)).unwrap_or(std::cmp::Ordering::Equal))
        .unwrap_or((a, b));
    ((p.0 + q.0) * 0.5, (p.1 + q.1) * 0.5)
}

/// Fisher–Yates with a fixed-seed splitmix64 (no `rand` dependency, reproducible fits).
fn deterministic_shuffle<T>(v: &mut [T]) {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    for i in (1..v.len()).rev() {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        v.swap(i, (z % (i as u64 + 1)) as usize);
    }
}

/// Best 2-way and 3-way split thresholds along `axis`, chosen among `SPLIT_STEPS - 1`
/// uniformly spaced planes on a subsample of the (triangle-clipped) slab points.
fn search_splits(
    points: &[V3],
    triangles: &[[u32; 3]],
    axis: V3,
    max_capsules: usize,
) -> (Option<Vec<f64>>, Option<Vec<f64>>) {
    let (t0, t1) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        let t = p.dot(&axis);
        (lo.min(t), hi.max(t))
    });
    if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
        return (None, None);
    }
    let k = SPLIT_STEPS;
    let threshold = |m: usize| t0 + (t1 - t0) * m as f64 / k as f64;
    let planes: Vec<f64> = (1..k).map(threshold).collect();
    let slabs = split_parts(points, triangles, axis, &planes);
    let total: usize = slabs.iter().map(Vec::len).sum();
    let stride = total.div_ceil(SEARCH_POINTS).max(1);
    let sub: Vec<Vec<V3>> = slabs.iter().map(|s| s.iter().step_by(stride).copied().collect()).collect();
    let mut memo = vec![f64::NAN; (k + 1) * (k + 1)];
    let mut vol = |i: usize, j: usize| -> f64 {
        let slot = i * (k + 1) + j;
        if let Some(v) = memo.get(slot).filter(|v| !v.is_nan()) {
            return *v;
        }
        let part: Vec<V3> = sub.get(i..j).unwrap_or(&[]).iter().flatten().copied().collect();
        let v = if part.is_empty() { f64::INFINITY } else { fit_single(&part, false).volume() };
        if let Some(m) = memo.get_mut(slot) {
            *m = v;
        }
        v
    };
    let mut two = (f64::INFINITY, 0);
    for m in 1..k {
        let v = vol(0, m) + vol(m, k);
        if v < two.0 {
            two = (v, m);
        }
    }
    let mut three = (f64::INFINITY, 0, 0);
    if max_capsules >= 3 {
        for m1 in 1..k {
            for m2 in m1 + 1..k {
                let v = vol(0, m1) + vol(m1, m2) + vol(m2, k);
                if v < three.0 {
                    three = (v, m1, m2);
                }
            }
        }
    }
    let two = two.0.is_finite().then(|| vec![threshold(two.1)]);
    let three = three.0.is_finite().then(|| vec![threshold(three.1), threshold(three.2)]);
    (two, three)
}

/// Capsules covering one `<collision>` element, in the link frame (its origin applied).
///
/// Sphere → zero-length capsule; cylinder → same radius, segment = full length (exactly
/// covering: the rims lie on the caps' equators); capsule → itself; box → the smallest
/// capsule along the box's longest axis covering its 8 corners (and so the box); mesh → the
/// triangle-aware fit of [`fit_mesh_capsules`].
pub fn geometry_capsules(c: &Collision, max_capsules: usize) -> Result<Vec<FitCapsule>> {
    check_max_capsules(max_capsules)?;
    let o = &c.origin;
    let segment = |half: f64, radius: f64| {
        vec![FitCapsule {
            a: o.transform_point([0.0, 0.0, -half]),
            b: o.transform_point([0.0, 0.0, half]),
            radius,
        }]
    };
    Ok(match &c.geometry {
        Geometry::Sphere { radius } => segment(0.0, *radius),
        Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
            segment(0.5 * length, *radius)
        }
        Geometry::Box { size } => {
            let h = size.map(|s| 0.5 * s);
            let long = (0..3)
                .max_by(|&i, &j| h[i].partial_cmp(&h[j]).unwrap_or(std::cmp::Ordering::Equal))
                .unwrap_or(2);
            let mut axis = V3::zeros();
            axis[long] = 1.0;
            let corners: Vec<V3> = (0..8)
                .map(|i| {
                    V3::new(
                        if i & 1 == 0 { -h[0] } else { h[0] },
                        if i & 2 == 0 { -h[1] } else { h[1] },
                        if i & 4 == 0 { -h[2] } else { h[2] },
                    )
                })
                .collect();
            let local = fit_along(&corners, V3::zeros(), axis, true);
            vec![FitCapsule {
                a: o.transform_point(arr(local.a)),
                b: o.transform_point(arr(local.b)),
                radius: local.radius,
            }]
        }
        Geometry::Mesh { path, scale } => {
            let mut mesh = load_mesh(path, *scale)?;
            for v in &mut mesh.vertices {
                *v = o.transform_point(*v);
            }
            fit_mesh_capsules(&mesh, max_capsules).map_err(|e| {
                Error::invalid(format!("{}", path.display()), format!("capsule fit failed: {e}"))
            })?
        }
    })
}

/// The capsules of every link of `chain` (one list per link, same order as `chain.links`).
pub fn chain_capsules(chain: &UrdfChain, max_capsules: usize) -> Result<Vec<LinkCapsules>> {
    chain
        .links
        .iter()
        .map(|link| {
            let mut capsules = Vec::new();
            for c in &link.collisions {
                capsules.extend(geometry_capsules(c, max_capsules).map_err(|e| match e {
                    Error::InvalidValue { what, reason } => {
                        Error::InvalidValue { what: format!("link {:?}: {what}", link.name), reason }
                    }
                    other => other,
                })?);
            }
            Ok(LinkCapsules { link: link.name.clone(), capsules })
        })
        .collect()
}

/// Compares the capsules' volume with the convex hull of `points`.
pub fn fit_report(points: &[[f64; 3]], capsules: &[FitCapsule]) -> FitReport {
    let capsule_volume_sum: f64 = capsules.iter().map(FitCapsule::volume).sum();
    let capsule_volume = match capsules {
        [one] => one.volume(),
        _ => union_volume_grid(capsules, 64),
    };
    FitReport { capsule_volume, capsule_volume_sum, hull_volume: hull_volume(points) }
}

/// Union volume by counting cell centres of an `n³` grid over the bounding box.
fn union_volume_grid(capsules: &[FitCapsule], n: usize) -> f64 {
    let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
    for c in capsules {
        for e in [v3(c.a), v3(c.b)] {
            lo = lo.inf(&(e - V3::repeat(c.radius)));
            hi = hi.sup(&(e + V3::repeat(c.radius)));
        }
    }
    let ext = hi - lo;
    if !(ext.iter().all(|x| x.is_finite() && *x > 0.0)) || n == 0 {
        return 0.0;
    }
    let cell = ext / n as f64;
    let mut inside = 0usize;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = lo
                    + V3::new(
                        (i as f64 + 0.5) * cell.x,
                        (j as f64 + 0.5) * cell.y,
                        (k as f64 + 0.5) * cell.z,
                    );
                if capsules.iter().any(|c| segment_distance(v3(c.a), v3(c.b), p) <= c.radius) {
                    inside += 1;
                }
            }
        }
    }
    inside as f64 * cell.x * cell.y * cell.z
}

/// Convex-hull volume (parry quickhull, then a fan of tetrahedra); 0 when degenerate.
fn hull_volume(points: &[[f64; 3]]) -> f64 {
    if points.len() < 4 || points.iter().flatten().any(|x| !x.is_finite()) {
        return 0.0;
    }
    let input: Vec<parry3d_f64::math::Vector3> =
        points.iter().map(|p| parry3d_f64::math::Vector3::new(p[0], p[1], p[2])).collect();
    // try_convex_hull reports degenerate input as an error; the guard is for anything else.
    let hull = catch_unwind(AssertUnwindSafe(|| parry3d_f64::transformation::try_convex_hull(&input)));
    let Ok(Ok((verts, faces))) = hull else { return 0.0 };
    let vs: Vec<V3> = verts.iter().map(|v| V3::new(v.x, v.y, v.z)).collect();
    let reference = centroid(&vs);
    let mut six_v = 0.0;
    for f in &faces {
        let get = |i: u32| vs.get(i as usize).copied();
        if let (Some(a), Some(b), Some(c)) = (get(f[0]), get(f[1]), get(f[2])) {
            six_v += (a - reference).dot(&(b - reference).cross(&(c - reference)));
        }
    }
    let v = six_v.abs() / 6.0;
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::urdf::mesh::testutil::{box_triangles, temp_dir, write_binary_stl};
    use crate::urdf::parse::Origin;

    /// Deterministic uniform numbers in [0, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    fn assert_covers(points: &[[f64; 3]], caps: &[FitCapsule]) {
        for (i, p) in points.iter().enumerate() {
            assert!(
                caps.iter().any(|c| c.contains(*p, COVER_TOLERANCE)),
                "point {i} {p:?} not covered by {caps:?}"
            );
        }
    }

    /// Random points on the triangles plus every edge midpoint.
    fn surface_samples(mesh: &Mesh, per_triangle: usize) -> Vec<[f64; 3]> {
        let mut rng = Lcg(99);
        let mut out = Vec::new();
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| v3(mesh.vertices[i as usize]));
            out.extend([(a + b) / 2.0, (b + c) / 2.0, (a + c) / 2.0].map(arr));
            for _ in 0..per_triangle {
                let (mut u, mut v) = (rng.next(), rng.next());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                out.push(arr(a + (b - a) * u + (c - a) * v));
            }
        }
        out
    }

    #[test]
    fn split_mesh_covers_its_surface() {
        // An L and a dumbbell made of boxes' triangles: few, far-apart vertices, so covering
        // the vertices alone would leave long triangles poking out between split capsules.
        let mut l_shape = box_triangles([0.5, 0.03, 0.03]);
        l_shape.extend(
            box_triangles([0.03, 0.5, 0.03]).into_iter().map(|t| t.map(|v| [v[0] - 0.47, v[1] + 0.47, v[2]])),
        );
        let mut dumbbell = box_triangles([0.6, 0.01, 0.01]);
        for dx in [-0.6f32, 0.6] {
            dumbbell.extend(box_triangles([0.1; 3]).into_iter().map(|t| t.map(|v| [v[0] + dx, v[1], v[2]])));
        }
        let dir = temp_dir("split_mesh");
        for (name, tris) in [("l", l_shape), ("dumbbell", dumbbell)] {
            let p = dir.join(format!("{name}.stl"));
            write_binary_stl(&p, &tris);
            let mesh = load_mesh(&p, [1.0; 3]).expect("load");
            let samples = surface_samples(&mesh, 400);
            for m in 1..=3 {
                let caps = fit_mesh_capsules(&mesh, m).expect("fit");
                assert_covers(&samples, &caps);
                if name == "dumbbell" && m == 3 {
                    assert_eq!(caps.len(), 3, "{caps:?}");
                }
            }
            let vertex_only = fit_capsules(&mesh.vertices, 3).expect("fit");
            assert_covers(&mesh.vertices, &vertex_only);
        }
    }

    fn fit_all(points: &[[f64; 3]]) -> Vec<Vec<FitCapsule>> {
        (1..=3)
            .map(|m| {
                let caps = fit_capsules(points, m).expect("fit");
                assert!(!caps.is_empty() && caps.len() <= m);
                assert_covers(points, &caps);
                caps
            })
            .collect()
    }

    #[test]
    fn random_clouds_are_covered() {
        let mut rng = Lcg(7);
        for trial in 0..12 {
            let n = 1 + trial * 37;
            let stretch = [rng.range(0.01, 1.0), rng.range(0.01, 1.0), rng.range(0.01, 1.0)];
            let pts: Vec<[f64; 3]> = (0..n)
                .map(|_| {
                    [
                        rng.range(-1.0, 1.0) * stretch[0],
                        rng.range(-1.0, 1.0) * stretch[1],
                        rng.range(-1.0, 1.0) * stretch[2] + 3.0,
                    ]
                })
                .collect();
            fit_all(&pts);
        }
    }

    #[test]
    fn degenerate_sets_are_covered() {
        fit_all(&[[1.0, 2.0, 3.0]]);
        fit_all(&[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]);
        fit_all(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]);
        let line: Vec<[f64; 3]> = (0..50).map(|i| [i as f64 * 0.01, i as f64 * 0.02, 0.0]).collect();
        let caps = fit_all(&line);
        assert!(caps[0][0].radius < 1e-9, "{:?}", caps[0]);
        let plane: Vec<[f64; 3]> = (0..100).map(|i| [(i % 10) as f64, (i / 10) as f64, 0.5]).collect();
        fit_all(&plane);
    }

    #[test]
    fn cylinder_points_fit_tightly() {
        // Rings of a cylinder r = 0.05, z in [0, 0.4] along x after rotation.
        let mut pts = Vec::new();
        for k in 0..=8 {
            for i in 0..32 {
                let a = i as f64 / 32.0 * std::f64::consts::TAU;
                pts.push([k as f64 * 0.05, 0.05 * a.cos() + 0.2, 0.05 * a.sin()]);
            }
        }
        let caps = fit_all(&pts);
        let one = caps[0][0];
        // The radius may grow a little when that shortens the segment more.
        assert!(one.radius >= 0.05 - 1e-9 && one.radius < 0.06, "{one:?}");
        assert!(one.volume() <= FitCapsule { a: [0.0; 3], b: [0.4, 0.0, 0.0], radius: 0.05 }.volume() + 1e-9);
    }

    #[test]
    fn l_shape_splits() {
        let mut rng = Lcg(3);
        let mut pts = Vec::new();
        for _ in 0..400 {
            pts.push([rng.range(0.0, 1.0), rng.range(-0.05, 0.05), rng.range(-0.05, 0.05)]);
            pts.push([rng.range(-0.05, 0.05), rng.range(0.0, 1.0), rng.range(-0.05, 0.05)]);
        }
        let caps = fit_all(&pts);
        assert!(caps[1].len() == 2, "expected a split: {:?}", caps[1]);
        let v1: f64 = caps[0].iter().map(FitCapsule::volume).sum();
        let v2: f64 = caps[1].iter().map(FitCapsule::volume).sum();
        assert!(v2 <= SPLIT_GAIN * v1);
    }

    #[test]
    fn box_mesh_is_covered() {
        let mut corners = Vec::new();
        for i in 0..8 {
            corners.push([
                if i & 1 == 0 { -0.3 } else { 0.3 },
                if i & 2 == 0 { -0.1 } else { 0.1 },
                if i & 4 == 0 { -0.05 } else { 0.05 },
            ]);
        }
        let caps = fit_all(&corners);
        let report = fit_report(&corners, &caps[0]);
        approx::assert_abs_diff_eq!(report.hull_volume, 0.6 * 0.2 * 0.1, epsilon = 1e-9);
        assert!(report.capsule_volume >= report.hull_volume);
    }

    #[test]
    fn bad_inputs() {
        assert!(matches!(fit_capsules(&[], 1), Err(Error::InvalidValue { .. })));
        assert!(matches!(fit_capsules(&[[0.0; 3]], 0), Err(Error::InvalidValue { .. })));
        assert!(matches!(fit_capsules(&[[0.0; 3]], 4), Err(Error::InvalidValue { .. })));
        assert!(matches!(fit_capsules(&[[0.0, f64::NAN, 0.0]], 1), Err(Error::NonFinite { index: 1, .. })));
        assert!(matches!(fit_capsules(&[[0.0, 2e6, 0.0]], 1), Err(Error::InvalidValue { .. })));
    }

    fn collision(origin: Origin, geometry: Geometry) -> Collision {
        Collision { origin, geometry }
    }

    #[test]
    fn primitives_are_exactly_covered() {
        let o = Origin { xyz: [0.1, 0.2, 0.3], rpy: [0.4, -0.5, 0.6] };
        let mut rng = Lcg(11);
        // Cylinder: rims and random surface points, expressed through the origin.
        let cyl = geometry_capsules(&collision(o, Geometry::Cylinder { radius: 0.07, length: 0.3 }), 3)
            .expect("cyl");
        assert_eq!(cyl.len(), 1);
        approx::assert_abs_diff_eq!(cyl[0].radius, 0.07);
        approx::assert_abs_diff_eq!(cyl[0].length(), 0.3, epsilon = 1e-12);
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|_| {
                let a = rng.range(0.0, std::f64::consts::TAU);
                o.transform_point([
                    0.07 * a.cos(),
                    0.07 * a.sin(),
                    if rng.next() < 0.5 { -0.15 } else { rng.range(-0.15, 0.15) },
                ])
            })
            .collect();
        assert_covers(&pts, &cyl);
        // Sphere.
        let s = geometry_capsules(&collision(o, Geometry::Sphere { radius: 0.2 }), 1).expect("sphere");
        assert_eq!(s[0].a, s[0].b);
        assert_eq!(s[0].a, [0.1, 0.2, 0.3]);
        // Box: all corners.
        let size = [0.2, 0.6, 0.1];
        let b = geometry_capsules(&collision(o, Geometry::Box { size }), 1).expect("box");
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|i| {
                o.transform_point([
                    (if i & 1 == 0 { -0.5 } else { 0.5 }) * size[0],
                    (if i & 2 == 0 { -0.5 } else { 0.5 }) * size[1],
                    (if i & 4 == 0 { -0.5 } else { 0.5 }) * size[2],
                ])
            })
            .collect();
        assert_covers(&corners, &b);
        assert!(
            b[0].volume()
                <= std::f64::consts::PI * (0.01f64 + 0.0025) * 0.6
                    + 4.0 / 3.0 * std::f64::consts::PI * (0.0125f64).powf(1.5)
                    + 1e-12
        );
        // Capsule.
        let c = geometry_capsules(
            &collision(Origin::default(), Geometry::Capsule { radius: 0.1, length: 0.5 }),
            1,
        )
        .expect("capsule");
        assert_eq!(c[0], FitCapsule { a: [0.0, 0.0, -0.25], b: [0.0, 0.0, 0.25], radius: 0.1 });
    }

    #[test]
    fn mesh_geometry_applies_origin_and_scale() {
        let dir = temp_dir("fit_mesh");
        let p = dir.join("box.stl");
        write_binary_stl(&p, &box_triangles([0.05, 0.05, 0.2]));
        let o = Origin { xyz: [1.0, 0.0, 0.0], rpy: [std::f64::consts::FRAC_PI_2, 0.0, 0.0] };
        let caps =
            geometry_capsules(&collision(o, Geometry::Mesh { path: p.clone(), scale: [1.0, 1.0, 2.0] }), 3)
                .expect("fit");
        let mesh = load_mesh(&p, [1.0, 1.0, 2.0]).expect("load");
        let in_link: Vec<[f64; 3]> = mesh.vertices.iter().map(|&v| o.transform_point(v)).collect();
        assert_covers(&in_link, &caps);
        assert_covers(&surface_samples(&Mesh { vertices: in_link, triangles: mesh.triangles }, 2000), &caps);
        // The long axis (local z, 0.8 long) is the link's y after the roll.
        for c in &caps {
            let d = v3(c.b) - v3(c.a);
            assert!(d.x.abs() < 1e-6 && d.z.abs() < 1e-6, "{caps:?}");
        }
        let bad = geometry_capsules(
            &collision(o, Geometry::Mesh { path: dir.join("nope.stl"), scale: [1.0; 3] }),
            1,
        );
        assert!(matches!(bad, Err(Error::Io { .. })));
    }

    #[test]
    fn report_volumes() {
        let one = [FitCapsule { a: [0.0; 3], b: [0.0, 0.0, 1.0], radius: 0.5 }];
        let r = fit_report(&[], &one);
        approx::assert_abs_diff_eq!(r.capsule_volume, one[0].volume());
        assert_eq!(r.hull_volume, 0.0);
        // Two disjoint unit spheres: the grid estimate is near the exact sum.
        let two = [
            FitCapsule { a: [0.0; 3], b: [0.0; 3], radius: 1.0 },
            FitCapsule { a: [3.0, 0.0, 0.0], b: [3.0, 0.0, 0.0], radius: 1.0 },
        ];
        let r = fit_report(&[], &two);
        let exact = 8.0 / 3.0 * std::f64::consts::PI;
        assert!((r.capsule_volume - exact).abs() < 0.03 * exact, "{r:?}");
        approx::assert_abs_diff_eq!(r.capsule_volume_sum, exact, epsilon = 1e-12);
        // Overlapping: union well below the sum.
        let same = [two[0], two[0]];
        assert!(fit_report(&[], &same).capsule_volume < 0.6 * fit_report(&[], &same).capsule_volume_sum);
    }
}
