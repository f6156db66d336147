//! pds-bench
fn main() {}
