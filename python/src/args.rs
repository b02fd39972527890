//! Integer and point arguments, refused as Python refuses them: a value
//! that is not an integer is a `TypeError` (with the argument's name, which
//! PyO3 adds), an integer out of the argument's range a `ValueError` that
//! names the argument and the range — never an `OverflowError` of the
//! conversion, whatever the size of the integer.

use crate::run::Failure;
use pyo3::exceptions::{PyOverflowError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::PyInt;

/// A Python integer of any size, kept exactly when it fits an `i128` and
/// otherwise as "beyond" on its side (which no range accepts).
#[derive(Debug, Clone, PartialEq)]
pub enum Int {
    Value(i128),
    Above,
    Below,
    /// Not an integer: the name of its type (a `TypeError` once the
    /// argument's name is known).
    Other(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Int {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Int> {
        // Anything with __index__ (int, numpy integers, bool) is an
        // integer; a float is not, even when it is whole.
        let py = obj.py();
        let Ok(index) = obj.call_method0("__index__") else {
            return Ok(Int::Other(type_name(&obj)));
        };
        let index = index
            .cast_into::<PyInt>()
            .map_err(|_| PyTypeError::new_err("__index__ did not return an int"))?;
        match index.extract::<i128>() {
            Ok(v) => Ok(Int::Value(v)),
            Err(e) if e.is_instance_of::<PyOverflowError>(py) => {
                let negative = index.lt(0)?;
                Ok(if negative { Int::Below } else { Int::Above })
            }
            Err(e) => Err(e),
        }
    }
}

impl Int {
    /// The value when it lies in [lo, hi]; else `ValueError` "`name` =
    /// value: must be `rule`".
    pub fn within<T: TryFrom<i128>>(
        self,
        name: &str,
        lo: i128,
        hi: i128,
        rule: &str,
    ) -> Result<T, Failure> {
        if let Int::Other(ty) = &self {
            return Err(Failure::Type(format!(
                "{name}: expected an integer ({rule}), got {ty}"
            )));
        }
        let shown = match self {
            Int::Value(v) if (lo..=hi).contains(&v) => {
                if let Ok(x) = T::try_from(v) {
                    return Ok(x);
                }
                v.to_string()
            }
            Int::Value(v) => v.to_string(),
            Int::Above => "(an integer above 2^127)".into(),
            Int::Below => "(an integer below -2^127)".into(),
            Int::Other(_) => unreachable!("refused above"),
        };
        Err(Failure::input(format!("{name} = {shown}: must be {rule}")))
    }
    /// A count of steps, stages, trials … in [0, 2^63): the core then
    /// applies its own rule (≥ 1, ≤ horizon, …) with its own message.
    pub fn steps(self, name: &str) -> Result<i64, Failure> {
        self.within(
            name,
            i64::MIN as i128,
            i64::MAX as i128,
            "an integer in [-2^63, 2^63)",
        )
    }
    /// A non-negative `usize`.
    pub fn size(self, name: &str, rule: &str) -> Result<usize, Failure> {
        self.within(name, 0, usize::MAX as i128, rule)
    }
}

/// The bytes of a memory limit: a non-negative integer below 2^64.
pub fn bytes(name: &str, v: Option<Int>, default: u64) -> Result<u64, Failure> {
    match v {
        None => Ok(default),
        Some(v) => v.within(name, 0, u64::MAX as i128, "a number of bytes in [0, 2^64)"),
    }
}

/// The name of an object's type, for messages.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_default()
}

/// A real-number argument, kept as its type's name when it is not one, so
/// that the `TypeError` can name the argument ([`Real::get`]): PyO3 only
/// adds the name as a note, which `str(error)` does not show.
#[derive(Debug, Clone, PartialEq)]
pub enum Real {
    Value(f64),
    /// Not a real number: the name of its type.
    Other(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Real {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Real> {
        // What float() takes without parsing text: a float, an int, a
        // numpy scalar, anything with __float__ or __index__.
        if obj.is_instance_of::<pyo3::types::PyString>() {
            return Ok(Real::Other("str".into()));
        }
        Ok(match obj.extract::<f64>() {
            Ok(v) => Real::Value(v),
            Err(_) => Real::Other(type_name(&obj)),
        })
    }
}

impl Real {
    /// The number, or a `TypeError` "`name`: expected a real number, got
    /// TYPE".
    pub fn get(self, name: &str) -> Result<f64, Failure> {
        match self {
            Real::Value(v) => Ok(v),
            Real::Other(ty) => Err(Failure::Type(format!(
                "{name}: expected a real number, got {ty}"
            ))),
        }
    }
    /// An optional argument's number ([`Real::get`]).
    pub fn opt(v: Option<Real>, name: &str) -> Result<Option<f64>, Failure> {
        v.map(|r| r.get(name)).transpose()
    }
}

/// A boolean argument (True, False or a numpy bool), kept as its type's
/// name when it is not one ([`Flag::get`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Flag {
    Value(bool),
    Other(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Flag {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Flag> {
        Ok(match obj.extract::<bool>() {
            Ok(v) => Flag::Value(v),
            Err(_) => Flag::Other(type_name(&obj)),
        })
    }
}

impl Flag {
    /// The bool, or a `TypeError` "`name`: expected True or False, got
    /// TYPE".
    pub fn get(self, name: &str) -> Result<bool, Failure> {
        match self {
            Flag::Value(v) => Ok(v),
            Flag::Other(ty) => Err(Failure::Type(format!(
                "{name}: expected True or False, got {ty}"
            ))),
        }
    }
}

/// The `system` argument as a `voi.System`, or a `TypeError` that names
/// it and says how to make one.
pub fn system_arg<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, crate::system::System>> {
    match obj.cast::<crate::system::System>() {
        Ok(s) => Ok(s.clone()),
        Err(_) => {
            let ty = type_name(obj);
            let hint = if ty == "str" {
                " (a preset by name is voi.System.preset(NAME))"
            } else {
                ""
            };
            Err(PyTypeError::new_err(format!(
                "system: expected a voi.System, got {ty}{hint}"
            )))
        }
    }
}
