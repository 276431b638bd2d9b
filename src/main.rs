fn main() {
    std::process::exit(markerskin::cli::main());
}
