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
    #[cfg(unix)]
    stop_cleanly_on_signals();
    std::process::exit(markerskin::cli::main());
}

/// Ctrl-C, `kill` and a closed terminal (SIGINT, SIGTERM, SIGHUP) end the command as before,
/// with 128 + the signal, but first take away the temporary files of outputs being written
/// (`io::remove_unfinished`): otherwise a killed export leaves gigabytes of `.NAME.PID.tmp`.
/// The three are blocked before any other thread starts, so every thread inherits the mask
/// and one thread takes them with `sigwait`, in ordinary code where removing files is safe (a
/// signal handler may not). Spawned programs (ffmpeg) start with the mask cleared by std.
#[cfg(unix)]
fn stop_cleanly_on_signals() {
    // SAFETY: plain calls on a signal set that lives on this stack; no other thread exists yet
    // (the second statement of main), so the mask set here is what every later thread gets.
    let set = unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            libc::sigaddset(&mut set, sig);
        }
        if libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) != 0 {
            return;
        }
        set
    };
    std::thread::spawn(move || {
        let mut sig: libc::c_int = 0;
        // SAFETY: `set` is an initialised signal set owned by this thread; `sig` is written by
        // sigwait only.
        if unsafe { libc::sigwait(&set, &mut sig) } == 0 {
            markerskin::io::remove_unfinished();
            std::process::exit(128 + sig);
        }
    });
}
