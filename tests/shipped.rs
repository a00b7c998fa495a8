//! The model and policies shipped under `examples/` (see `csp::shipped`) against the current
//! formats and exporter: this fails as soon as they go stale.
//!
//! - the model loads (`CspModel::load`), has the family's sizes and 10 test tasks;
//! - each context loads (csp-train's validating loader) and its z is the model's posterior
//!   mean of its transitions;
//! - every policy file equals what the exporter writes now from the shipped model and context
//!   (JSON, Rust, text, LaTeX), and parses (JSON and text through csp-runtime);
//! - the real `csp-export` binary writes the same files from a shipped context.
//!
//! "Equals": identical text, except that numbers may differ in their last digits (relative
//! 1e-6): candle picks its matrix kernels by CPU, so another machine may generate weights that
//! differ in the last bits. A changed format, formula, option or model changes far more.
//!
//! Refresh (after retraining, or a deliberate format change), one command:
//! `tools/refresh-shipped.sh RUN_DIR` (copies RUN_DIR's model, re-exports) or
//! `tools/refresh-shipped.sh` (re-exports the shipped model); both run this test with
//! `CSP_UPDATE_SHIPPED` set.

mod common;

use common::{binary, root};
use csp::shipped;
use csp_export::tasks::{self, TaskExport};
use csp_runtime::Policy;
use std::path::PathBuf;
use std::sync::OnceLock;

/// The exports computed now from the shipped model and contexts (after a refresh when
/// `CSP_UPDATE_SHIPPED` asks for one), computed once for all tests of this file.
fn current() -> &'static [TaskExport] {
    static EXPORTS: OnceLock<Vec<TaskExport>> = OnceLock::new();
    EXPORTS.get_or_init(|| {
        if let Some(v) = std::env::var_os("CSP_UPDATE_SHIPPED") {
            let run = (v != "1").then(|| PathBuf::from(v));
            let written = shipped::refresh(run.as_deref()).expect("refreshing the shipped files");
            eprintln!("refreshed {} shipped files:", written.len());
            for p in written {
                eprintln!("  {}", p.display());
            }
        }
        let model = shipped::load_model().expect("the shipped model loads");
        shipped::export_from_shipped_contexts(&model).expect("the shipped contexts export")
    })
}

const REFRESH: &str = "if the change is intended, refresh with tools/refresh-shipped.sh";

#[test]
fn the_shipped_model_loads_with_its_contexts() {
    let model = shipped::load_model().unwrap();
    assert_eq!(model.family(), "cartpole-fl-ood");
    assert_eq!((model.obs_dim(), model.action_dim()), (4, 1));
    assert_eq!(model.test_tasks().len(), 10);
    let size = std::fs::metadata(shipped::model_dir().join("model.safetensors"))
        .unwrap()
        .len();
    assert!(size < 2 << 20, "the shipped model is {size} bytes");
    for k in 0..10 {
        let path = shipped::policies_dir().join(format!("{}.ctx.json", tasks::file_stem(k)));
        let ctx = csp_train::ContextFile::load(&path).unwrap();
        assert_eq!(
            ctx.task.as_ref(),
            Some(&model.test_tasks()[k]),
            "{}",
            path.display()
        );
        assert_eq!(ctx.run, shipped::MODEL_FROM_POLICIES);
        let z = ctx.z.clone().expect("shipped contexts carry z");
        let inferred = model.posterior_mean(&ctx.transitions).unwrap();
        let err = z
            .iter()
            .zip(&inferred)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            err < 1e-5,
            "{}: z {z:?}, but the model infers {inferred:?} from its transitions; {REFRESH}",
            path.display()
        );
    }
}

#[test]
fn the_shipped_policies_are_what_the_exporter_writes_now() {
    let exports = current();
    assert_eq!(exports.len(), 10);
    let dir = shipped::policies_dir();
    let mut expected = Vec::new();
    let mut inexact = Vec::new();
    for e in exports {
        for (name, want) in &e.files {
            expected.push(name.clone());
            let path = dir.join(name);
            let have = std::fs::read_to_string(&path)
                .unwrap_or_else(|err| panic!("{}: {err}; {REFRESH}", path.display()));
            if have != *want {
                if let Err(why) = same_up_to_rounding(&have, want) {
                    panic!("{} is stale: {why}; {REFRESH}", path.display());
                }
                inexact.push(name.clone());
            }
        }
        let json = &e
            .files
            .iter()
            .find(|(n, _)| n.ends_with(".json") && !n.ends_with(".ctx.json"));
        Policy::from_json(&json.unwrap().1).unwrap();
        let txt = &e.files.iter().find(|(n, _)| n.ends_with(".txt")).unwrap().1;
        Policy::parse(txt).unwrap().compile::<f32>().unwrap();
    }
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("test-task-"))
        .collect();
    on_disk.sort();
    expected.sort();
    assert_eq!(on_disk, expected, "files in {}; {REFRESH}", dir.display());
    if !inexact.is_empty() {
        eprintln!("equal up to the last digits of numbers (another CPU's kernels?): {inexact:?}");
    }
}

#[test]
fn the_csp_export_binary_writes_the_same_files() {
    let exe = binary("csp-export");
    let e = &current()[3];
    let ctx = shipped::policies_dir().join(format!("{}.ctx.json", tasks::file_stem(3)));
    let out = tempfile::tempdir().unwrap();
    for (format, _) in tasks::FORMATS {
        let file = out.path().join(format!("p.{}", format.extension()));
        let status = std::process::Command::new(&exe)
            .arg("--task")
            .arg(&ctx)
            .arg("-o")
            .arg(&file)
            .current_dir(root())
            .status()
            .unwrap();
        assert!(status.success());
        let want = &e
            .files
            .iter()
            .find(|(n, _)| n.ends_with(&format!("{}.{}", tasks::file_stem(3), format.extension())))
            .unwrap()
            .1;
        assert_eq!(&std::fs::read_to_string(&file).unwrap(), want, "{format:?}");
    }
}

/// `Ok` when `a` and `b` are the same text up to numbers that agree to a relative 1e-6 (or
/// 1e-6 absolute below 1); else the first difference.
fn same_up_to_rounding(a: &str, b: &str) -> Result<(), String> {
    let (ta, tb) = (tokens(a), tokens(b));
    for (i, (x, y)) in ta.iter().zip(&tb).enumerate() {
        let same = match (x, y) {
            (Token::Number(p, _), Token::Number(q, _)) => {
                (p - q).abs() <= 1e-6 * p.abs().max(q.abs()).max(1.0)
            }
            (Token::Text(s), Token::Text(t)) => s == t,
            _ => false,
        };
        if !same {
            return Err(format!(
                "token {i}: `{}` on disk, `{}` now",
                x.text(),
                y.text()
            ));
        }
    }
    if ta.len() != tb.len() {
        return Err(format!("{} tokens on disk, {} now", ta.len(), tb.len()));
    }
    Ok(())
}

#[derive(Debug)]
enum Token {
    Number(f64, String),
    Text(String),
}

impl Token {
    fn text(&self) -> &str {
        match self {
            Token::Number(_, s) | Token::Text(s) => s,
        }
    }
}

/// Numbers (`12`, `0.5`, `1.5e-7`, not the digits of a name like `x0` or `task-03`) and the
/// text between them.
fn tokens(s: &str) -> Vec<Token> {
    let c: Vec<char> = s.chars().collect();
    let mut out = Vec::new();
    let mut text = String::new();
    let mut i = 0;
    while i < c.len() {
        let name_char = |ch: char| ch.is_alphanumeric() || ch == '_' || ch == '.';
        let starts_number = c[i].is_ascii_digit()
            && match i.checked_sub(1).map(|k| c[k]) {
                None => true,
                Some(p) if name_char(p) => false,
                // `task-03` is a name; `[-1.5` and ` -2` are numbers (the sign stays text).
                Some('-') => !(i >= 2 && c[i - 2].is_alphanumeric()),
                Some(_) => true,
            };
        if !starts_number {
            text.push(c[i]);
            i += 1;
            continue;
        }
        let start = i;
        while i < c.len() && c[i].is_ascii_digit() {
            i += 1;
        }
        if i + 1 < c.len() && c[i] == '.' && c[i + 1].is_ascii_digit() {
            i += 1;
            while i < c.len() && c[i].is_ascii_digit() {
                i += 1;
            }
        }
        if i < c.len() && matches!(c[i], 'e' | 'E') {
            let mut j = i + 1;
            if j < c.len() && matches!(c[j], '+' | '-') {
                j += 1;
            }
            if j < c.len() && c[j].is_ascii_digit() {
                i = j;
                while i < c.len() && c[i].is_ascii_digit() {
                    i += 1;
                }
            }
        }
        if !text.is_empty() {
            out.push(Token::Text(std::mem::take(&mut text)));
        }
        let lit: String = c[start..i].iter().collect();
        out.push(Token::Number(lit.parse().unwrap_or(f64::NAN), lit));
    }
    if !text.is_empty() {
        out.push(Token::Text(text));
    }
    out
}

#[test]
fn numbers_compare_up_to_rounding_and_names_do_not() {
    assert!(same_up_to_rounding("a = 1.2345678*x0 - 3e-8", "a = 1.2345679*x0 - 4e-8").is_ok());
    assert!(same_up_to_rounding("f0 = 1.25*x0", "f0 = 1.26*x0").is_err());
    assert!(same_up_to_rounding("f0 = 1.25*x0", "f0 = 1.25*x1").is_err());
    assert!(same_up_to_rounding("test-task-03 mul(x)", "test-task-04 mul(x)").is_err());
    assert!(same_up_to_rounding("sin(x)", "cos(x)").is_err());
    assert!(same_up_to_rounding("1.5", "1.5 ").is_err());
}

/// Every model committed to the repository (the shipped cart-pole model and the context study's
/// selected models under `results/models/`) carries the digest of its tensors in its metadata,
/// and its tensors match it: a model whose bytes were damaged fails to load instead of
/// exporting another formula. A model without the digest (saved before models carried one) is
/// re-saved with it, tensors and other metadata unchanged, when `CSP_RESAVE_MODELS=1` is set.
#[test]
fn every_committed_model_carries_its_tensor_digest() {
    use csp_train::nets::params::{HostTensors, TENSOR_DIGEST_KEY};
    let mut models = Vec::new();
    for dir in ["examples/models", "results/models"] {
        for entry in std::fs::read_dir(root().join(dir)).unwrap() {
            let path = entry.unwrap().path().join("model.safetensors");
            if path.is_file() {
                models.push(path);
            }
        }
    }
    assert!(models.len() >= 3, "found only {models:?}");
    for path in models {
        let bytes = std::fs::read(&path).unwrap();
        let len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + len]).unwrap();
        if !header["__metadata__"][TENSOR_DIGEST_KEY].is_string()
            && std::env::var_os("CSP_RESAVE_MODELS").is_some()
        {
            let (tensors, meta) = HostTensors::load(&path).unwrap();
            tensors.save(&path, &meta).unwrap();
            eprintln!("re-saved {} with its tensor digest", path.display());
            return every_committed_model_carries_its_tensor_digest();
        }
        assert!(
            header["__metadata__"][TENSOR_DIGEST_KEY].is_string(),
            "{} has no `{TENSOR_DIGEST_KEY}` in its metadata (CSP_RESAVE_MODELS=1 adds it)",
            path.display()
        );
        HostTensors::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
    }
}

/// `tools/context_table.py`, which prints the docs' context tables, reads the studies committed
/// beside the models in `results/models/`: a shipped model's row shows its own - far as its
/// JSON holds it, for the protocol's context (`ablation.json`) and a longer one
/// (`ablation-prior8.json`, the variant `<variant> prior8`).
#[test]
fn the_context_table_reads_the_committed_studies() {
    let out = std::process::Command::new("python3")
        .args(["tools/context_table.py", "results/models"])
        .current_dir(root())
        .output()
        .expect("running python3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = root().join("results/models/lunarlander-params-lowkl-5x-seed1");
    for (file, variant) in [
        ("ablation.json", "lowkl-5x"),
        ("ablation-prior8.json", "lowkl-5x prior8"),
    ] {
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap();
        let gap = &a["own_minus_far"];
        let shown = format!(
            "| {:+.1} ± {:.1} |",
            gap["mean"].as_f64().unwrap(),
            gap["se"].as_f64().unwrap()
        );
        let start = format!("| lunarlander-params, seed1 | {variant} |");
        let row = stdout
            .lines()
            .find(|l| l.starts_with(&start))
            .unwrap_or_else(|| panic!("no row `{start}` in\n{stdout}"));
        assert!(row.contains(&shown), "{row} lacks {shown}");
    }
}
