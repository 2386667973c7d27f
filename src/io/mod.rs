//! File formats: PNG in and out, `.npy` float32 arrays, JSON records. Every writer goes
//! through [`atomic`], so a failed run never leaves a half-written output file.

pub mod atomic;
pub mod input;
pub mod json;
pub mod memory_folder;
pub mod npy;
pub mod obj;
pub mod output_dir;
pub mod png;
pub mod run_outputs;

pub use atomic::{ensure_output_dir, write_atomic};
pub use memory_folder::{MemoryFiles, MemoryFolder};
pub use output_dir::OutputDir;
