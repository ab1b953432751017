//! The `colift` command-line tool.

fn main() -> std::process::ExitCode {
    colift::cli::main()
}
