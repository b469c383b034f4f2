//! Every command in the docs runs: the ```sh blocks of README.md and docs/*.md are split into
//! commands (a trailing `\` continues a line), and each `penumbra ...` (or `cargo run --release --
//! ...`) command runs with the built binary, in order, in one temporary folder per file where
//! `calibration/` and `fixtures/` of the repository are reachable. It must succeed.
//!
//! Conventions for doc writers:
//! - A command ending in `# not run in tests: <why>` is skipped and counted (too slow, needs
//!   hardware, is the test suite itself).
//! - A `penumbra` subcommand that this binary does not list in `penumbra help` (documented on
//!   another branch) is skipped and reported, so the docs and the binary can merge in any order.
//! - `../shared` resolves as it does from the repository root; a command that uses it is skipped
//!   (and reported) when it is absent. `benches/` and `docs/` are reachable too.
//! - ```text blocks are synopses (`[--option]` syntax) and are not run.
//! - Any other command in a ```sh block must carry the marker: the test fails otherwise.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

const MARKER: &str = "# not run in tests:";

/// One command of a ```sh block: its file, line and text (continuations joined).
#[derive(Debug)]
struct DocCommand {
    file: String,
    line: usize,
    text: String,
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn doc_files() -> Vec<PathBuf> {
    let mut files = vec![repo().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo().join("docs")).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "md")).collect();
    docs.sort();
    files.extend(docs);
    files
}

/// The commands of the ```sh blocks of one Markdown text.
fn sh_commands(file: &str, text: &str) -> Vec<DocCommand> {
    let (mut out, mut in_sh, mut pending): (Vec<DocCommand>, bool, Option<DocCommand>) = (Vec::new(), false, None);
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with("```") {
            in_sh = !in_sh && (line == "```sh" || line == "```bash");
            continue;
        }
        if !in_sh {
            continue;
        }
        let (body, cont) = match line.strip_suffix('\\') {
            Some(b) => (b.trim_end(), true),
            None => (line, false),
        };
        let cmd = match pending.take() {
            Some(mut c) => {
                c.text.push(' ');
                c.text.push_str(body);
                c
            }
            None if body.is_empty() || body.starts_with('#') => continue,
            None => DocCommand { file: file.into(), line: i + 1, text: body.into() },
        };
        if cont {
            pending = Some(cmd);
        } else {
            out.push(cmd);
        }
    }
    out
}

/// Splits a command into words: whitespace-separated, single or double quotes grouping, and a
/// `#` at the start of a word ending the command (a comment).
fn words(text: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut started) = (Vec::new(), String::new(), None, false);
    for ch in text.chars() {
        match (quote, ch) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, '\'' | '"') => {
                quote = Some(ch);
                started = true;
            }
            (None, c) if c.is_whitespace() => {
                if started {
                    out.push(std::mem::take(&mut cur));
                    started = false;
                }
            }
            (None, '#') if !started => break,
            (None, c) => {
                cur.push(c);
                started = true;
            }
        }
    }
    if started {
        out.push(cur);
    }
    out
}

/// The subcommands `penumbra help` lists.
fn known_subcommands() -> BTreeSet<String> {
    let o = Command::new(env!("CARGO_BIN_EXE_penumbra")).arg("help").output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    text.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

fn link(src: &Path, dst: &Path) {
    #[cfg(unix)]
    std::os::unix::fs::symlink(src, dst).unwrap();
    #[cfg(not(unix))]
    panic!("the docs test needs symbolic links ({} -> {})", dst.display(), src.display());
}

#[test]
fn parsing_joins_continuations_and_drops_comments() {
    let md = "text\n```sh\npenumbra simulate --rig a.json \\\n   --out sim   # a comment\n# only a comment\n```\n```text\npenumbra demo [--out DIR]\n```\n";
    let c = sh_commands("x.md", md);
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].line, 3);
    assert_eq!(words(&c[0].text), ["penumbra", "simulate", "--rig", "a.json", "--out", "sim"]);
    assert_eq!(words("penumbra reconstruct --depth-range '0,0.5' \"a b\""), ["penumbra", "reconstruct", "--depth-range", "0,0.5", "a b"]);
}

#[test]
fn every_documented_command_runs() {
    let known = known_subcommands();
    assert!(known.contains("simulate") && known.contains("reconstruct"), "penumbra help lists {known:?}");
    let root = std::env::temp_dir().join(format!("penumbra-docs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    // `../shared` (data beside the repository) is reachable from each file's folder as it is from
    // the repository root; commands that use it are skipped when it is absent.
    let shared = repo().join("../shared");
    std::fs::create_dir_all(&root).unwrap();
    if shared.exists() {
        link(&shared.canonicalize().unwrap(), &root.join("shared"));
    }
    let (mut ran, mut marked, mut unknown, mut failures) = (0, Vec::new(), Vec::new(), Vec::new());
    let t0 = std::time::Instant::now();
    for file in doc_files() {
        let name = file.strip_prefix(repo()).unwrap().display().to_string();
        let cmds = sh_commands(&name, &std::fs::read_to_string(&file).unwrap());
        if cmds.is_empty() {
            continue;
        }
        let dir = root.join(name.replace(['/', '.'], "_"));
        std::fs::create_dir_all(&dir).unwrap();
        for sub in ["calibration", "fixtures", "benches", "docs"] {
            if repo().join(sub).exists() {
                link(&repo().join(sub), &dir.join(sub));
            }
        }
        for c in cmds {
            let at = format!("{}:{}", c.file, c.line);
            if c.text.contains(MARKER) {
                marked.push(format!("{at}: {}", c.text));
                continue;
            }
            if c.text.contains("../shared") && !shared.exists() {
                unknown.push(format!("{at}: needs ../shared, which is absent"));
                continue;
            }
            let w = words(&c.text);
            let args: Vec<String> = match w.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
                ["penumbra", rest @ ..] => rest.iter().map(|s| s.to_string()).collect(),
                ["cargo", "run", "--release", "--", rest @ ..] => rest.iter().map(|s| s.to_string()).collect(),
                _ => {
                    failures.push(format!("{at}: `{}` is neither a penumbra command nor marked `{MARKER} <why>`", c.text));
                    continue;
                }
            };
            let sub = args.first().cloned().unwrap_or_default();
            if !sub.starts_with('-') && !known.contains(&sub) {
                unknown.push(format!("{at}: penumbra {sub} (not a subcommand of this binary)"));
                continue;
            }
            let t = std::time::Instant::now();
            let o = Command::new(env!("CARGO_BIN_EXE_penumbra")).args(&args).current_dir(&dir).output().unwrap();
            eprintln!("ran {at} in {:.1} s: {}", t.elapsed().as_secs_f64(), c.text);
            ran += 1;
            if !o.status.success() {
                failures.push(format!("{at}: `{}` failed: {}", c.text, String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")));
            }
        }
    }
    eprintln!("docs: ran {ran} commands in {:.1} s; skipped {} marked, {} for subcommands this binary lacks or absent data", t0.elapsed().as_secs_f64(), marked.len(), unknown.len());
    for m in &marked {
        eprintln!("  skipped (marked) {m}");
    }
    for u in &unknown {
        eprintln!("  skipped {u}");
    }
    std::fs::remove_dir_all(&root).ok();
    assert!(failures.is_empty(), "documented commands that fail:\n{}", failures.join("\n"));
    // The guide documents simulate, reconstruct, demo, reproduce and check-stability at least.
    assert!(ran >= 8, "only {ran} documented commands ran");
}
