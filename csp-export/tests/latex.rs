//! The LaTeX output is well formed, as judged by real LaTeX math parsers:
//!
//! - `latex2mathml` (PyPI), required: installed by this test into a virtualenv under the target
//!   directory (`python3 -m venv` + `pip install latex2mathml==3.81.1`, needs PyPI once), or
//!   taken from the Python named by `CSP_LATEX_PYTHON`. Its converter accepts unknown commands
//!   and stray braces as identifiers, so the check also rejects MathML that contains them.
//! - KaTeX (npm), when `node` and `npm` are on the PATH: `npm install katex@0.16` into the
//!   target directory, rendered with `throwOnError` and `strict: "error"`.
//!
//! Set `CSP_SKIP_LATEX_CHECK=1` to skip (the test then says so); without it a missing parser
//! fails the test.

mod common;

use csp_export::interval::Interval;
use csp_export::print::{Document, latex};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const LATEX2MATHML: &str = "latex2mathml==3.81.1";

/// Checks every argument file: each `%` comment line is skipped, each `equation` body is
/// converted; prints `ok` or the first error and exits 1.
const CHECK_PY: &str = r#"
import re, sys
from latex2mathml.converter import convert
bad = 0
for path in sys.argv[1:]:
    text = open(path, encoding="utf-8").read()
    body = "\n".join(l for l in text.splitlines() if not l.lstrip().startswith("%"))
    rest = re.sub(r"\\begin\{equation\}(.*?)\\end\{equation\}", "", body, flags=re.S).strip()
    eqs = re.findall(r"\\begin\{equation\}(.*?)\\end\{equation\}", body, flags=re.S)
    if rest or not eqs:
        print(f"{path}: expected only comments and equation environments, left: {rest[:80]!r}")
        bad = 1
        continue
    for eq in eqs:
        try:
            mathml = convert(eq)
        except Exception as e:
            print(f"{path}: {type(e).__name__}: {e} in {eq.strip()[:120]!r}")
            bad = 1
            continue
        for marker in ("<mi>\\", "<mi>{</mi>", "<mi>}</mi>", "<merror"):
            if marker in mathml:
                print(f"{path}: {marker!r} in the MathML (unknown command or stray brace) of {eq.strip()[:120]!r}")
                bad = 1
print("ok" if not bad else "failed")
sys.exit(bad)
"#;

const CHECK_JS: &str = r#"
const katex = require("katex");
const fs = require("fs");
let bad = 0;
for (const path of process.argv.slice(2)) {
  const text = fs.readFileSync(path, "utf8").split("\n").filter(l => !l.trim().startsWith("%")).join("\n");
  const eqs = [...text.matchAll(/\\begin\{equation\}([\s\S]*?)\\end\{equation\}/g)].map(m => m[1]);
  if (eqs.length === 0) { console.log(path + ": no equation"); bad = 1; }
  for (const eq of eqs) {
    try { katex.renderToString(eq, { throwOnError: true, strict: "error", displayMode: true }); }
    catch (e) { console.log(path + ": " + e.message); bad = 1; }
  }
}
console.log(bad ? "failed" : "ok");
process.exit(bad);
"#;

fn tool_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("latex-check")
}

fn skip() -> bool {
    std::env::var("CSP_SKIP_LATEX_CHECK").is_ok_and(|v| !v.is_empty() && v != "0")
}

/// A Python with latex2mathml, installing it into a virtualenv the first time.
fn python() -> &'static PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        if let Ok(p) = std::env::var("CSP_LATEX_PYTHON") {
            return PathBuf::from(p);
        }
        let venv = tool_dir().join("venv");
        let py = venv.join("bin/python");
        let has = |py: &Path| {
            Command::new(py)
                .args(["-c", "import latex2mathml.converter"])
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if has(&py) {
            return py;
        }
        let step = |cmd: &mut Command, what: &str| {
            let out = cmd.output().unwrap_or_else(|e| {
                panic!("{what}: {e}; install python3, or set CSP_SKIP_LATEX_CHECK=1 to skip")
            });
            assert!(
                out.status.success(),
                "{what} failed (set CSP_LATEX_PYTHON to a Python with {LATEX2MATHML}, or \
                 CSP_SKIP_LATEX_CHECK=1 to skip):\n{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        };
        std::fs::create_dir_all(tool_dir()).unwrap();
        step(
            Command::new("python3").args(["-m", "venv"]).arg(&venv),
            "python3 -m venv",
        );
        step(
            Command::new(&py).args(["-m", "pip", "install", "--quiet", LATEX2MATHML]),
            "pip install latex2mathml",
        );
        assert!(
            has(&py),
            "latex2mathml is not importable after installing it"
        );
        py
    })
}

/// Runs the latex2mathml check on `files`: `Ok` or the checker's report.
fn check_latex2mathml(files: &[PathBuf]) -> Result<(), String> {
    let script = tool_dir().join("check.py");
    std::fs::create_dir_all(tool_dir()).unwrap();
    std::fs::write(&script, CHECK_PY).unwrap();
    let out = Command::new(python())
        .arg(&script)
        .args(files)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout).into_owned();
    if out.status.success() {
        Ok(())
    } else {
        Err(report)
    }
}

/// The KaTeX module directory, if node and npm are there and it installs.
fn katex() -> Option<&'static PathBuf> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tool_dir().join("node");
        if dir.join("node_modules/katex").is_dir() {
            return Some(dir);
        }
        let node = Command::new("node").arg("--version").output();
        if !node.is_ok_and(|o| o.status.success()) {
            eprintln!("note: node is not installed: KaTeX check skipped (latex2mathml still runs)");
            return None;
        }
        std::fs::create_dir_all(&dir).unwrap();
        let out = Command::new("npm")
            .args(["install", "--silent", "--no-audit", "--no-fund", "--prefix"])
            .arg(&dir)
            .arg("katex@0.16")
            .output();
        match out {
            Ok(o) if o.status.success() => Some(dir),
            _ => {
                eprintln!("note: npm install katex failed: KaTeX check skipped");
                None
            }
        }
    })
    .as_ref()
}

fn check_katex(files: &[PathBuf]) -> Result<(), String> {
    let Some(dir) = katex() else { return Ok(()) };
    let script = dir.join("check.js");
    std::fs::write(&script, CHECK_JS).unwrap();
    let out = Command::new("node")
        .arg(&script)
        .args(files)
        .env("NODE_PATH", dir.join("node_modules"))
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout).into_owned();
    if out.status.success() {
        Ok(())
    } else {
        Err(report)
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn latex_of_every_operator_parses_with_latex2mathml_and_katex() {
    if skip() {
        eprintln!("CSP_SKIP_LATEX_CHECK is set: LaTeX well-formedness not checked");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let names: Vec<String> = ["x", r"\dot{x}", r"\theta"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut files = Vec::new();
    for (k, p) in common::fixture_policies().iter().enumerate() {
        // Once with no domain (every guard printed as a named operator), once on a small box
        // (exact exp and log printed as \exp and \ln).
        for (tag, domain) in [
            ("guarded", vec![]),
            ("exact", vec![Interval::new(0.5, 1.0); p.obs_dim()]),
        ] {
            let doc = Document {
                policy: p,
                title: format!("fixture {k} {tag} {{with braces}} % and a percent"),
                facts: vec!["fact one".into(), "fact\ntwo".into()],
                domain,
            };
            let text = latex::print(&doc, &names[..p.obs_dim().min(3)]);
            files.push(write(dir.path(), &format!("p{k}-{tag}.tex"), &text));
        }
    }
    check_latex2mathml(&files).unwrap_or_else(|r| panic!("latex2mathml rejected:\n{r}"));
    check_katex(&files).unwrap_or_else(|r| panic!("KaTeX rejected:\n{r}"));
}

#[test]
fn the_checkers_reject_malformed_latex() {
    if skip() {
        eprintln!("CSP_SKIP_LATEX_CHECK is set: LaTeX well-formedness not checked");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (k, bad) in [r"\frac{a}{", r"\foo{x}", r"x + y }", r"\left( x", r"x^"]
        .iter()
        .enumerate()
    {
        let f = write(
            dir.path(),
            &format!("bad{k}.tex"),
            &format!("\\begin{{equation}}\n{bad}\n\\end{{equation}}\n"),
        );
        assert!(
            check_latex2mathml(std::slice::from_ref(&f)).is_err(),
            "latex2mathml check accepted {bad}"
        );
        if katex().is_some() {
            assert!(check_katex(&[f]).is_err(), "KaTeX accepted {bad}");
        }
    }
    let stray = write(dir.path(), "stray.tex", "a_{0} = 1\n");
    assert!(
        check_latex2mathml(&[stray]).is_err(),
        "text outside equations accepted"
    );
}
