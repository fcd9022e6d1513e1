//! Every relative link and image in `README.md` and `docs/**/*.md` resolves: the file it
//! names exists (relative to the page's directory), and its `#anchor`, if it has one, is the
//! anchor GitHub gives a heading of the target page. Links to `http(s)://` and `mailto:`,
//! and anything inside fenced code blocks or inline code, are not checked.

use std::collections::{HashMap, HashSet};
use std::fs;
use std::path::{Component, Path, PathBuf};

/// A link `[text](target)` or an image `![alt](target)` in a page.
#[derive(Debug, PartialEq)]
struct Link {
    /// The 1-based line of its `](`.
    line: usize,
    target: String,
}

/// The anchor GitHub gives a heading: lowercased, each space turned into `-`, and every
/// character other than a letter, a digit, `-` or `_` dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            '-' | '_' => Some(c),
            c if c.is_alphanumeric() => Some(c),
            _ => None,
        })
        .collect()
}

/// The page with the lines of its fenced code blocks (``` or ~~~) emptied; every line stays
/// where it was, so line numbers still hold.
fn blank_fences(markdown: &str) -> String {
    let mut fence: Option<&str> = None;
    let mut out = String::with_capacity(markdown.len());
    for line in markdown.lines() {
        let start = line.trim_start();
        let marker = ["```", "~~~"].into_iter().find(|m| start.starts_with(*m));
        match (fence, marker) {
            (None, Some(m)) => fence = Some(m),
            (Some(open), Some(m)) if open == m => fence = None,
            (None, None) => out.push_str(line),
            _ => {}
        }
        out.push('\n');
    }
    out
}

/// The text with each inline code span (a run of backticks up to the next run of as many)
/// turned into spaces; newlines are kept. A run with no closing run stays as it is.
fn blank_inline_code(text: &str) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    let run_at = |chars: &[char], i: usize| chars[i..].iter().take_while(|&&c| c == '`').count();
    let mut i = 0;
    while i < chars.len() {
        if chars[i] != '`' {
            i += 1;
            continue;
        }
        let n = run_at(&chars, i);
        let mut j = i + n;
        let close = loop {
            if j >= chars.len() {
                break None;
            }
            if chars[j] == '`' {
                let m = run_at(&chars, j);
                if m == n {
                    break Some(j + m);
                }
                j += m;
            } else {
                j += 1;
            }
        };
        match close {
            Some(end) => {
                for c in &mut chars[i..end] {
                    if *c != '\n' {
                        *c = ' ';
                    }
                }
                i = end;
            }
            None => i += n,
        }
    }
    chars.into_iter().collect()
}

/// Whether a `]` at `close` ends a bracketed text: a matching `[` before it, within the
/// same paragraph.
fn has_opening_bracket(chars: &[char], close: usize) -> bool {
    let mut depth = 0usize;
    for (j, &c) in chars[..close].iter().enumerate().rev() {
        match c {
            ']' => depth += 1,
            '[' if depth == 0 => return true,
            '[' => depth -= 1,
            '\n' if j > 0 && chars[j - 1] == '\n' => return false,
            _ => {}
        }
    }
    false
}

/// Every link and image of a page outside code, in order, with its line.
fn links(markdown: &str) -> Vec<Link> {
    let chars: Vec<char> = blank_inline_code(&blank_fences(markdown)).chars().collect();
    let mut found = Vec::new();
    let mut line = 1;
    for (i, &c) in chars.iter().enumerate() {
        if c == '\n' {
            line += 1;
        }
        if c != ']' || chars.get(i + 1) != Some(&'(') || !has_opening_bracket(&chars, i) {
            continue;
        }
        let target: String = chars[i + 2..]
            .iter()
            .take_while(|c| **c != ')' && !c.is_whitespace())
            .collect();
        found.push(Link { line, target });
    }
    found
}

/// The anchors of a page's ATX headings (`#` to `######`). A heading's link targets are
/// dropped first, as GitHub anchors the rendered text; a repeated anchor gets `-1`, `-2`, ...
fn anchors(markdown: &str) -> HashSet<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = HashSet::new();
    for line in blank_fences(markdown).lines() {
        let hashes = line.chars().take_while(|&c| c == '#').count();
        let rest = &line[hashes..];
        if !(1..=6).contains(&hashes) || !(rest.is_empty() || rest.starts_with(' ')) {
            continue;
        }
        let mut text = rest.trim().trim_end_matches('#').to_string();
        while let Some(start) = text.find("](") {
            let end = text[start..]
                .find(')')
                .map_or(text.len(), |e| start + e + 1);
            text.replace_range(start + 1..end, "");
        }
        let base = slug(&text);
        let n = seen.entry(base.clone()).or_insert(0);
        out.insert(if *n == 0 {
            base.clone()
        } else {
            format!("{base}-{n}")
        });
        *n += 1;
    }
    out
}

/// `README.md` and every `.md` file under `docs/`, in name order.
fn pages(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.expect("a directory entry").path())
            .collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|x| x == "md") {
                out.push(path);
            }
        }
    }
    let mut out = vec![root.join("README.md")];
    walk(&root.join("docs"), &mut out);
    out
}

/// `relative` taken from `dir`, with its `.` and `..` steps resolved (so that a message
/// names `docs/x.md`, not `docs/sub/../x.md`).
fn resolve(dir: &Path, relative: &str) -> PathBuf {
    let mut out = dir.to_path_buf();
    for part in Path::new(relative).components() {
        match part {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// One line per broken link of the pages under `root`: page, line, target, and why.
fn broken_links(root: &Path) -> Vec<String> {
    let shown = |p: &Path| p.strip_prefix(root).unwrap_or(p).display().to_string();
    let read = |p: &Path| fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut headings: HashMap<PathBuf, HashSet<String>> = HashMap::new();
    let mut broken = Vec::new();
    for page in pages(root) {
        for Link { line, target } in links(&read(&page)) {
            if ["http://", "https://", "mailto:"]
                .iter()
                .any(|s| target.starts_with(*s))
            {
                continue;
            }
            let (path, anchor) = target.split_once('#').unwrap_or((target.as_str(), ""));
            let file = if path.is_empty() {
                page.clone()
            } else {
                resolve(page.parent().expect("a page's directory"), path)
            };
            let why = if target.is_empty() {
                "an empty target".to_string()
            } else if !file.exists() {
                format!("no file {}", shown(&file))
            } else if anchor.is_empty() {
                continue;
            } else if file.extension().is_none_or(|x| x != "md") {
                format!("an anchor into {}, which is not Markdown", shown(&file))
            } else {
                let known = headings
                    .entry(file.clone())
                    .or_insert_with(|| anchors(&read(&file)));
                if known.contains(anchor) {
                    continue;
                }
                format!("no heading of {} has the anchor #{anchor}", shown(&file))
            };
            broken.push(format!("{}:{line}: ({target}): {why}", shown(&page)));
        }
    }
    broken
}

#[test]
fn every_link_in_readme_and_docs_resolves() {
    let broken = broken_links(Path::new(env!("CARGO_MANIFEST_DIR")));
    assert!(
        broken.is_empty(),
        "{} broken link(s) in README.md and docs/:\n{}",
        broken.len(),
        broken.join("\n")
    );
}

#[test]
fn slug_drops_punctuation_and_turns_spaces_into_hyphens_as_github_does() {
    assert_eq!(slug("The DDS stack, patched"), "the-dds-stack-patched");
    assert_eq!(
        slug("The paper's tasks offline"),
        "the-papers-tasks-offline"
    );
    assert_eq!(
        slug("The offline planner: `pe_plan`"),
        "the-offline-planner-pe_plan"
    );
    assert_eq!(
        slug("Results (simulation, `launch_scripts/paper_figures.sh`)"),
        "results-simulation-launch_scriptspaper_figuressh"
    );
    assert_eq!(
        slug("§12. Executing a plan: the lead-in and the controlled end"),
        "12-executing-a-plan-the-lead-in-and-the-controlled-end"
    );
    assert_eq!(slug("Swing-up 0 → π"), "swing-up-0--π");
}

#[test]
fn a_repeated_heading_gets_a_numbered_anchor_and_link_targets_are_not_part_of_it() {
    let got = anchors(
        "# Tested\n## Tested\n```\n# not a heading\n```\n## See [model.md](model.md#x)\n#nospace\n",
    );
    let want: HashSet<String> = ["tested", "tested-1", "see-modelmd"]
        .map(String::from)
        .into();
    assert_eq!(got, want);
}

#[test]
fn links_in_code_are_skipped_and_images_and_line_numbers_are_found() {
    let md = "See [a](a.md#x) and `[b](b.md)`.\n```sh\n[c](c.md)\n```\n![d](d.png) [e](https://e \"title\")\n``x [f](f.md) ``, a] (g)\n";
    let got: Vec<(usize, String)> = links(md).into_iter().map(|l| (l.line, l.target)).collect();
    let want = [(1, "a.md#x"), (5, "d.png"), (5, "https://e")].map(|(l, t)| (l, t.to_string()));
    assert_eq!(got, want);
}
