//! The `markerskin` command: the library's stages as subcommands (`markerskin --help`).

fn main() {
    // A reader that stops early (`markerskin fidelity | head`) closes the pipe: the command ends
    // there, as Unix tools do, instead of panicking in `println!` (Rust ignores SIGPIPE).
    #[cfg(unix)]
    // SAFETY: the first statement, before any other thread exists; it restores the default
    // action of one signal and touches no memory of this program.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(markerskin::cli::main());
}
