//! Faults in a run's checkpoints: a damaged or truncated file in the newest checkpoint makes
//! `resume` continue from the newest intact one, and what a killed checkpoint write leaves
//! behind is removed when a run starts or resumes.

use csp_train::config::{ConfigOverrides, Setting, family_defaults};
use csp_train::nets::params::HostTensors;
use csp_train::run::trainer::Trainer;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A tiny cart-pole run of two iterations (checkpoints `ckpt-000001` and `ckpt-000002`),
/// trained once for every test of this file, which copies it before damaging anything.
fn trained() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, run) = RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let c = family_defaults("cartpole-fl-ood", Setting::Cpu)
            .unwrap()
            .shrunk_for_tests();
        let mut t = Trainer::create(c, &run).unwrap();
        t.progress = false;
        t.verbose = false;
        t.run().unwrap();
        (dir, run)
    });
    run
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}

/// A copy of the trained run in a new temporary directory.
fn copy_of_run() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    copy_dir(trained(), &run);
    (dir, run)
}

fn ckpt(run: &Path, n: usize) -> PathBuf {
    run.join(format!("checkpoints/ckpt-{n:06}"))
}

fn truncate(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..bytes.len() / 2]).unwrap();
}

/// Flips one bit in the last byte of the file: for a safetensors file, a tensor byte, the
/// header intact.
fn flip_last_bit(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap();
    *bytes.last_mut().unwrap() ^= 0x10;
    std::fs::write(path, &bytes).unwrap();
}

/// A file of a checkpoint and what is done to it.
type Damage = (&'static str, fn(&Path));

fn resume(run: &Path) -> anyhow::Result<Trainer> {
    Trainer::resume(run, &ConfigOverrides::default())
}

#[test]
fn resume_falls_back_to_the_newest_intact_checkpoint_for_each_kind_of_damaged_file() {
    let (_keep, run) = copy_of_run();
    let intact = resume(&run).unwrap();
    assert_eq!(
        intact.iteration(),
        2,
        "the undamaged run resumes at its newest"
    );
    let (at_one, _) = HostTensors::load(&ckpt(&run, 1).join("model.safetensors")).unwrap();
    let cases: [Damage; 6] = [
        ("state.json", truncate),
        ("replay.safetensors", truncate),
        ("replay.safetensors", flip_last_bit),
        ("optim.safetensors", flip_last_bit),
        ("model.safetensors", truncate),
        ("model.safetensors", flip_last_bit),
    ];
    for (file, damage) in cases {
        let (_keep, run) = copy_of_run();
        damage(&ckpt(&run, 2).join(file));
        let t = resume(&run).unwrap_or_else(|e| panic!("{file}: {e:#}"));
        assert_eq!(
            t.iteration(),
            1,
            "{file}: resumed from the older checkpoint"
        );
        assert!(
            t.learner.ps.to_host("").unwrap() == at_one,
            "{file}: the weights are not those of ckpt-000001"
        );
    }
    // A missing file, and a LATEST that names a checkpoint that is gone, fall back too.
    let (_keep, run) = copy_of_run();
    std::fs::remove_file(ckpt(&run, 2).join("state.json")).unwrap();
    assert_eq!(resume(&run).unwrap().iteration(), 1);
    let (_keep, run) = copy_of_run();
    std::fs::remove_dir_all(ckpt(&run, 2)).unwrap();
    assert_eq!(resume(&run).unwrap().iteration(), 1);
}

#[test]
fn resume_with_no_intact_checkpoint_names_each_fault() {
    let (_keep, run) = copy_of_run();
    flip_last_bit(&ckpt(&run, 2).join("model.safetensors"));
    truncate(&ckpt(&run, 1).join("state.json"));
    let err = format!("{:#}", resume(&run).unwrap_err());
    assert!(err.contains("no checkpoint can be resumed from"), "{err}");
    assert!(
        err.contains("ckpt-000002/model.safetensors: damaged file"),
        "{err}"
    );
    assert!(err.contains("ckpt-000001/state.json"), "{err}");
}

#[test]
fn a_damaged_model_file_is_an_error_naming_it_when_loaded_for_export() {
    let (_keep, run) = copy_of_run();
    let file = ckpt(&run, 2).join("model.safetensors");
    flip_last_bit(&file);
    let err = format!(
        "{:#}",
        csp_train::CspModel::load(&file, &candle_core::Device::Cpu).unwrap_err()
    );
    assert!(
        err.contains(&format!("{}: damaged file", file.display())),
        "{err}"
    );
}

#[test]
fn stale_temporary_checkpoints_are_removed_at_start_and_resume() {
    let stale = |run: &Path| -> [PathBuf; 3] {
        let d = run.join("checkpoints");
        let tmp = d.join(".ckpt-000003.tmp4000000");
        std::fs::create_dir_all(&tmp).unwrap();
        std::fs::write(tmp.join("model.safetensors"), b"half").unwrap();
        let best = d.join(".best-000003.tmp4000000");
        std::fs::create_dir_all(&best).unwrap();
        let latest = d.join(".LATEST.tmp4000000");
        std::fs::write(&latest, b"ckpt-0000").unwrap();
        [tmp, best, latest]
    };
    let (_keep, run) = copy_of_run();
    let left = stale(&run);
    let t = resume(&run).unwrap();
    assert_eq!(t.iteration(), 2);
    for p in &left {
        assert!(!p.exists(), "{} is still there", p.display());
    }
    assert!(ckpt(&run, 1).is_dir() && ckpt(&run, 2).is_dir());

    // A new run in a directory a killed run left before writing its configuration.
    let dir = tempfile::tempdir().unwrap();
    let fresh = dir.path().join("fresh");
    let left = stale(&fresh);
    let c = family_defaults("cartpole-fl-ood", Setting::Cpu)
        .unwrap()
        .shrunk_for_tests();
    Trainer::create(c, &fresh).unwrap();
    for p in &left {
        assert!(!p.exists(), "{} is still there", p.display());
    }
}
