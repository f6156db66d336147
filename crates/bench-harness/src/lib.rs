//! `bench-harness`: the `pds-bench` binary and the library behind it.
#![deny(missing_docs)]

pub mod dmtools;
mod error;
pub mod records;
pub mod seeds;
pub mod table;

pub use error::{HarnessError, Result};
