//! `--out` never deletes what the toolkit did not write: it writes only
//! into a folder that is absent, empty or a previous result of the toolkit
//! (a `COMPLETE` marker listing every file, and nothing else in it);
//! anything else is refused with one line, exit 2, and left as it was.
//! Symbolic links are resolved before the lock is taken; the current
//! folder is refused.

use crate::common::scratch;
use std::path::Path;
use std::process::{Command, Output};

fn dp_solve(out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dp_solve"))
        .args(["--theta", "0.1", "--grid", "17", "--quiet", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

/// Exit 2, one line on stderr naming `what`, nothing on stdout.
fn assert_refused(o: &Output, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert_eq!(err.trim_end().lines().count(), 1, "stderr: {err}");
    assert!(err.starts_with("error: --out "), "{err}");
    assert!(err.contains(what), "{err}");
}

/// Every file below `dir` with its bytes, sorted by path (folders too).
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(d: &Path, root: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            let meta = std::fs::symlink_metadata(&p).unwrap();
            if meta.is_dir() {
                out.push((format!("{rel}/"), Vec::new()));
                walk(&p, root, out);
            } else if meta.file_type().is_symlink() {
                let target = std::fs::read_link(&p).unwrap();
                out.push((
                    format!("{rel} ->"),
                    target.display().to_string().into_bytes(),
                ));
            } else {
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

#[test]
fn a_folder_of_the_users_is_refused_and_left_as_it_was() {
    let dir = scratch("out", "users");
    let user = dir.join("thesis");
    std::fs::create_dir_all(user.join("figures")).unwrap();
    std::fs::write(user.join("thesis.tex"), b"\\chapter{VoI}").unwrap();
    std::fs::write(user.join("figures/a.png"), b"png").unwrap();
    let before = snapshot(&dir);
    assert_refused(&dp_solve(&user), "not a result of this toolkit");
    // certify and reproduce take the same folder rule.
    let certify = Command::new(env!("CARGO_BIN_EXE_certify"))
        .args([
            "--preset", "paper", "--theta", "1", "--trials", "200", "--quiet", "--out",
        ])
        .arg(&user)
        .output()
        .unwrap();
    assert_refused(&certify, "not a result of this toolkit");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let reproduce = Command::new(env!("CARGO_BIN_EXE_reproduce"))
        .arg("--spec")
        .arg(root.join("specs/quick.toml"))
        .args(["--quiet", "--out"])
        .arg(&user)
        .output()
        .unwrap();
    assert_refused(&reproduce, "not a result of this toolkit");
    assert_eq!(snapshot(&dir), before, "the user's folder changed");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_previous_result_is_replaced_but_not_once_a_file_is_added_to_it() {
    let dir = scratch("out", "previous");
    let out = dir.join("res");
    let first = dp_solve(&out);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    // The marker lists exactly what the run wrote.
    let marker = std::fs::read_to_string(out.join("COMPLETE")).unwrap();
    let listed: Vec<&str> = marker.lines().skip(1).collect();
    let mut written: Vec<String> = snapshot(&out)
        .into_iter()
        .map(|(p, _)| p)
        .filter(|p| p != "COMPLETE")
        .collect();
    written.sort();
    assert_eq!(listed, written);
    // A rerun replaces it (an empty folder is taken as well).
    let again = dp_solve(&out);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let empty = dir.join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert!(dp_solve(&empty).status.success());
    assert!(empty.join("summary.json").is_file());
    // A note of the user's inside it, at any depth, makes it the user's.
    for note in ["notes.txt", "theta_0.1/notes.txt"] {
        std::fs::write(out.join(note), b"mine").unwrap();
        let before = snapshot(&dir);
        assert_refused(
            &dp_solve(&out),
            &format!("it holds {note}, which this toolkit did not write"),
        );
        assert_eq!(snapshot(&dir), before);
        std::fs::remove_file(out.join(note)).unwrap();
    }
    // A marker without the list (as earlier versions wrote it) cannot tell
    // the user's files from the run's.
    std::fs::write(out.join("COMPLETE"), b"").unwrap();
    let before = snapshot(&dir);
    assert_refused(&dp_solve(&out), "does not list the files of a run");
    assert_eq!(snapshot(&dir), before);
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
#[test]
fn a_symbolic_link_is_resolved_before_the_lock_and_the_current_folder_is_refused() {
    let dir = scratch("out", "link");
    let target = dir.join("res");
    let link = dir.join("link");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    // A link to a missing folder is refused, untouched.
    assert_refused(&dp_solve(&link), "a symbolic link to a missing folder");
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(dp_solve(&target).status.success());
    // A run holding the target's lock also holds the link's.
    let lock = voi_experiments::OutLock::take(&dir, "res", &target, "--out").unwrap();
    assert!(lock.held());
    assert_refused(&dp_solve(&link), "another run is writing this folder");
    drop(lock);
    // Through the link the target is replaced; the link stays a link.
    let before = std::fs::read(target.join("summary.json")).unwrap();
    let via = Command::new(env!("CARGO_BIN_EXE_dp_solve"))
        .args(["--theta", "0.2", "--grid", "17", "--quiet", "--out"])
        .arg(&link)
        .output()
        .unwrap();
    assert!(
        via.status.success(),
        "{}",
        String::from_utf8_lossy(&via.stderr)
    );
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    let after = std::fs::read(target.join("summary.json")).unwrap();
    assert_ne!(before, after);
    assert!(target.join("theta_0.2").is_dir() && !target.join("theta_0.1").exists());
    // `--out .` and a folder holding the current one are refused.
    let before = snapshot(&dir);
    for (cwd, out) in [(&target, "."), (&target, ".."), (&target, "theta_0.2/..")] {
        let o = Command::new(env!("CARGO_BIN_EXE_dp_solve"))
            .args(["--theta", "0.1", "--grid", "17", "--quiet", "--out", out])
            .current_dir(cwd)
            .output()
            .unwrap();
        assert_refused(&o, "is the current folder or holds it");
    }
    assert_eq!(snapshot(&dir), before);
    let _ = std::fs::remove_dir_all(&dir);
}
