//! `plant`: the one command users type (the README's "Run the paper's scenario").

use std::process::ExitCode;

mod cli;

/// Counts heap allocations per thread, to check the lockstep loop allocates nothing
/// per tick (`transport::alloc_count`).
#[global_allocator]
static ALLOC: transport::alloc_count::CountingAlloc = transport::alloc_count::CountingAlloc;

fn main() -> ExitCode {
    match cli::run(cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => cli::exit::report(&e),
    }
}
