fn main() {
    if let Err(e) = famjoco::cli::run() {
        eprintln!("error: {e:#}");
        std::process::exit(famjoco::exit_code(&e));
    }
}
