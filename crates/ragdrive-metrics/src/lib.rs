//! placeholder (being written)
pub mod tokenize;
