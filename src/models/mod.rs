//! Model implementations on the engine's kernels.
