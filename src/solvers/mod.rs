//! Solvers. They know models and linear algebra, never images, files or the CLI.

pub mod amg;
pub mod backtracking;
pub mod cholesky;
pub mod gauss_newton;
pub mod linear;
pub mod min_heap;
pub mod multigrid;
pub mod observer;
pub mod ordering;
pub mod pcg;

pub use amg::{Amg, AmgHints, AmgParams, AmgStats};
pub use cholesky::SparseCholesky;
pub use gauss_newton::{GaussNewton, GaussNewtonReport, ModelProblem};
pub use linear::{LinearChoice, LinearMethod, LinearSolveReport, LinearSolver};
pub use observer::{EnergyLog, IterationRecord};
pub use pcg::{BlockMatrix, Jacobi, PatternMatrix, Pcg, PcgReport, Preconditioner, RowOperator};
pub mod alternating;
pub mod augmented_lagrangian;
pub mod branch_newton;
pub mod frozen;
pub mod greedy_miq;
pub mod trws;
