//! Wavefront OBJ meshes (`v`, optional `vt` and `vn`, polygon `f` records, an optional
//! material library), written atomically so a
//! failed run never leaves a half-written mesh. Used for the height-field surface (Fig. 22)
//! and the quad meshes extracted from a parametrization (Fig. 23).

use crate::error::{Error, Result};
use std::path::Path;

/// A polygon mesh: vertex positions, optional per-vertex normals and texture coordinates
/// (one per vertex when present) and faces as 0-based vertex indices (triangles, quads or
/// any polygon).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjMesh {
    pub vertices: Vec<[f64; 3]>,
    pub normals: Vec<[f64; 3]>,
    /// `vt` (u, v) per vertex, or empty.
    pub texcoords: Vec<[f64; 2]>,
    pub faces: Vec<Vec<u32>>,
    /// `mtllib FILE` and `usemtl NAME`: the material file beside the OBJ and the material
    /// its faces use.
    pub material: Option<(String, String)>,
}

impl ObjMesh {
    /// Refuses meshes that would write an unreadable file: a face with fewer than three
    /// vertices or an index out of range, a normal count other than 0 or the vertex
    /// count, a non-finite coordinate.
    pub fn validate(&self) -> Result<()> {
        let n = self.vertices.len();
        if !self.normals.is_empty() && self.normals.len() != n {
            return Err(Error::input(format!(
                "OBJ mesh: {} normals for {n} vertices",
                self.normals.len()
            )));
        }
        if !self.texcoords.is_empty() && self.texcoords.len() != n {
            return Err(Error::input(format!(
                "OBJ mesh: {} texture coordinates for {n} vertices",
                self.texcoords.len()
            )));
        }
        if self
            .texcoords
            .iter()
            .any(|p| p.iter().any(|c| !c.is_finite()))
        {
            return Err(Error::input("OBJ mesh: non-finite texture coordinate"));
        }
        if let Some(f) = self
            .faces
            .iter()
            .find(|f| f.len() < 3 || f.iter().any(|&v| v as usize >= n))
        {
            return Err(Error::input(format!(
                "OBJ mesh: face {f:?} is degenerate or indexes past {n} vertices"
            )));
        }
        if self
            .vertices
            .iter()
            .chain(&self.normals)
            .any(|p| p.iter().any(|c| !c.is_finite()))
        {
            return Err(Error::input("OBJ mesh: non-finite coordinate"));
        }
        Ok(())
    }
}

/// Writes `mesh` as OBJ text (1-based indices; `f v/vt/vn`, `f v//vn` or `f v/vt` as the
/// mesh has normals and texture coordinates; vertex, texture and normal indices are equal).
/// `comment` lines are written first, each prefixed with `# `.
pub fn write_obj(path: &Path, mesh: &ObjMesh, comment: &[String]) -> Result<()> {
    mesh.validate()
        .map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
    super::write_atomic(path, |w| {
        for c in comment {
            writeln!(w, "# {c}")?;
        }
        if let Some((lib, _)) = &mesh.material {
            writeln!(w, "mtllib {lib}")?;
        }
        for v in &mesh.vertices {
            writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
        }
        for t in &mesh.texcoords {
            writeln!(w, "vt {} {}", t[0], t[1])?;
        }
        for n in &mesh.normals {
            writeln!(w, "vn {} {} {}", n[0], n[1], n[2])?;
        }
        if let Some((_, name)) = &mesh.material {
            writeln!(w, "usemtl {name}")?;
        }
        let (with_t, with_n) = (!mesh.texcoords.is_empty(), !mesh.normals.is_empty());
        for f in &mesh.faces {
            w.write_all(b"f")?;
            for &v in f {
                match (with_t, with_n) {
                    (true, true) => write!(w, " {0}/{0}/{0}", v + 1)?,
                    (false, true) => write!(w, " {0}//{0}", v + 1)?,
                    (true, false) => write!(w, " {0}/{0}", v + 1)?,
                    (false, false) => write!(w, " {}", v + 1)?,
                }
            }
            w.write_all(b"\n")?;
        }
        Ok(())
    })
}
