//! The frame of a cell study: spec → cells → rows → outputs. A study
//! states its spec's kind, how it reads a spec, its cells
//! ([`Cells`]: how many, and the rows of each, a serde row type) and how its
//! rows become its outputs ([`Study::render`]: CSV row types, figures,
//! REPORT.md, summary.json, through [`crate::outputs::Outputs`]); [`run`]
//! does the rest for every study alike: the output folder (locked, marked
//! COMPLETE only when whole), the cells with a progress bar, a shard's part
//! (`--shard I/N`, written as shard.json) and the merge of the shards'
//! rows (`--merge`), which renders exactly as the single run does.

use crate::shard::{merge_rows, part, run_cells, write_shard, Cells};
use crate::{CliError, OutputDir};
use std::path::{Path, PathBuf};

/// A study made of independent cells, which `reproduce` runs from a spec
/// whose top-level table is [`Study::KIND`].
pub trait Study: Cells + Sized {
    /// The spec's top-level table (`[channel_study]`, …), which also names
    /// the kind in shard files.
    const KIND: &'static str;
    /// What [`Study::render`] returns (what it wrote as summary.json), for
    /// the caller to print.
    type Summary;
    /// The study of a spec, read and checked before any work is done.
    fn from_spec(text: &str) -> Result<Self, CliError>;
    /// Writes the outputs of every cell's rows, in cell order, into `dir`
    /// (`text`: the spec, kept with them).
    fn render(
        &self,
        text: &str,
        rows: Vec<Self::Row>,
        dir: &Path,
    ) -> Result<Self::Summary, CliError>;
}

/// Where a study's rows come from.
#[derive(Debug, Clone, Copy)]
pub enum Source<'a> {
    /// Its cells, all of them or part I of N (a shard).
    Run(Option<(usize, usize)>),
    /// The shard folders of an earlier sharded run.
    Merge(&'a [PathBuf]),
}

/// Runs the study of the spec `text` into the output folder `out`: its
/// rows from `source`, then its outputs. Returns its summary, or `None`
/// when this run was one shard (whose folder then holds shard.json).
pub fn run<S: Study>(
    text: &str,
    out: &Path,
    source: Source,
    quiet: bool,
) -> Result<Option<S::Summary>, CliError> {
    let study = S::from_spec(text)?;
    let dir = OutputDir::begin(out, "--out")?;
    let rows = match source {
        Source::Merge(dirs) => merge_rows(dirs, S::KIND, text, study.count())?,
        Source::Run(shard) => {
            let part = part(study.count(), shard);
            if part.is_empty() {
                return Err(CliError::input(match shard {
                    Some((i, n)) => format!(
                        "--shard {i}/{n}: this part of {} cells is empty; use at most {} shards",
                        study.count(),
                        study.count()
                    ),
                    None => "the spec has no cells to run".to_string(),
                }));
            }
            let rows = run_cells(&study, &part, quiet, S::KIND)?;
            if let Some(sh) = shard {
                write_shard(dir.path(), S::KIND, text, sh, rows)?;
                dir.finish()?;
                return Ok(None);
            }
            rows.into_iter().flat_map(|(_, r)| r).collect()
        }
    };
    let summary = study.render(text, rows, dir.path())?;
    dir.finish()?;
    Ok(Some(summary))
}
