//! The `markerskin` command: the library's stages as subcommands (`markerskin --help`).

fn main() {
    std::process::exit(markerskin::cli::main());
}
