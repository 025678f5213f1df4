//! Triangle meshes of the ellipsoid and of the pseudo-ellipsoid, for 3-D views.
//!
//! Both are images of one UV sphere: the ellipsoid is `x = Λ^{1/2} s` (every unit `s` maps onto
//! the surface `xᵀΛ⁻¹x = 1`), the pseudo-ellipsoid is `x = l(s) · s`. Sharing the sphere keeps
//! the two surfaces vertex-for-vertex comparable.

use super::{Ellipsoid, ManipulabilityError, Result};

/// An indexed triangle mesh; triangles are counter-clockwise seen from outside.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// A UV sphere of unit radius with `resolution` latitude bands and `2·resolution` longitude
/// segments (`resolution ≥ 3`, at most 1024).
pub fn unit_sphere(resolution: usize) -> Result<TriangleMesh> {
    if !(3..=1024).contains(&resolution) {
        return Err(ManipulabilityError::Mesh("resolution must be in 3..=1024"));
    }
    let rings = resolution;
    let segments = 2 * resolution;
    let mut vertices = Vec::with_capacity(2 + (rings - 1) * segments);
    vertices.push([0.0, 0.0, 1.0]);
    for ring in 1..rings {
        let polar = std::f64::consts::PI * ring as f64 / rings as f64;
        for seg in 0..segments {
            let azimuth = std::f64::consts::TAU * seg as f64 / segments as f64;
            vertices.push([
                polar.sin() * azimuth.cos(),
                polar.sin() * azimuth.sin(),
                polar.cos(),
            ]);
        }
    }
    vertices.push([0.0, 0.0, -1.0]);
    let south = (vertices.len() - 1) as u32;
    let at = |ring: usize, seg: usize| (1 + (ring - 1) * segments + seg % segments) as u32;
    let mut triangles = Vec::with_capacity(2 * segments * (rings - 1));
    for seg in 0..segments {
        triangles.push([0, at(1, seg), at(1, seg + 1)]);
    }
    for ring in 1..rings - 1 {
        for seg in 0..segments {
            let (a, b) = (at(ring, seg), at(ring, seg + 1));
            let (c, d) = (at(ring + 1, seg), at(ring + 1, seg + 1));
            triangles.push([a, c, d]);
            triangles.push([a, d, b]);
        }
    }
    for seg in 0..segments {
        triangles.push([south, at(rings - 1, seg + 1), at(rings - 1, seg)]);
    }
    Ok(TriangleMesh {
        vertices,
        triangles,
    })
}

impl Ellipsoid {
    /// Surface mesh of this (3-D) ellipsoid centred at `center`.
    pub fn mesh(&self, resolution: usize, center: [f64; 3]) -> Result<TriangleMesh> {
        self.map_sphere(resolution, center, |e, s| {
            let mut x = [0.0; 3];
            for i in 0..3 {
                let proj: f64 = (0..3).map(|k| e.axis(i)[k] * s[k]).sum();
                for (k, xk) in x.iter_mut().enumerate() {
                    *xk += e.radii()[i] * proj * e.axis(i)[k];
                }
            }
            Ok(x)
        })
    }

    /// Surface mesh of this (3-D) ellipsoid's pseudo-ellipsoid, radius `l(s)` along every unit
    /// `s`, centred at `center`.
    pub fn pseudo_mesh(&self, resolution: usize, center: [f64; 3]) -> Result<TriangleMesh> {
        self.map_sphere(resolution, center, |e, s| {
            let l = e.pseudo_radius(s)?;
            Ok([l * s[0], l * s[1], l * s[2]])
        })
    }

    fn map_sphere(
        &self,
        resolution: usize,
        center: [f64; 3],
        f: impl Fn(&Self, &[f64]) -> Result<[f64; 3]>,
    ) -> Result<TriangleMesh> {
        if self.dim() != 3 {
            return Err(ManipulabilityError::Mesh("meshes need a 3-D ellipsoid"));
        }
        let mut mesh = unit_sphere(resolution)?;
        for v in &mut mesh.vertices {
            let x = f(self, v)?;
            *v = [x[0] + center[0], x[1] + center[1], x[2] + center[2]];
        }
        Ok(mesh)
    }
}
