//! A policy file in, the same policy in another format out: `csp-export --policy FILE`.
//!
//! For a policy that exists already (exported earlier, written or edited by hand, in
//! csp-runtime's text or JSON format) there is no network to prune or verify against, so the
//! formulas are printed as they are: the generated Rust and C call the same guarded operators
//! and kernels as csp-runtime and equal its evaluation bit for bit. The observation bounds are the
//! domain the LaTeX printer reads, as for an export, to write `exp` and `log` as the plain
//! functions where their clamp cannot bind.

use crate::interval::Interval;
use crate::print::{Document, Format, PrintOptions};
use crate::stats;
use csp_runtime::Policy;
use csp_runtime::limits::{MAX_JSON_LEN, MAX_TEXT_LEN};
use std::path::Path;

/// Reads a policy file: JSON when its first non-blank character is `{`, else the text format.
/// Errors name the file and, from the parsers, the line and column or JSON path. A file larger
/// than either format's limit is refused before it is read.
pub fn load(path: &Path) -> Result<Policy, String> {
    let shown = path.display();
    let len = std::fs::metadata(path)
        .map_err(|e| format!("{shown}: {e}"))?
        .len();
    let limit = MAX_TEXT_LEN.max(MAX_JSON_LEN);
    if len > limit as u64 {
        return Err(format!(
            "{shown}: {len} bytes, more than any policy file may have ({limit})"
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{shown}: {e}"))?;
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
    if first == Some(&b'{') {
        return Policy::from_json_slice(&bytes).map_err(|e| format!("{shown}: {e}"));
    }
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        format!(
            "{shown}: not UTF-8 text (byte {}) and not JSON",
            e.valid_up_to()
        )
    })?;
    Policy::parse(text).map_err(|e| format!("{shown}: {e}"))
}

/// The document the printers take for `policy`, read from `source`.
pub fn document<'a>(policy: &'a Policy, source: &str) -> Document<'a> {
    let meta = &policy.meta;
    let title = match &meta.family {
        Some(f) => format!("{f}, from {source}"),
        None => format!("policy from {source}"),
    };
    let mut facts = vec![format!(
        "printed from {source} as written: not pruned, simplified or verified against a network"
    )];
    if !meta.task.is_empty() {
        let t: Vec<String> = meta
            .task
            .iter()
            .map(|(k, v)| format!("{k} = {}", crate::print::shortest(*v)))
            .collect();
        facts.push(format!("task: {}", t.join(", ")));
    }
    if let Some(z) = &meta.z {
        let z: Vec<String> = z.iter().map(|v| crate::print::shortest(*v)).collect();
        facts.push(format!("z = [{}]", z.join(", ")));
    }
    for (i, e) in policy.actions.iter().enumerate() {
        let ops = stats::count_ops(e, true).flops();
        facts.push(format!("action {i}: {ops} operations"));
    }
    let domain: Vec<Interval> = meta
        .obs_low
        .iter()
        .zip(&meta.obs_high)
        .map(|(&lo, &hi)| Interval::new(lo, hi))
        .collect();
    let ranges: Vec<String> = meta
        .obs_names
        .iter()
        .zip(&domain)
        .map(|(name, r)| {
            let (lo, hi) = (crate::print::shortest(r.lo), crate::print::shortest(r.hi));
            format!("{name} in [{lo}, {hi}]")
        })
        .collect();
    facts.push(format!("observation bounds: {}", ranges.join(", ")));
    Document {
        policy,
        title,
        facts,
        domain,
    }
}

/// `policy`, read from `source`, printed in `format` with `opts` (a
/// [`PrintOptions`], or `RustOptions` alone): what `csp-export --policy` writes.
pub fn print(
    policy: &Policy,
    source: &str,
    format: Format,
    opts: impl Into<PrintOptions>,
) -> String {
    crate::print::render(
        &document(policy, source),
        format,
        opts,
        &latex_names(policy),
    )
}

/// LaTeX names of the observations: the family's, when the policy names a known family of
/// the same observation size, else `x_{i}`.
pub fn latex_names(policy: &Policy) -> Vec<String> {
    let n = policy.obs_dim();
    let family = policy
        .meta
        .family
        .as_deref()
        .and_then(|f| csp_envs::family(f).ok())
        .map(|f| f.spec().obs_latex.clone())
        .filter(|names| names.len() == n);
    family.unwrap_or_else(|| (0..n).map(|i| format!("x_{{{i}}}")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const TEXT: &str = "version: 1\nfamily: cartpole-fl-ood\nobs x0: x in [-4.8, 4.8]\n\
        obs x1: x_dot\nobs x2: theta in [-0.42, 0.42]\nobs x3: theta_dot\n\
        task length: 0.5\na0 = tanh(2*mul(x2, x3) + sin(x0))\n";

    #[test]
    fn text_and_json_files_load_to_the_same_policy() {
        let dir = tempfile::tempdir().unwrap();
        let from_text = load(&write(dir.path(), "p.txt", TEXT)).unwrap();
        let json = from_text.to_json();
        let from_json = load(&write(dir.path(), "p.anything", &format!("\n {json}"))).unwrap();
        assert_eq!(from_text, from_json);
    }

    #[test]
    fn errors_name_the_file_and_the_place() {
        let dir = tempfile::tempdir().unwrap();
        let bad = write(dir.path(), "bad.txt", "version: 1\na0 = tanh(sinh(x0))\n");
        let e = load(&bad).unwrap_err();
        assert!(
            e.starts_with(&format!("{}: line 2, column 11", bad.display())),
            "{e}"
        );
        assert!(e.contains("sinh"), "{e}");
        let bad = write(
            dir.path(),
            "bad.json",
            "{\"version\": 1, \"observations\": [], \"actions\": [7, {}]}",
        );
        let e = load(&bad).unwrap_err();
        assert!(e.contains("actions[1]"), "{e}");
        let e = load(&dir.path().join("missing.txt")).unwrap_err();
        assert!(e.contains("missing.txt"), "{e}");
        let huge = dir.path().join("huge.txt");
        let file = std::fs::File::create(&huge).unwrap();
        file.set_len(MAX_JSON_LEN as u64 + 1).unwrap();
        let e = load(&huge).unwrap_err();
        assert!(e.contains("more than any policy file may have"), "{e}");
    }

    #[test]
    fn the_document_uses_the_bounds_and_the_family_names() {
        let dir = tempfile::tempdir().unwrap();
        let p = load(&write(dir.path(), "p.txt", TEXT)).unwrap();
        let doc = document(&p, "p.txt");
        assert_eq!(doc.title, "cartpole-fl-ood, from p.txt");
        assert_eq!(doc.domain[0], Interval::new(-4.8, 4.8));
        assert_eq!(
            doc.domain[1],
            Interval::new(f64::NEG_INFINITY, f64::INFINITY)
        );
        assert!(
            doc.facts.iter().any(|f| f == "task: length = 0.5"),
            "{:?}",
            doc.facts
        );
        let cartpole = csp_envs::family("cartpole-fl-ood")
            .unwrap()
            .spec()
            .obs_latex
            .clone();
        assert_eq!(latex_names(&p), cartpole);
        let anonymous = Policy::parse("version: 1\nobs x0:\na0 = tanh(x0)\n").unwrap();
        assert_eq!(latex_names(&anonymous), vec!["x_{0}".to_string()]);
    }
}
