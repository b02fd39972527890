//! docs/cluster.md's Slurm recipe, run as written without Slurm
//! (scripts/slurm-recipe-check: every array task, then the merge job; the
//! merged summary.json must be the single run's, byte for byte).

use std::path::Path;
use std::process::Command;

#[test]
fn the_slurm_recipe_of_the_docs_gives_the_single_runs_summary() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let bin = Path::new(env!("CARGO_BIN_EXE_dp_solve")).parent().unwrap();
    let out = Command::new("bash")
        .arg(root.join("scripts/slurm-recipe-check"))
        .arg(bin)
        .output()
        .unwrap();
    let (so, se) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "stdout: {so}\nstderr: {se}");
    assert!(so.contains("byte for byte"), "{so}");
}
