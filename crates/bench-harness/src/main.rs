//! `pds-bench`: see `pds-bench --help` and `docs/cli.md`.

fn main() {
    std::process::exit(bench_harness::cli::main_with_args(std::env::args_os()));
}
