//! Sweeps split into disjoint parts (`--shard I/N`) and merged back
//! (`--merge DIR…`), for experiments whose work is a list of independent
//! cells: each cell is computed from the spec alone (its own seeds), so a
//! merge of the parts is the single run, byte for byte.

use crate::CliError;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// An experiment made of independent cells.
pub trait Cells: Sync {
    type Row: Serialize + DeserializeOwned + Send + Clone;
    /// Number of cells.
    fn count(&self) -> usize;
    /// The rows of cell j.
    fn run(&self, j: usize) -> Result<Vec<Self::Row>, CliError>;
}

/// Parses `I/N` with 1 ≤ I ≤ N.
pub fn parse_shard(text: &str) -> Result<(usize, usize), CliError> {
    let bad = || CliError::input(format!("--shard {text}: give I/N with 1 ≤ I ≤ N, e.g. 2/8"));
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The cells of part i of n: cell j goes to part j mod n + 1.
pub fn part(count: usize, shard: Option<(usize, usize)>) -> Vec<usize> {
    match shard {
        None => (0..count).collect(),
        Some((i, n)) => (0..count).filter(|j| j % n == i - 1).collect(),
    }
}

/// One cell's rows in a shard file.
#[derive(Serialize, Deserialize)]
#[serde(bound = "R: Serialize + DeserializeOwned")]
struct CellRows<R> {
    cell: usize,
    rows: Vec<R>,
}

/// What a shard writes (`shard.json`).
#[derive(Serialize, Deserialize)]
#[serde(bound = "R: Serialize + DeserializeOwned")]
struct ShardFile<R> {
    kind: String,
    /// The toolkit version that computed the rows.
    version: String,
    spec: String,
    index: usize,
    count: usize,
    cells: Vec<CellRows<R>>,
}

/// Rows by cell index.
pub type CellResults<R> = Vec<(usize, Vec<R>)>;

/// Runs the given cells in order, with a progress bar.
pub fn run_cells<C: Cells>(
    c: &C,
    cells: &[usize],
    quiet: bool,
    what: &str,
) -> Result<CellResults<C::Row>, CliError> {
    let bar = crate::progress_bar(cells.len() as u64, quiet, what);
    let mut out = Vec::with_capacity(cells.len());
    for &j in cells {
        out.push((j, c.run(j)?));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

/// Writes one shard's rows into `dir` (shard.json; the caller completes
/// the folder).
pub fn write_shard<R: Serialize + DeserializeOwned>(
    dir: &Path,
    kind: &str,
    spec: &str,
    (index, count): (usize, usize),
    cells: Vec<(usize, Vec<R>)>,
) -> Result<(), CliError> {
    // JSON has no NaN or infinity (serde_json writes null, which does not
    // read back as a number): refuse such a row now, with its cell, rather
    // than at the merge.
    for (cell, rows) in &cells {
        let text = serde_json::to_string(rows).map_err(CliError::internal)?;
        if serde_json::from_str::<Vec<R>>(&text).is_err() {
            return Err(CliError::input(format!(
                "--shard: cell {cell} holds a non-finite number, which a shard file cannot carry; run this spec unsharded"
            )));
        }
    }
    let file = ShardFile {
        kind: kind.into(),
        version: voi::VERSION.into(),
        spec: spec.into(),
        index,
        count,
        cells: cells
            .into_iter()
            .map(|(cell, rows)| CellRows { cell, rows })
            .collect(),
    };
    crate::write_json(&dir.join("shard.json"), &file)
}

/// The spec text and kind recorded in a shard folder.
pub fn shard_spec(dir: &Path) -> Result<(String, String), CliError> {
    let v: serde_json::Value = read_json(dir)?;
    match (v["kind"].as_str(), v["spec"].as_str()) {
        (Some(k), Some(s)) => Ok((k.to_string(), s.to_string())),
        _ => Err(CliError::input(format!(
            "--merge {}: shard.json has no kind or spec",
            dir.display()
        ))),
    }
}

fn read_json<T: DeserializeOwned>(dir: &Path) -> Result<T, CliError> {
    if !dir.join("COMPLETE").is_file() {
        return Err(CliError::input(format!(
            "--merge {}: not a complete shard output (no COMPLETE marker)",
            dir.display()
        )));
    }
    let path = dir.join("shard.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        CliError::input(format!(
            "--merge {}: {e} (run `reproduce --shard I/N` to make one)",
            path.display()
        ))
    })?;
    serde_json::from_str(&text)
        .map_err(|e| CliError::input(format!("--merge {}: {e}", path.display())))
}

/// Reads the shards of one sweep and returns every cell's rows in cell
/// order, after checking that they are all the parts of the same spec,
/// each once.
pub fn merge_rows<R: Serialize + DeserializeOwned>(
    dirs: &[PathBuf],
    kind: &str,
    spec: &str,
    count: usize,
) -> Result<Vec<R>, CliError> {
    let mut cells: Vec<Option<Vec<R>>> = (0..count).map(|_| None).collect();
    let mut parts: Option<usize> = None;
    let mut seen = Vec::new();
    for d in dirs {
        let f: ShardFile<R> = read_json(d)?;
        if f.kind != kind || f.spec != spec || parts.is_some_and(|n| n != f.count) {
            return Err(CliError::input(format!(
                "--merge {}: a shard of a different sweep (spec or shard count differ)",
                d.display()
            )));
        }
        if f.version != voi::VERSION {
            return Err(CliError::input(format!(
                "--merge {}: computed by version {}, this is {}; merge with the version that ran the shards",
                d.display(),
                f.version,
                voi::VERSION
            )));
        }
        if f.index == 0 || f.index > f.count {
            return Err(CliError::input(format!(
                "--merge {}: shard {}/{} is not a part of {} (1 ≤ I ≤ N)",
                d.display(),
                f.index,
                f.count,
                f.count
            )));
        }
        let mut held: Vec<usize> = f.cells.iter().map(|c| c.cell).collect();
        held.sort_unstable();
        if held != part(count, Some((f.index, f.count))) {
            return Err(CliError::input(format!(
                "--merge {}: shard {}/{} does not hold exactly its part's cells",
                d.display(),
                f.index,
                f.count
            )));
        }
        parts = Some(f.count);
        if seen.contains(&f.index) {
            return Err(CliError::input(format!(
                "--merge {}: shard {}/{} given twice",
                d.display(),
                f.index,
                f.count
            )));
        }
        seen.push(f.index);
        for c in f.cells {
            if c.cell >= count {
                return Err(CliError::input(format!(
                    "--merge {}: cell {} is outside the spec's {} cells",
                    d.display(),
                    c.cell,
                    count
                )));
            }
            // Each part's cells are disjoint (checked above), so no cell is
            // set twice.
            cells[c.cell] = Some(c.rows);
        }
    }
    let n = parts.unwrap_or(0);
    let missing: Vec<usize> = (1..=n).filter(|i| !seen.contains(i)).collect();
    if !missing.is_empty() {
        return Err(CliError::input(format!(
            "--merge: shards {missing:?} of {n} are missing"
        )));
    }
    let mut rows = Vec::new();
    for (j, c) in cells.into_iter().enumerate() {
        rows.extend(c.ok_or_else(|| CliError::input(format!("--merge: no shard holds cell {j}")))?);
    }
    Ok(rows)
}
