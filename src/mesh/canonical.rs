//! The face mesh's canonical bytes (`skinage.face_mesh.v1`) and an OBJ writer for export.
//!
//! Layout: vertex count (u64), positions x y z (f64, metres); triangle count (u64), vertex ids
//! (3 × u32 each), corner texcoords (6 × f64 each, u v per corner); excluded count (u64), triangle
//! ids (u32, ascending).

use super::{FaceMesh, TriangleId, VertexId};
use crate::record::{CanonicalEncode, CanonicalReader, CanonicalWriter, DecodeError};
use std::fmt::Write;

pub const FACE_MESH_FORMAT: &str = "skinage.face_mesh.v1";

impl CanonicalEncode for FaceMesh {
    fn canonical_bytes(&self) -> Vec<u8> {
        let mut w = CanonicalWriter::new(FACE_MESH_FORMAT);
        w.len(self.vertex_positions_m.len());
        for p in &self.vertex_positions_m {
            w.point3(p);
        }
        w.len(self.triangle_vertices.len());
        for triangle in &self.triangle_vertices {
            for v in triangle {
                w.u32(v.0);
            }
        }
        for corners in &self.corner_texcoords {
            for uv in corners {
                w.point2(uv);
            }
        }
        w.len(self.mechanics_excluded.len());
        for t in &self.mechanics_excluded {
            w.u32(t.0);
        }
        w.finish()
    }
}

impl FaceMesh {
    /// Decodes canonical bytes from an untrusted source, checking ids against the counts.
    pub fn from_canonical(bytes: &[u8]) -> Result<FaceMesh, DecodeError> {
        let mut r = CanonicalReader::new(bytes, FACE_MESH_FORMAT)?;
        let vertex_count = r.count(24)?;
        let mut vertex_positions_m = Vec::with_capacity(vertex_count);
        for _ in 0..vertex_count {
            vertex_positions_m.push(r.point3()?);
        }
        let triangle_count = r.count(12 + 48)?;
        let mut triangle_vertices = Vec::with_capacity(triangle_count);
        for t in 0..triangle_count {
            let mut ids = [VertexId(0); 3];
            for id in &mut ids {
                let v = r.u32()?;
                if v as usize >= vertex_count {
                    return Err(DecodeError {
                        format: FACE_MESH_FORMAT.into(),
                        offset: 0,
                        problem: format!("triangle {t} names vertex {v} of {vertex_count}"),
                    });
                }
                *id = VertexId(v);
            }
            triangle_vertices.push(ids);
        }
        let mut corner_texcoords = Vec::with_capacity(triangle_count);
        for _ in 0..triangle_count {
            corner_texcoords.push([r.point2()?, r.point2()?, r.point2()?]);
        }
        let excluded_count = r.count(4)?;
        let mut mechanics_excluded = Vec::with_capacity(excluded_count);
        for _ in 0..excluded_count {
            let t = r.u32()?;
            if t as usize >= triangle_count {
                return Err(DecodeError {
                    format: FACE_MESH_FORMAT.into(),
                    offset: 0,
                    problem: format!("excluded triangle {t} of {triangle_count}"),
                });
            }
            mechanics_excluded.push(TriangleId(t));
        }
        r.finish()?;
        Ok(FaceMesh {
            vertex_positions_m,
            triangle_vertices,
            corner_texcoords,
            mechanics_excluded,
        })
    }

    /// Wavefront OBJ text of the mesh, positions in metres, one `vt` per triangle corner.
    /// Numbers use Rust's shortest round-trip formatting, so reloading gives the same bits.
    pub fn to_obj_text(&self, comment: &str) -> String {
        let mut out = String::new();
        for line in comment.lines() {
            let _ = writeln!(out, "# {line}");
        }
        let _ = writeln!(out, "# units: metres");
        for p in &self.vertex_positions_m {
            let _ = writeln!(out, "v {:?} {:?} {:?}", p.x, p.y, p.z);
        }
        for corners in &self.corner_texcoords {
            for uv in corners {
                let _ = writeln!(out, "vt {:?} {:?}", uv.x, uv.y);
            }
        }
        for (t, triangle) in self.triangle_vertices.iter().enumerate() {
            let [a, b, c] = triangle.map(|v| v.0 as usize + 1);
            let k = 3 * t + 1;
            let _ = writeln!(out, "f {a}/{k} {b}/{} {c}/{}", k + 1, k + 2);
        }
        out
    }
}
