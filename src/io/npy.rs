//! NumPy `.npy` arrays: float32, C order, read by numpy as is. NaN marks "no value"
//! (outside the mask, or no constraint at that pixel).

use crate::error::{Error, Result};
use npyz::WriterBuilder;
use std::path::Path;

/// A dense float array read from a `.npy` file, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Writes a float32 C-order array atomically. `data.len()` must equal the product of `shape`.
pub fn write_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let expected: usize = shape.iter().product();
    if expected != data.len() {
        return Err(Error::input(format!(
            "{}: internal error, {} values for shape {:?}",
            path.display(),
            data.len(),
            shape
        )));
    }
    let shape_u64: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    super::write_atomic(path, |w| {
        let mut writer = npyz::WriteOptions::<f32>::new()
            .default_dtype()
            .shape(&shape_u64)
            .writer(w)
            .begin_nd()?;
        writer.extend(data.iter().copied())?;
        writer.finish()
    })
}

/// Writes an int8 C-order array atomically (the transitions, `transitions.npy`).
/// `data.len()` must equal the product of `shape`.
pub fn write_i8(path: &Path, shape: &[usize], data: &[i8]) -> Result<()> {
    let expected: usize = shape.iter().product();
    if expected != data.len() {
        return Err(Error::input(format!(
            "{}: internal error, {} values for shape {:?}",
            path.display(),
            data.len(),
            shape
        )));
    }
    let shape_u64: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    super::write_atomic(path, |w| {
        let mut writer = npyz::WriteOptions::<i8>::new()
            .default_dtype()
            .shape(&shape_u64)
            .writer(w)
            .begin_nd()?;
        writer.extend(data.iter().copied())?;
        writer.finish()
    })
}

/// An int8 array read from a `.npy` file, row-major, with its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyI8 {
    pub shape: Vec<usize>,
    pub data: Vec<i8>,
}

/// Reads an int8 `.npy` array (C order); other dtypes are refused naming the file.
pub fn read_i8(path: &Path) -> Result<NpyI8> {
    let bytes = super::input::read_input(path)?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| Error::bad_file(path, format!("not a .npy array ({e})")))?;
    if npy.order() != npyz::Order::C {
        return Err(Error::bad_file(
            path,
            "Fortran-ordered array; save it in C order",
        ));
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let descr = match npy.dtype() {
        npyz::DType::Plain(t) => t.to_string(),
        other => {
            return Err(Error::bad_file(
                path,
                format!("unsupported dtype {other:?}, expected int8"),
            ))
        }
    };
    if !descr.ends_with("i1") {
        return Err(Error::bad_file(
            path,
            format!("dtype {descr} is not an int8 array"),
        ));
    }
    let needed = shape
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64));
    if needed.is_none_or(|n| n > bytes.len() as u64) {
        return Err(Error::bad_file(
            path,
            format!(
                "the header's shape {shape:?} needs more data than the file's {} bytes",
                bytes.len()
            ),
        ));
    }
    let data: Vec<i8> = npy
        .into_vec::<i8>()
        .map_err(|e| Error::bad_file(path, format!("corrupt data ({e})")))?;
    if data.len() != shape.iter().product::<usize>() {
        return Err(Error::bad_file(path, "truncated array data"));
    }
    Ok(NpyI8 { shape, data })
}

/// Reads a float32 or float64 `.npy` array (any byte order, C order). Other dtypes and
/// Fortran-ordered arrays are refused with a message naming the file.
pub fn read_f32(path: &Path) -> Result<NpyArray> {
    let bytes = super::input::read_input(path)?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| Error::bad_file(path, format!("not a .npy array ({e})")))?;
    if npy.order() != npyz::Order::C {
        return Err(Error::bad_file(
            path,
            "Fortran-ordered array; save it in C order",
        ));
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let dtype = npy.dtype();
    let descr = match &dtype {
        npyz::DType::Plain(t) => t.to_string(),
        other => {
            return Err(Error::bad_file(
                path,
                format!("unsupported dtype {other:?}, expected float32"),
            ))
        }
    };
    // The header's shape against the file's size before any allocation: a header may
    // claim more elements than the file holds.
    let item = if descr.ends_with("f8") { 8u64 } else { 4 };
    let needed = shape
        .iter()
        .try_fold(item, |acc, &d| acc.checked_mul(d as u64));
    if needed.is_none_or(|n| n > bytes.len() as u64) {
        return Err(Error::bad_file(
            path,
            format!(
                "the header's shape {shape:?} needs more data than the file's {} bytes",
                bytes.len()
            ),
        ));
    }
    let data: Vec<f32> = if descr.ends_with("f4") {
        npy.into_vec::<f32>()
            .map_err(|e| Error::bad_file(path, format!("corrupt data ({e})")))?
    } else if descr.ends_with("f8") {
        npy.into_vec::<f64>()
            .map_err(|e| Error::bad_file(path, format!("corrupt data ({e})")))?
            .into_iter()
            .map(|v| v as f32)
            .collect()
    } else {
        return Err(Error::bad_file(
            path,
            format!("dtype {descr} is not a float array (expected float32)"),
        ));
    };
    if data.len() != shape.iter().product::<usize>() {
        return Err(Error::bad_file(path, "truncated array data"));
    }
    Ok(NpyArray { shape, data })
}
