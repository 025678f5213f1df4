//! A small CPU ray caster for the synthetic captures: spheres, capsules and ellipsoids for the
//! subject, two planes (floor and back wall) for the room, Lambert shading for colour and the
//! z of the first hit for depth.
//!
//! Speed comes from screen-space culling: every primitive's bounding sphere is projected to a
//! conservative pixel rectangle, the image is cut into 16×16 tiles, and each tile tests only
//! the primitives whose rectangle overlaps it (the planes are tested everywhere, analytically).
//! Rows are split between threads with `std::thread::scope`; the output does not depend on
//! the thread count.
//!
//! Rays are cast through the pixel centres of librealsense's convention (pixel `i` at `u = i`)
//! with the camera's own intrinsics (no distortion: the synthetic cameras declare zero
//! coefficients). Because the ray direction is `(x/z, y/z, 1)` in the camera frame, the ray
//! parameter of a hit is its depth z.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::camera::Intrinsics;

/// Surface colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Albedo, RGB in 0..1.
    pub albedo: [f32; 3],
}

/// Geometric shape of a primitive (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Sphere.
    Sphere {
        /// Centre.
        c: Vector3<f64>,
        /// Radius.
        r: f64,
    },
    /// Segment `a`–`b` swept by a sphere of radius `r`.
    Capsule {
        /// One end.
        a: Vector3<f64>,
        /// Other end.
        b: Vector3<f64>,
        /// Radius.
        r: f64,
    },
    /// Ellipsoid `|diag(1/radii)·Rᵀ(p − c)| = 1`.
    Ellipsoid {
        /// Centre.
        c: Vector3<f64>,
        /// Rotation whose columns are the semi-axes' directions.
        axes: Matrix3<f64>,
        /// Semi-axis lengths.
        radii: Vector3<f64>,
    },
    /// Plane `n·p = d` (n unit), lit from its side facing the cameras.
    Plane {
        /// Unit normal.
        n: Vector3<f64>,
        /// Offset.
        d: f64,
    },
}

/// A shape with a material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    /// Geometry.
    pub shape: Shape,
    /// Colour.
    pub material: Material,
}

impl Primitive {
    /// A sphere.
    pub fn sphere(c: Vector3<f64>, r: f64, material: Material) -> Self {
        Self {
            shape: Shape::Sphere { c, r },
            material,
        }
    }
    /// A capsule.
    pub fn capsule(a: Vector3<f64>, b: Vector3<f64>, r: f64, material: Material) -> Self {
        Self {
            shape: Shape::Capsule { a, b, r },
            material,
        }
    }
    /// An ellipsoid.
    pub fn ellipsoid(
        c: Vector3<f64>,
        axes: Matrix3<f64>,
        radii: Vector3<f64>,
        material: Material,
    ) -> Self {
        Self {
            shape: Shape::Ellipsoid { c, axes, radii },
            material,
        }
    }
    /// A plane.
    pub fn plane(n: Vector3<f64>, d: f64, material: Material) -> Self {
        Self {
            shape: Shape::Plane { n, d },
            material,
        }
    }

    /// Bounding sphere (`None` for unbounded planes).
    fn bounds(&self) -> Option<(Vector3<f64>, f64)> {
        match self.shape {
            Shape::Sphere { c, r } => Some((c, r)),
            Shape::Capsule { a, b, r } => Some(((a + b) / 2.0, (b - a).norm() / 2.0 + r)),
            Shape::Ellipsoid { c, radii, .. } => Some((c, radii.max())),
            Shape::Plane { .. } => None,
        }
    }
}

/// Smallest accepted ray parameter (m of depth).
const T_MIN: f64 = 1e-4;

/// A primitive with everything that depends only on the ray origin (the camera centre)
/// precomputed, so a ray costs a few dot products.
#[derive(Debug, Clone, Copy)]
enum Prepared {
    Sphere {
        oc: Vector3<f64>,
        cc: f64,
    },
    Capsule {
        ba: Vector3<f64>,
        oa: Vector3<f64>,
        baba: f64,
        baoa: f64,
        c: f64,
        /// End caps: (o − centre, |o − centre|² − r²).
        caps: [(Vector3<f64>, f64); 2],
    },
    Ellipsoid {
        /// diag(1/radii)·Rᵀ.
        m: Matrix3<f64>,
        ol: Vector3<f64>,
        cc: f64,
    },
    Plane {
        n: Vector3<f64>,
        num: f64,
    },
}

/// First root of `a t² + 2 b t + c = 0` beyond T_MIN (∞ if none), the sphere-like case.
#[inline]
fn first_root(a: f64, b: f64, c: f64) -> f64 {
    let disc = b * b - a * c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let t = (-b - disc.sqrt()) / a;
    if t > T_MIN {
        t
    } else {
        f64::INFINITY
    }
}

impl Prepared {
    fn new(shape: &Shape, o: &Vector3<f64>) -> Self {
        match *shape {
            Shape::Sphere { c, r } => {
                let oc = o - c;
                Prepared::Sphere {
                    oc,
                    cc: oc.norm_squared() - r * r,
                }
            }
            Shape::Capsule { a, b, r } => {
                let ba = b - a;
                let oa = o - a;
                let baba = ba.norm_squared();
                let baoa = ba.dot(&oa);
                let cap = |p: Vector3<f64>| {
                    let oc = o - p;
                    (oc, oc.norm_squared() - r * r)
                };
                Prepared::Capsule {
                    ba,
                    oa,
                    baba,
                    baoa,
                    c: baba * oa.norm_squared() - baoa * baoa - r * r * baba,
                    caps: [cap(a), cap(b)],
                }
            }
            Shape::Ellipsoid { c, axes, radii } => {
                let inv = Matrix3::from_diagonal(&Vector3::new(
                    1.0 / radii.x,
                    1.0 / radii.y,
                    1.0 / radii.z,
                ));
                let m = inv * axes.transpose();
                let ol = m * (o - c);
                Prepared::Ellipsoid {
                    m,
                    ol,
                    cc: ol.norm_squared() - 1.0,
                }
            }
            Shape::Plane { n, d } => Prepared::Plane {
                n,
                num: d - n.dot(o),
            },
        }
    }

    /// Ray parameter of the first hit along `d` (∞ if none).
    #[inline]
    fn hit(&self, d: &Vector3<f64>, dd: f64) -> f64 {
        match self {
            Prepared::Sphere { oc, cc } => first_root(dd, oc.dot(d), *cc),
            Prepared::Capsule {
                ba,
                oa,
                baba,
                baoa,
                c,
                caps,
            } => {
                // Inigo Quilez's capsule intersection: the cylinder, else the nearer cap.
                let bard = ba.dot(d);
                let rdoa = d.dot(oa);
                let a = baba * dd - bard * bard;
                let b = baba * rdoa - baoa * bard;
                let h = b * b - a * c;
                if h < 0.0 {
                    return f64::INFINITY;
                }
                if a > 1e-18 {
                    let t = (-b - h.sqrt()) / a;
                    let y = baoa + t * bard;
                    if y > 0.0 && y < *baba {
                        return if t > T_MIN { t } else { f64::INFINITY };
                    }
                }
                let t0 = first_root(dd, caps[0].0.dot(d), caps[0].1);
                let t1 = first_root(dd, caps[1].0.dot(d), caps[1].1);
                t0.min(t1)
            }
            Prepared::Ellipsoid { m, ol, cc } => {
                let dl = m * d;
                first_root(dl.norm_squared(), ol.dot(&dl), *cc)
            }
            Prepared::Plane { n, num } => {
                let den = n.dot(d);
                if den.abs() < 1e-12 {
                    return f64::INFINITY;
                }
                let t = num / den;
                if t > T_MIN {
                    t
                } else {
                    f64::INFINITY
                }
            }
        }
    }
}

/// Unit outward normal of `shape` at its surface point `p`.
fn normal(shape: &Shape, p: &Vector3<f64>) -> Vector3<f64> {
    match *shape {
        Shape::Sphere { c, r } => (p - c) / r,
        Shape::Capsule { a, b, r } => {
            let ba = b - a;
            let h = ((p - a).dot(&ba) / ba.norm_squared()).clamp(0.0, 1.0);
            (p - (a + ba * h)) / r
        }
        Shape::Ellipsoid { c, axes, radii } => {
            let l = axes.transpose() * (p - c);
            let g = Vector3::new(
                l.x / (radii.x * radii.x),
                l.y / (radii.y * radii.y),
                l.z / (radii.z * radii.z),
            );
            (axes * g).normalize()
        }
        Shape::Plane { n, .. } => n,
    }
}

/// A pinhole camera placed in the world: `p_W = rotation · p_cam + centre`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedCamera {
    /// Intrinsics (distortion coefficients must be zero).
    pub intrinsics: Intrinsics,
    /// Camera → world rotation (columns: the camera's x right, y down, z forward in W).
    pub rotation: Rotation3<f64>,
    /// Optical centre in W.
    pub centre: Vector3<f64>,
}

impl PlacedCamera {
    /// A world point in the camera frame.
    pub fn to_camera(&self, p_w: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * (p_w - self.centre)
    }
    /// Pixel of a camera-frame point (librealsense convention, no distortion).
    pub fn project(&self, p_c: &Vector3<f64>) -> [f64; 2] {
        crate::camera::project_pinhole(&self.intrinsics, p_c)
    }
}

/// The scene: primitives plus a directional light.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Everything that can be hit.
    pub primitives: Vec<Primitive>,
    /// Unit vector towards the light (W).
    pub light: Vector3<f64>,
    /// Ambient fraction of the albedo.
    pub ambient: f32,
    /// Colour where a ray hits nothing.
    pub background: [f32; 3],
}

const TILE: usize = 16;

/// Per-tile primitive lists for one camera.
struct Tiles {
    cols: usize,
    lists: Vec<Vec<u16>>,
}

fn build_tiles(scene: &Scene, cam: &PlacedCamera) -> Tiles {
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let cols = w.div_ceil(TILE);
    let rows = h.div_ceil(TILE);
    let mut lists = vec![Vec::new(); cols * rows];
    let i = &cam.intrinsics;
    let (fx, fy, px, py) = (
        f64::from(i.fx),
        f64::from(i.fy),
        f64::from(i.ppx),
        f64::from(i.ppy),
    );
    for (idx, prim) in scene.primitives.iter().enumerate() {
        let rect = match prim.bounds() {
            None => Some((0, 0, w as i64 - 1, h as i64 - 1)),
            Some((c, r)) => {
                let pc = cam.to_camera(&c);
                if pc.z - r <= 1e-3 {
                    Some((0, 0, w as i64 - 1, h as i64 - 1))
                } else {
                    // Extremes of x/z and y/z over the box around the sphere.
                    let zs = [pc.z - r, pc.z + r];
                    let ext = |v: f64| {
                        let vals = [
                            (v - r) / zs[0],
                            (v - r) / zs[1],
                            (v + r) / zs[0],
                            (v + r) / zs[1],
                        ];
                        (
                            vals.iter().copied().fold(f64::INFINITY, f64::min),
                            vals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                        )
                    };
                    let (x0, x1) = ext(pc.x);
                    let (y0, y1) = ext(pc.y);
                    let u0 = (fx * x0 + px).floor() as i64 - 1;
                    let u1 = (fx * x1 + px).ceil() as i64 + 1;
                    let v0 = (fy * y0 + py).floor() as i64 - 1;
                    let v1 = (fy * y1 + py).ceil() as i64 + 1;
                    (u1 >= 0 && v1 >= 0 && u0 < w as i64 && v0 < h as i64).then_some((
                        u0.max(0),
                        v0.max(0),
                        u1.min(w as i64 - 1),
                        v1.min(h as i64 - 1),
                    ))
                }
            }
        };
        if let Some((u0, v0, u1, v1)) = rect {
            for ty in (v0 as usize / TILE)..=(v1 as usize / TILE) {
                for tx in (u0 as usize / TILE)..=(u1 as usize / TILE) {
                    lists[ty * cols + tx].push(idx as u16);
                }
            }
        }
    }
    Tiles { cols, lists }
}

/// What one pixel's ray hit: depth z (0 = nothing) and shaded colour.
#[derive(Debug, Clone, Copy, Default)]
struct Hit {
    z: f32,
    rgb: [f32; 3],
}

/// Casts every pixel of a camera into `out` (row-major), bands of rows on parallel threads.
fn cast(scene: &Scene, cam: &PlacedCamera, shade: bool, out: &mut [Hit]) {
    let tiles = build_tiles(scene, cam);
    let prepared: Vec<Prepared> = scene
        .primitives
        .iter()
        .map(|p| Prepared::new(&p.shape, &cam.centre))
        .collect();
    let i = &cam.intrinsics;
    let (w, h) = (i.width as usize, i.height as usize);
    let rot = *cam.rotation.matrix();
    let o = cam.centre;
    let (fx, fy, px, py) = (
        f64::from(i.fx),
        f64::from(i.fy),
        f64::from(i.ppx),
        f64::from(i.ppy),
    );
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .clamp(1, 8);
    // Bands of whole tile rows.
    let tile_rows = h.div_ceil(TILE);
    let per = tile_rows.div_ceil(threads);
    std::thread::scope(|s| {
        let mut rest: &mut [Hit] = out;
        let mut row0 = 0usize;
        while row0 < h {
            let rows = (per * TILE).min(h - row0);
            let (band, tail) = rest.split_at_mut(rows * w);
            rest = tail;
            let tiles = &tiles;
            let prepared = &prepared;
            let start = row0;
            s.spawn(move || {
                for (ry, line) in band.chunks_mut(w).enumerate() {
                    let y = start + ry;
                    let yc = (y as f64 - py) / fy;
                    let trow = (y / TILE) * tiles.cols;
                    for (x, px_out) in line.iter_mut().enumerate() {
                        let list = &tiles.lists[trow + x / TILE];
                        let d = rot * Vector3::new((x as f64 - px) / fx, yc, 1.0);
                        let dd = d.norm_squared();
                        let mut best_t = f64::INFINITY;
                        let mut best = usize::MAX;
                        for &pi in list {
                            let t = prepared[pi as usize].hit(&d, dd);
                            if t < best_t {
                                best_t = t;
                                best = pi as usize;
                            }
                        }
                        *px_out = if best == usize::MAX {
                            Hit {
                                z: 0.0,
                                rgb: scene.background,
                            }
                        } else {
                            let rgb = if shade {
                                let prim = &scene.primitives[best];
                                let n = normal(&prim.shape, &(o + d * best_t));
                                let n = if n.dot(&d) > 0.0 { -n } else { n };
                                let lam = n.dot(&scene.light).max(0.0) as f32;
                                let k = scene.ambient + (1.0 - scene.ambient) * lam;
                                prim.material.albedo.map(|a| a * k)
                            } else {
                                [0.0; 3]
                            };
                            Hit {
                                z: best_t as f32,
                                rgb,
                            }
                        };
                    }
                }
            });
            row0 += rows;
        }
    });
}

/// Renders the colour image (RGB8, row-major) seen by `cam`.
pub fn render_color(scene: &Scene, cam: &PlacedCamera) -> Vec<u8> {
    let n = cam.intrinsics.pixel_count();
    let mut hits = vec![Hit::default(); n];
    cast(scene, cam, true, &mut hits);
    let mut out = Vec::with_capacity(n * 3);
    for hit in &hits {
        for c in hit.rgb {
            out.push(to_srgb8(c));
        }
    }
    out
}

/// Renders the depth image (z in metres, 0 = no surface) seen by `cam`.
pub fn render_depth_m(scene: &Scene, cam: &PlacedCamera) -> Vec<f32> {
    let n = cam.intrinsics.pixel_count();
    let mut hits = vec![Hit::default(); n];
    cast(scene, cam, false, &mut hits);
    hits.iter().map(|h| h.z).collect()
}

/// Depth in metres to raw z16 units (0 where there is no surface or beyond the range).
pub fn quantize_depth(z_m: &[f32], units: f32) -> Vec<u16> {
    z_m.iter()
        .map(|&z| {
            let raw = z / units + 0.5;
            if z > 0.0 && raw < 65535.0 {
                raw as u16
            } else {
                0
            }
        })
        .collect()
}

fn to_srgb8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}
