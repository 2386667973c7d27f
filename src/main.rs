//! The `bendfield` command line. Every failure is one line on stderr and a non-zero exit.

fn main() {
    bendfield::cli::main()
}
