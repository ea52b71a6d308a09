//! `mcap2log`: `mcap2robotlog` under a name for every log format; see
//! [`robotlog2mcap::cli::to_log`].

fn main() -> std::process::ExitCode {
    robotlog2mcap::cli::to_log::main_with_args(std::env::args_os())
}
