//! A run's output folder read back as arrays: `RunOutputs::open(OUT)` gives every field of
//! `bendfield run` in the documented layout ([`FieldImage`]: (H, W, C), row 0 at the top,
//! x right, y up, NaN outside the mask), the transitions and singularities of the combed
//! field, and the run record.
//!
//! ```no_run
//! let run = bendfield::io::run_outputs::RunOutputs::open("out".as_ref())?;
//! let [h, w, _] = run.u.shape();
//! if let Some([nx, ny, nz]) = run.normals.as_ref().and_then(|n| n.vec3(h / 2, w / 2)) {
//!     println!("normal at the centre: ({nx}, {ny}, {nz})");
//! }
//! # Ok::<(), bendfield::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::field::FieldImage;
use std::path::Path;

/// The arrays of one run folder. Optional fields are `None` when the run stopped before the
/// stage that writes them.
#[derive(Debug, Clone)]
pub struct RunOutputs {
    /// u.npy, v.npy: the combed 2D cross, (H, W, 2).
    pub u: FieldImage,
    pub v: FieldImage,
    /// transitions.npy: (H, W, 2) int8, the p' of each pixel's right and upper edge (-1:
    /// no edge), see [`crate::cross::export`].
    pub transitions: Vec<i8>,
    /// singularities.json as written.
    pub singularities: serde_json::Value,
    /// normals.npy (H, W, 3) and field3d.npy (H, W, 6: U then V).
    pub normals: Option<FieldImage>,
    pub field3d: Option<FieldImage>,
    /// depth.npy as (H, W, 1) and st.npy (H, W, 2).
    pub depth: Option<FieldImage>,
    pub st: Option<FieldImage>,
    /// run.json.
    pub record: serde_json::Value,
}

impl RunOutputs {
    /// Reads `dir`; a missing required file is named, with the advice to rerun when the
    /// folder comes from an older version.
    pub fn open(dir: &Path) -> Result<Self> {
        let need = |name: &str| -> Result<std::path::PathBuf> {
            let p = dir.join(name);
            if p.is_file() {
                Ok(p)
            } else {
                Err(Error::input(format!(
                    "{}: missing; is {} the output folder of `bendfield run` (of this version: rerun older runs)?",
                    p.display(),
                    dir.display()
                )))
            }
        };
        let optional = |name: &str| -> Result<Option<FieldImage>> {
            let p = dir.join(name);
            p.is_file().then(|| FieldImage::read_npy(&p)).transpose()
        };
        let record: serde_json::Value = super::json::read_json(&need("run.json")?)?;
        let u = FieldImage::read_npy(&need("u.npy")?)?;
        let v = FieldImage::read_npy(&need("v.npy")?)?;
        let t_path = need("transitions.npy")?;
        let t = super::npy::read_i8(&t_path)?;
        if t.shape != [u.height, u.width, 2] {
            return Err(Error::bad_file(
                &t_path,
                format!(
                    "shape {:?} but u.npy is {:?}",
                    t.shape,
                    [u.height, u.width, 2]
                ),
            ));
        }
        let singularities = super::json::read_json(&need("singularities.json")?)?;
        let out = RunOutputs {
            u,
            v,
            transitions: t.data,
            singularities,
            normals: optional("normals.npy")?,
            field3d: optional("field3d.npy")?,
            depth: optional("depth.npy")?,
            st: optional("st.npy")?,
            record,
        };
        for (name, f) in [
            ("v.npy", Some(&out.v)),
            ("normals.npy", out.normals.as_ref()),
            ("field3d.npy", out.field3d.as_ref()),
            ("depth.npy", out.depth.as_ref()),
            ("st.npy", out.st.as_ref()),
        ] {
            if let Some(f) = f {
                if (f.height, f.width) != (out.u.height, out.u.width) {
                    return Err(Error::bad_file(
                        dir.join(name),
                        format!(
                            "{}x{} pixels but u.npy has {}x{}",
                            f.width, f.height, out.u.width, out.u.height
                        ),
                    ));
                }
            }
        }
        Ok(out)
    }
}
