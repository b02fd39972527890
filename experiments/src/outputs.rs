//! The output folder of a study: every file is written through one
//! [`Outputs`], which writes it atomically and keeps its name, so that the
//! summary's `files` lists what was written, in order. The studies state
//! their cells ([`crate::shard::Cells`]), their rows and their figures; the
//! writing is here.

use crate::plot::{write_figure, Panel};
use crate::table::Csv;
use crate::{write_atomic, CliError};
use std::path::Path;

/// The files written so far into `dir`.
#[derive(Debug)]
pub struct Outputs<'a> {
    dir: &'a Path,
    files: Vec<String>,
}

impl<'a> Outputs<'a> {
    /// Nothing written yet into `dir` (which exists).
    pub fn new(dir: &'a Path) -> Outputs<'a> {
        Outputs {
            dir,
            files: Vec::new(),
        }
    }
    /// `dir/name` with these bytes, atomically.
    pub fn file(&mut self, name: &str, bytes: &[u8]) -> Result<(), CliError> {
        write_atomic(&self.dir.join(name), bytes)?;
        self.add(name);
        Ok(())
    }
    /// A table as `dir/name`.
    pub fn csv(&mut self, name: &str, csv: &Csv) -> Result<(), CliError> {
        self.file(name, csv.text().as_bytes())
    }
    /// A figure as `dir/stem.png` and `dir/stem.svg`.
    pub fn figure(
        &mut self,
        stem: &str,
        panels: &[Panel],
        width: u32,
        height: u32,
    ) -> Result<(), CliError> {
        write_figure(&self.dir.join(stem), panels, width, height)?;
        self.add(&format!("{stem}.png"));
        self.add(&format!("{stem}.svg"));
        Ok(())
    }
    /// Lists a file written otherwise (the summary, written last, with
    /// this list in it).
    pub fn add(&mut self, name: &str) {
        self.files.push(name.to_string());
    }
    /// The names written, in order.
    pub fn files(&self) -> &[String] {
        &self.files
    }
    /// The names written, in order.
    pub fn into_files(self) -> Vec<String> {
        self.files
    }
}
