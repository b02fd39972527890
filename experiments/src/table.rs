//! CSV tables of the outputs, written by the `csv` crate: a header and
//! rows of already formatted cells, quoted where a cell needs it (a comma,
//! a quote or a line break in it; RFC 4180), `\n` line ends.

/// A CSV table under construction.
#[derive(Debug, Clone)]
pub struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    /// An empty table with these column names.
    pub fn new<S: AsRef<str>>(header: &[S]) -> Csv {
        Csv {
            header: header.iter().map(|s| s.as_ref().to_string()).collect(),
            rows: Vec::new(),
        }
    }
    /// Appends a row; it must have one cell per column.
    pub fn push(&mut self, row: Vec<String>) {
        assert_eq!(
            row.len(),
            self.header.len(),
            "a CSV row needs one cell per column"
        );
        self.rows.push(row);
    }
    /// The table as CSV text.
    pub fn text(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        // In memory, with rows of the header's width (checked in push):
        // nothing here can fail.
        for r in std::iter::once(&self.header).chain(&self.rows) {
            w.write_record(r).expect("in-memory CSV");
        }
        String::from_utf8(w.into_inner().expect("in-memory CSV")).expect("UTF-8 cells")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_quoted_only_where_they_need_it() {
        let mut t = Csv::new(&["a", "b", "c"]);
        t.push(vec!["1".into(), "x, y".into(), String::new()]);
        t.push(vec!["say \"hi\"".into(), "0.5".into(), "z".into()]);
        assert_eq!(t.text(), "a,b,c\n1,\"x, y\",\n\"say \"\"hi\"\"\",0.5,z\n");
    }
}
