//! `robotlog2mcap`: see [`robotlog2mcap::cli::to_mcap`].

fn main() -> std::process::ExitCode {
    robotlog2mcap::cli::to_mcap::main_with_args(std::env::args_os())
}
