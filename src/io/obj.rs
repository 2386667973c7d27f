//! Wavefront OBJ meshes (`v`, optional `vn`, polygon `f` records), written atomically so a
//! failed run never leaves a half-written mesh. Used for the height-field surface (Fig. 22)
//! and the quad meshes extracted from a parametrization (Fig. 23).

use crate::error::{Error, Result};
use std::path::Path;

/// A polygon mesh: vertex positions, optional per-vertex normals (one per vertex when
/// present) and faces as 0-based vertex indices (triangles, quads or any polygon).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjMesh {
    pub vertices: Vec<[f64; 3]>,
    pub normals: Vec<[f64; 3]>,
    pub faces: Vec<Vec<u32>>,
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

/// Writes `mesh` as OBJ text (1-based indices; `f v//vn` when normals are present).
/// `comment` lines are written first, each prefixed with `# `.
pub fn write_obj(path: &Path, mesh: &ObjMesh, comment: &[String]) -> Result<()> {
    mesh.validate()
        .map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
    super::write_atomic(path, |w| {
        for c in comment {
            writeln!(w, "# {c}")?;
        }
        for v in &mesh.vertices {
            writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
        }
        for n in &mesh.normals {
            writeln!(w, "vn {} {} {}", n[0], n[1], n[2])?;
        }
        let with_normals = !mesh.normals.is_empty();
        for f in &mesh.faces {
            w.write_all(b"f")?;
            for &v in f {
                if with_normals {
                    write!(w, " {0}//{0}", v + 1)?;
                } else {
                    write!(w, " {}", v + 1)?;
                }
            }
            w.write_all(b"\n")?;
        }
        Ok(())
    })
}

/// Writes `mesh` with one texture coordinate per vertex (`vt`, `uv[k]` for vertex k) and
/// faces `f a/a b/b ...`: what mesh libraries load as a textured polygon mesh (trimesh's
/// `visual.uv`, meshio's point data "obj:vt"). Normals, if any, are not written.
pub fn write_obj_with_uv(
    path: &Path,
    mesh: &ObjMesh,
    uv: &[[f64; 2]],
    comment: &[String],
) -> Result<()> {
    mesh.validate()
        .map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
    if uv.len() != mesh.vertices.len() || uv.iter().flatten().any(|c| !c.is_finite()) {
        return Err(Error::input(format!(
            "{}: {} texture coordinates for {} vertices (or one is not finite)",
            path.display(),
            uv.len(),
            mesh.vertices.len()
        )));
    }
    super::write_atomic(path, |w| {
        for c in comment {
            writeln!(w, "# {c}")?;
        }
        for v in &mesh.vertices {
            writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
        }
        for t in uv {
            writeln!(w, "vt {} {}", t[0], t[1])?;
        }
        for f in &mesh.faces {
            w.write_all(b"f")?;
            for &v in f {
                write!(w, " {0}/{0}", v + 1)?;
            }
            w.write_all(b"\n")?;
        }
        Ok(())
    })
}
