//! Helpers shared by the integration tests of the binaries.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh, empty folder for one test (`suite` and `name` keep parallel
/// tests apart).
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("voi-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `reproduce ARGS --quiet`.
pub fn reproduce(args: &[&OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reproduce"))
        .args(args)
        .arg("--quiet")
        .output()
        .unwrap()
}

/// The command succeeded (its stderr otherwise).
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "status {:?}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The PNG decodes, is at least `w` × `h`, and something is drawn on it: a
/// fair share (2 %) of its pixels is not white.
pub fn assert_drawn(path: &Path, w: u32, h: u32) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()))
        .to_rgb8();
    assert!(
        img.width() >= w && img.height() >= h,
        "{}: {}x{}",
        path.display(),
        img.width(),
        img.height()
    );
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(
        inked * 50 > (img.width() * img.height()) as usize,
        "{} is nearly blank",
        path.display()
    );
}
