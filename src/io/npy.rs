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
    write_array(path, shape, data)
}

/// Writes an int8 C-order array atomically (the transitions, `transitions.npy`).
/// `data.len()` must equal the product of `shape`.
pub fn write_i8(path: &Path, shape: &[usize], data: &[i8]) -> Result<()> {
    write_array(path, shape, data)
}

fn write_array<T: npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[usize],
    data: &[T],
) -> Result<()> {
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
        let mut writer = npyz::WriteOptions::<T>::new()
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

/// The header of a C-order `.npy` file: the reader, its shape and its dtype descriptor
/// (`"<f4"`, `"|i1"`, ...); `expected` names the dtype for the message on other dtypes.
fn header<'a>(
    path: &Path,
    bytes: &'a [u8],
    expected: &str,
) -> Result<(npyz::NpyFile<&'a [u8]>, Vec<usize>, String)> {
    let npy = npyz::NpyFile::new(bytes)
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
                format!("unsupported dtype {other:?}, expected {expected}"),
            ))
        }
    };
    Ok((npy, shape, descr))
}

/// The header's shape against the file's size before any allocation: a header may claim
/// more elements than the file holds.
fn check_size(path: &Path, shape: &[usize], item: u64, file_bytes: usize) -> Result<()> {
    let needed = shape
        .iter()
        .try_fold(item, |acc, &d| acc.checked_mul(d as u64));
    if needed.is_none_or(|n| n > file_bytes as u64) {
        return Err(Error::bad_file(
            path,
            format!(
                "the header's shape {shape:?} needs more data than the file's {file_bytes} bytes"
            ),
        ));
    }
    Ok(())
}

fn corrupt(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::bad_file(path, format!("corrupt data ({e})"))
}

/// Reads an int8 `.npy` array (C order); other dtypes are refused naming the file.
pub fn read_i8(path: &Path) -> Result<NpyI8> {
    let bytes = super::input::read_input(path)?;
    let (npy, shape, descr) = header(path, &bytes, "int8")?;
    if !descr.ends_with("i1") {
        return Err(Error::bad_file(
            path,
            format!("dtype {descr} is not an int8 array"),
        ));
    }
    check_size(path, &shape, 1, bytes.len())?;
    let data: Vec<i8> = npy.into_vec::<i8>().map_err(|e| corrupt(path, e))?;
    if data.len() != shape.iter().product::<usize>() {
        return Err(Error::bad_file(path, "truncated array data"));
    }
    Ok(NpyI8 { shape, data })
}

/// Reads a float32 or float64 `.npy` array (any byte order, C order). Other dtypes and
/// Fortran-ordered arrays are refused with a message naming the file.
pub fn read_f32(path: &Path) -> Result<NpyArray> {
    let bytes = super::input::read_input(path)?;
    let (npy, shape, descr) = header(path, &bytes, "float32")?;
    check_size(
        path,
        &shape,
        if descr.ends_with("f8") { 8 } else { 4 },
        bytes.len(),
    )?;
    let data: Vec<f32> = if descr.ends_with("f4") {
        npy.into_vec::<f32>().map_err(|e| corrupt(path, e))?
    } else if descr.ends_with("f8") {
        npy.into_vec::<f64>()
            .map_err(|e| corrupt(path, e))?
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
