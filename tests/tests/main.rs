//! All end-to-end tests of `pf-tests` in one test binary (`autotests = false` and one `[[test]]`
//! in `tests/Cargo.toml`): one link instead of fifteen, and the tests of every file share the
//! harness's threads, so a slow file no longer runs alone at the end. Each file below is one
//! module; run one with `cargo test -p pf-tests --test e2e replay_ci::` (a name filter).

#[path = "support/replay_support.rs"]
mod support;

mod calibrate;
mod carmen;
mod convert;
mod diff;
mod layout;
mod maps;
mod recovery;
mod replay;
mod replay_ci;
mod ros2;
mod ros2_bags;
mod semireal;
mod simulate;
mod sweep;
mod toolchain;
