//! placeholder, filled in shortly
fn main() {}
