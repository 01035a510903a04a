fn main() {
    if let Err(e) = famjoco::cli::run() {
        eprintln!("error: {e:#}");
        let code = e.downcast_ref::<famjoco::Error>().map(|e| e.exit_code()).unwrap_or(1);
        std::process::exit(code);
    }
}
