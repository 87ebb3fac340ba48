use clap::Parser;
use std::process::ExitCode;

// Counts heap bytes for `skinage study`'s peak-memory column.
#[global_allocator]
static ALLOCATOR: skinage::memory::CountingAllocator = skinage::memory::CountingAllocator;

fn main() -> ExitCode {
    let cli = skinage::cli::Cli::parse();
    match skinage::app::run(cli) {
        Ok(skinage::app::Outcome::Success) => ExitCode::SUCCESS,
        Ok(skinage::app::Outcome::DifferenceFound) => ExitCode::from(1),
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::from(2)
        }
    }
}
