//! CSV tables of the outputs, written by the `csv` crate: a header and
//! rows of already formatted cells, quoted where a cell needs it (a comma,
//! a quote or a line break in it; RFC 4180), `\n` line ends.
//!
//! A table's columns are the fields of a row type ([`Csv::of`]): a struct
//! deriving `Serialize`, one column per field in the struct's order, named
//! as serde names it (`#[serde(rename = …)]` where a column's name is not
//! a Rust name). Its cells:
//!
//! - a number: Rust's shortest round-trip form (`{}`: 0.1, 1e-7 as
//!   0.0000001, 100 for 100.0, NaN, inf);
//! - a bool: `1` or `0` (a column numpy reads as numbers);
//! - a string: as it is; an enum's unit variant: its serde name;
//! - an `Option`: empty when `None`;
//! - a sequence (a `Vec` or an array) of such cells: one column each,
//!   numbered from 1 after the field's name (`x` of length 2: `x1`, `x2`).
//!
//! A nested struct or a map has no place in a row: it is a programming
//! error, which [`Csv::of`] reports by panicking with the field's name.

use serde::ser::{self, Impossible};
use serde::Serialize;
use std::fmt::Display;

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
    /// The table of these rows, its columns the fields of `R` (the module's
    /// rules); without rows, the header of `R::default()`'s fields.
    ///
    /// Panics if `R` is not a struct of cells (a programming error, not an
    /// input's) or if the rows' sequences differ in length.
    pub fn of<R: Serialize + Default>(rows: &[R]) -> Csv {
        let header = match rows.first() {
            Some(r) => row_cells(r).0,
            None => row_cells(&R::default()).0,
        };
        let mut t = Csv {
            header,
            rows: Vec::with_capacity(rows.len()),
        };
        for r in rows {
            let (names, cells) = row_cells(r);
            assert_eq!(names, t.header, "every row of a table has its columns");
            t.rows.push(cells);
        }
        t
    }
    /// Names column `from` `to` instead (a column whose name depends on the
    /// run, e.g. the quantity a table shows). Panics if there is no such
    /// column.
    pub fn rename(mut self, from: &str, to: &str) -> Csv {
        let c = self
            .header
            .iter_mut()
            .find(|h| *h == from)
            .unwrap_or_else(|| panic!("no column {from} to rename"));
        *c = to.to_string();
        self
    }
    /// The column names.
    pub fn header(&self) -> &[String] {
        &self.header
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

/// The column names and cells of one row.
fn row_cells<R: Serialize>(row: &R) -> (Vec<String>, Vec<String>) {
    match row.serialize(Ser(Place::Row)) {
        Ok(Value::Row(names, cells)) => (names, cells),
        Ok(_) => unreachable!("a row serialises as a struct or fails"),
        Err(e) => panic!("a CSV row: {e}"),
    }
}

/// What a row's serialisation went wrong on.
#[derive(Debug)]
struct Error(String);

impl Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

impl ser::Error for Error {
    fn custom<T: Display>(msg: T) -> Error {
        Error(msg.to_string())
    }
}

fn not_a(what: &str) -> Error {
    Error(format!("{what} is not a cell (see voi_experiments::table)"))
}

/// Where a value stands: the row itself (a struct), a field's value (a
/// cell or a sequence of cells) or a sequence's element (a cell).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Place {
    Row,
    Field,
    Element,
}

/// What a value gives: one cell, a sequence's cells, or a row's columns.
enum Value {
    One(String),
    Many(Vec<String>),
    Row(Vec<String>, Vec<String>),
}

/// The serialiser of the rows, their fields and their sequences' elements.
#[derive(Clone, Copy)]
struct Ser(Place);

impl Ser {
    /// A cell's text, where a cell may stand.
    fn cell(self, text: impl Display) -> Result<Value, Error> {
        match self.0 {
            Place::Row => Err(Error("a row must be a struct".into())),
            _ => Ok(Value::One(text.to_string())),
        }
    }
}

/// The columns of a row so far.
#[derive(Default)]
struct RowCells {
    names: Vec<String>,
    cells: Vec<String>,
}

impl ser::SerializeStruct for RowCells {
    type Ok = Value;
    type Error = Error;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), Error> {
        match value
            .serialize(Ser(Place::Field))
            .map_err(|e| Error(format!("field {key}: {e}")))?
        {
            Value::One(c) => {
                self.names.push(key.to_string());
                self.cells.push(c);
            }
            Value::Many(cs) => {
                for (i, c) in cs.into_iter().enumerate() {
                    self.names.push(format!("{key}{}", i + 1));
                    self.cells.push(c);
                }
            }
            Value::Row(..) => unreachable!("a field is not a row"),
        }
        Ok(())
    }
    fn end(self) -> Result<Value, Error> {
        Ok(Value::Row(self.names, self.cells))
    }
}

/// The cells of a sequence field.
struct SeqCells(Vec<String>);

impl ser::SerializeSeq for SeqCells {
    type Ok = Value;
    type Error = Error;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), Error> {
        match value.serialize(Ser(Place::Element))? {
            Value::One(c) => self.0.push(c),
            _ => unreachable!("an element is one cell or fails"),
        }
        Ok(())
    }
    fn end(self) -> Result<Value, Error> {
        Ok(Value::Many(self.0))
    }
}

impl ser::SerializeTuple for SeqCells {
    type Ok = Value;
    type Error = Error;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), Error> {
        ser::SerializeSeq::serialize_element(self, value)
    }
    fn end(self) -> Result<Value, Error> {
        ser::SerializeSeq::end(self)
    }
}

/// Scalars whose cell is their `Display`.
macro_rules! displayed {
    ($($f:ident($t:ty)),*) => {$(
        fn $f(self, v: $t) -> Result<Value, Error> {
            self.cell(v)
        }
    )*};
}

impl ser::Serializer for Ser {
    type Ok = Value;
    type Error = Error;
    type SerializeSeq = SeqCells;
    type SerializeTuple = SeqCells;
    type SerializeTupleStruct = Impossible<Value, Error>;
    type SerializeTupleVariant = Impossible<Value, Error>;
    type SerializeMap = Impossible<Value, Error>;
    type SerializeStruct = RowCells;
    type SerializeStructVariant = Impossible<Value, Error>;
    fn serialize_bool(self, v: bool) -> Result<Value, Error> {
        self.cell(u8::from(v))
    }
    displayed!(
        serialize_i8(i8),
        serialize_i16(i16),
        serialize_i32(i32),
        serialize_i64(i64),
        serialize_u8(u8),
        serialize_u16(u16),
        serialize_u32(u32),
        serialize_u64(u64),
        serialize_f32(f32),
        serialize_f64(f64),
        serialize_char(char),
        serialize_str(&str)
    );
    fn serialize_bytes(self, _: &[u8]) -> Result<Value, Error> {
        Err(not_a("bytes"))
    }
    fn serialize_none(self) -> Result<Value, Error> {
        self.cell("")
    }
    fn serialize_some<T: ?Sized + Serialize>(self, value: &T) -> Result<Value, Error> {
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<Value, Error> {
        self.cell("")
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<Value, Error> {
        self.cell("")
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> Result<Value, Error> {
        self.cell(variant)
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<Value, Error> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Value, Error> {
        Err(not_a("an enum's variant with data"))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<SeqCells, Error> {
        match self.0 {
            Place::Field => Ok(SeqCells(Vec::with_capacity(len.unwrap_or(0)))),
            Place::Row => Err(Error("a row must be a struct".into())),
            Place::Element => Err(not_a("a sequence in a sequence")),
        }
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqCells, Error> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, Error> {
        Err(not_a("a tuple struct"))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(not_a("an enum's variant with data"))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Error> {
        Err(not_a("a map"))
    }
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<RowCells, Error> {
        match self.0 {
            Place::Row => Ok(RowCells::default()),
            _ => Err(not_a(&format!("a nested struct ({name})"))),
        }
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(not_a("an enum's variant with data"))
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

    #[derive(Serialize, Default)]
    struct Row {
        policy: String,
        #[serde(rename = "total cost")]
        total: f64,
        sent: bool,
        gap: Option<f64>,
        x: Vec<f64>,
        n: usize,
    }

    #[test]
    fn a_row_types_fields_are_the_columns() {
        let rows = [
            Row {
                policy: "voip".into(),
                total: 0.1,
                sent: true,
                gap: None,
                x: vec![1e-7, 100.0],
                n: 3,
            },
            Row {
                policy: "a, b".into(),
                total: f64::NAN,
                sent: false,
                gap: Some(-2.5),
                x: vec![f64::INFINITY, 0.5],
                n: 0,
            },
        ];
        let t = Csv::of(&rows);
        // The cells as the positional rows wrote them: Display, bool as 0/1.
        let mut by_hand = Csv::new(&["policy", "total cost", "sent", "gap", "x1", "x2", "n"]);
        for r in &rows {
            by_hand.push(vec![
                r.policy.clone(),
                r.total.to_string(),
                (r.sent as u8).to_string(),
                r.gap.map(|g| g.to_string()).unwrap_or_default(),
                r.x[0].to_string(),
                r.x[1].to_string(),
                r.n.to_string(),
            ]);
        }
        assert_eq!(t.text(), by_hand.text());
        assert_eq!(
            t.text(),
            "policy,total cost,sent,gap,x1,x2,n\nvoip,0.1,1,,0.0000001,100,3\n\"a, b\",NaN,0,-2.5,inf,0.5,0\n"
        );
        assert_eq!(
            t.rename("total cost", "cost").header()[1],
            "cost",
            "a renamed column"
        );
    }

    #[test]
    fn no_rows_give_the_header_of_the_default_row() {
        #[derive(Serialize, Default)]
        struct R {
            a: f64,
            b: Option<String>,
        }
        assert_eq!(Csv::of::<R>(&[]).text(), "a,b\n");
    }

    #[test]
    #[should_panic(expected = "field inner: a nested struct")]
    fn a_nested_struct_is_not_a_cell() {
        #[derive(Serialize, Default)]
        struct Inner {
            v: f64,
        }
        #[derive(Serialize, Default)]
        struct R {
            inner: Inner,
        }
        let _ = Csv::of(&[R::default()]);
    }

    #[test]
    #[should_panic(expected = "every row of a table has its columns")]
    fn sequences_of_unequal_length_are_refused() {
        #[derive(Serialize, Default)]
        struct R {
            x: Vec<f64>,
        }
        let _ = Csv::of(&[R { x: vec![1.0] }, R { x: vec![1.0, 2.0] }]);
    }
}
