//! The documentation cannot drift from the program: every command line it shows parses,
//! every subcommand's help runs, every link between its pages resolves, its layout
//! chapter describes every folder of the repository, and the lists of methods the
//! command line prints come from the method registry.
use crate::common::*;
use famjoco::agents::ALGORITHMS;

/// The README and every chapter of the book.
fn pages() -> Vec<PathBuf> {
    let mut v = vec![repo("README.md")];
    let mut chapters: Vec<PathBuf> = std::fs::read_dir(repo("docs/src"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    chapters.sort();
    v.extend(chapters);
    v
}

/// Shell words: whitespace-separated, single and double quotes grouping.
fn words(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut any) = (Vec::new(), String::new(), None, false);
    for c in line.chars() {
        match (quote, c) {
            (None, '\'' | '"') => (quote, any) = (Some(c), true),
            (Some(q), c) if c == q => quote = None,
            (None, c) if c.is_whitespace() => {
                if any {
                    out.push(std::mem::take(&mut cur));
                }
                any = false;
            }
            (_, c) => {
                cur.push(c);
                any = true;
            }
        }
    }
    if any {
        out.push(cur);
    }
    out
}

/// The `famjoco …` command lines of a page's shell blocks (continuations joined,
/// comments cut).
fn command_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("```") {
            in_sh = !in_sh && (t == "```sh" || t == "```bash");
            continue;
        }
        if !in_sh {
            continue;
        }
        pending.push_str(line.trim_end_matches('\\'));
        pending.push(' ');
        if line.ends_with('\\') {
            continue;
        }
        let whole = std::mem::take(&mut pending);
        let code = match whole.find(" #") {
            Some(i) => &whole[..i],
            None => &whole,
        };
        if code.trim_start().starts_with("famjoco ") {
            out.push(code.trim().to_string());
        }
    }
    out
}

#[test]
fn every_command_line_in_the_docs_parses() {
    let mut seen = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for line in command_lines(&text) {
            let w = words(&line);
            if let Err(e) = famjoco::cli::parses(&w) {
                panic!("{}: `{line}` does not parse:\n{e}", page.display());
            }
            seen += 1;
        }
    }
    // The extractor must find the shell blocks at all (21 command lines when written).
    assert!(seen >= 20, "only {seen} command lines found in the docs");
}

#[test]
fn every_subcommand_has_help() {
    let cmd = famjoco::cli::command();
    let subs: Vec<String> = cmd.get_subcommands().filter(|s| !s.is_hide_set()).map(|s| s.get_name().to_string()).collect();
    assert!(subs.len() >= 18, "{subs:?}");
    for s in subs {
        let out = famjoco().args([s.as_str(), "--help"]).assert().success().get_output().stdout.clone();
        assert!(String::from_utf8_lossy(&out).contains("Usage: famjoco"), "{s} --help");
    }
}

#[test]
fn links_between_the_pages_resolve() {
    let link = regex_lite("](");
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let dir = page.parent().unwrap();
        for target in link(&text) {
            if target.starts_with("http") || target.starts_with('#') {
                continue;
            }
            let file = target.split('#').next().unwrap();
            assert!(dir.join(file).exists(), "{}: link to {target}, which does not exist", page.display());
        }
    }
    // The book's table of contents names every chapter, and only chapters.
    let summary = std::fs::read_to_string(repo("docs/src/SUMMARY.md")).unwrap();
    for page in pages().iter().skip(1).filter(|p| !p.ends_with("SUMMARY.md")) {
        let name = page.file_name().unwrap().to_str().unwrap();
        assert!(summary.contains(&format!("({name})")), "docs/src/SUMMARY.md does not list {name}");
    }
}

/// The targets of `[text](target)` links.
fn regex_lite(open: &'static str) -> impl Fn(&str) -> Vec<String> {
    move |text: &str| {
        let mut out = Vec::new();
        let mut rest = text;
        while let Some(i) = rest.find(open) {
            rest = &rest[i + open.len()..];
            if let Some(j) = rest.find(')') {
                out.push(rest[..j].to_string());
                rest = &rest[j..];
            }
        }
        out
    }
}

#[test]
fn the_layout_chapter_describes_every_folder_of_the_repository() {
    let out = std::process::Command::new("git").args(["ls-files"]).current_dir(repo("")).output().unwrap();
    assert!(out.status.success(), "git ls-files");
    let mut folders: Vec<String> =
        String::from_utf8_lossy(&out.stdout).lines().filter_map(|l| l.split_once('/').map(|(d, _)| d.to_string())).collect();
    folders.sort();
    folders.dedup();
    let layout = std::fs::read_to_string(repo("docs/src/layout.md")).unwrap();
    for f in &folders {
        assert!(layout.contains(&format!("`{f}/`")), "docs/src/layout.md does not describe the folder `{f}/`");
    }
    let crates: Vec<String> =
        std::fs::read_dir(repo("crates")).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    for c in crates {
        assert!(layout.contains(&format!("`{c}/`")), "docs/src/layout.md does not describe crates/{c}/");
    }
}

#[test]
fn the_command_line_lists_methods_from_the_registry() {
    let names: Vec<&str> = ALGORITHMS.iter().map(|e| e.name).collect();
    let help = stdout(&["run", "--help"]);
    assert!(help.contains(&format!("Comma-separated methods: {}", names.join(", "))), "{help}");
    let tables: Vec<String> = names.iter().map(|n| format!("[{n}]")).collect();
    assert!(help.contains(&format!("TOML tables {}", tables.join(", "))), "{help}");
    fails_with(&["run", "pendulum5", "--methods", "a2c"], &format!("unknown method `a2c` (known: {})", names.join(", ")));
    // `show` lists the methods that can act in the task, in registry order.
    let continuous: Vec<&str> =
        ALGORITHMS.iter().filter(|e| e.actions != famjoco::agents::registry::Actions::Discrete).map(|e| e.name).collect();
    let show: serde_json::Value = serde_json::from_str(&stdout(&["show", "half_cheetah", "--json"])).unwrap();
    assert_eq!(show["methods"], serde_json::json!(continuous));
    let discrete: Vec<&str> =
        ALGORITHMS.iter().filter(|e| e.actions != famjoco::agents::registry::Actions::Continuous).map(|e| e.name).collect();
    assert!(stdout(&["show", "cartpole"]).contains(&format!("methods for this task: {}", discrete.join(", "))));
}

/// The presets page shows `presets.toml` as it is: its tables are generated from it.
#[test]
fn presets_the_page_lists_every_preset_entry_as_the_file_holds_it() {
    let path = repo("docs/src/presets.md");
    let page = std::fs::read_to_string(&path).unwrap();
    let marker = "<!-- presets: generated -->\n";
    let at = page.find(marker).expect("docs/src/presets.md has the generated part's marker") + marker.len();
    let want = famjoco::agents::preset::markdown();
    if std::env::var("FAMJOCO_DOCS").as_deref() == Ok("write") {
        std::fs::write(&path, format!("{}{want}", &page[..at])).unwrap();
        return;
    }
    assert!(page[at..] == want, "docs/src/presets.md is out of step with presets.toml: regenerate it with FAMJOCO_DOCS=write");
}
