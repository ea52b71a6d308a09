//! Placeholder: the benchmark lands in a following commit.
fn main() {}
