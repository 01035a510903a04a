fn main() {
    if let Err(e) = famjoco::cli::run() {
        // A reader that stopped reading (`famjoco points … | head -1`) is not an error.
        if famjoco::is_broken_pipe(&e) {
            std::process::exit(0);
        }
        eprintln!("error: {e:#}");
        std::process::exit(famjoco::exit_code(&e));
    }
}
