//! The systems `pds-bench` runs: each a [`crate::system::System`].

pub mod unicycle;
pub mod walker;
