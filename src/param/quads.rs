//! Quad extraction (todo).
