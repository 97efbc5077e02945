//! serde plumbing: a `Deserializer` over a parsed [`toml::Value`] whose error type keeps
//! what serde knows (the unknown key and the allowed ones, the missing key, the value
//! of the wrong type), so messages are built from data, not from serde's error text.
//! Used with `serde_path_to_error`, which supplies the dotted key path.

use std::fmt;

use serde::de::{self, value::MapDeserializer, value::SeqDeserializer, IntoDeserializer, Unexpected, Visitor};
use serde::Deserialize;
use toml::Value;

/// The value a wrong-type error found.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Found {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Array(Option<usize>),
    Table,
    Other(String),
}

impl Found {
    fn of(u: Unexpected) -> Self {
        match u {
            Unexpected::Bool(b) => Found::Bool(b),
            Unexpected::Signed(i) => Found::Int(i),
            Unexpected::Unsigned(i) => i64::try_from(i).map(Found::Int).unwrap_or(Found::Other(i.to_string())),
            Unexpected::Float(x) => Found::Float(x),
            Unexpected::Str(s) => Found::Str(s.to_string()),
            Unexpected::Seq => Found::Array(None),
            Unexpected::Map => Found::Table,
            other => Found::Other(other.to_string()),
        }
    }

    /// True when `v` is a value this error could have been raised on.
    pub(crate) fn matches(&self, v: &Value) -> bool {
        match (self, v) {
            (Found::Bool(a), Value::Boolean(b)) => a == b,
            (Found::Int(a), Value::Integer(b)) => a == b,
            (Found::Float(a), Value::Float(b)) => a == b,
            (Found::Str(a), Value::String(b)) => a == b,
            (Found::Array(n), Value::Array(a)) => n.is_none_or(|n| n == a.len()),
            (Found::Table, Value::Table(_)) => true,
            _ => false,
        }
    }
}

impl fmt::Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Found::Bool(b) => write!(f, "a boolean ({b})"),
            Found::Int(i) => write!(f, "an integer ({i})"),
            Found::Float(x) => write!(f, "a float ({x})"),
            Found::Str(s) => write!(f, "a string ({s:?})"),
            Found::Array(None) => write!(f, "an array"),
            Found::Array(Some(n)) => write!(f, "an array of {n} elements"),
            Found::Table => write!(f, "a table"),
            Found::Other(s) => write!(f, "{s}"),
        }
    }
}

/// serde's errors, kept as data.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum DeError {
    /// `key` is not a field; `allowed` are.
    UnknownKey { key: String, allowed: &'static [&'static str] },
    /// `value` is not one of `allowed` (an enum / kind).
    UnknownVariant { value: String, allowed: &'static [&'static str] },
    /// A required field is absent.
    Missing { key: &'static str },
    /// `found` where `expected` (in words, see [`expected_words`]) belongs.
    WrongType { found: Found, expected: String },
    /// Anything else.
    Custom(String),
}

impl fmt::Display for DeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeError::UnknownKey { allowed, .. } => write!(f, "unknown key; allowed keys: {}", allowed.join(", ")),
            DeError::UnknownVariant { value, allowed } => {
                write!(f, "`{value}` is not allowed; one of: {}", allowed.join(", "))
            }
            DeError::Missing { .. } => write!(f, "missing required key"),
            DeError::WrongType { found, expected } => write!(f, "expected {expected}, found {found}"),
            DeError::Custom(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for DeError {}

impl de::Error for DeError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        DeError::Custom(msg.to_string())
    }
    fn invalid_type(unexp: Unexpected, exp: &dyn de::Expected) -> Self {
        DeError::WrongType { found: Found::of(unexp), expected: expected_words(&exp.to_string()) }
    }
    fn invalid_value(unexp: Unexpected, exp: &dyn de::Expected) -> Self {
        Self::invalid_type(unexp, exp)
    }
    fn invalid_length(len: usize, exp: &dyn de::Expected) -> Self {
        DeError::WrongType { found: Found::Array(Some(len)), expected: expected_words(&exp.to_string()) }
    }
    fn unknown_variant(variant: &str, expected: &'static [&'static str]) -> Self {
        DeError::UnknownVariant { value: variant.to_string(), allowed: expected }
    }
    fn unknown_field(field: &str, expected: &'static [&'static str]) -> Self {
        DeError::UnknownKey { key: field.to_string(), allowed: expected }
    }
    fn missing_field(field: &'static str) -> Self {
        DeError::Missing { key: field }
    }
}

/// serde's "expected" phrases in the words of the file format.
fn expected_words(exp: &str) -> String {
    match exp {
        "f64" | "f32" => "a number".into(),
        "u64" | "u32" | "u16" | "u8" | "usize" => "an integer >= 0".into(),
        "i64" | "i32" | "i16" | "i8" | "isize" => "an integer".into(),
        "a sequence" => "an array".into(),
        e if e.starts_with("a tuple of size ") => format!("an array of {} elements", &e[16..]),
        e if e.starts_with("struct ") || e.contains("map") || e.contains("tagged enum") => "a table".into(),
        e => e.to_string(),
    }
}

/// A borrowing `Deserializer` over a TOML value.
#[derive(Clone, Copy)]
pub(crate) struct ValueDe<'a>(pub &'a Value);

impl<'de> IntoDeserializer<'de, DeError> for ValueDe<'de> {
    type Deserializer = Self;
    fn into_deserializer(self) -> Self {
        self
    }
}

impl<'de> de::Deserializer<'de> for ValueDe<'de> {
    type Error = DeError;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, DeError> {
        match self.0 {
            Value::String(s) => visitor.visit_borrowed_str(s),
            Value::Integer(i) => visitor.visit_i64(*i),
            Value::Float(x) => visitor.visit_f64(*x),
            Value::Boolean(b) => visitor.visit_bool(*b),
            Value::Datetime(d) => visitor.visit_string(d.to_string()),
            Value::Array(a) => {
                let mut seq = SeqDeserializer::new(a.iter().map(ValueDe));
                let out = visitor.visit_seq(&mut seq)?;
                seq.end()?;
                Ok(out)
            }
            Value::Table(t) => {
                let mut map = MapDeserializer::new(t.iter().map(|(k, v)| (k.as_str(), ValueDe(v))));
                let out = visitor.visit_map(&mut map)?;
                map.end()?;
                Ok(out)
            }
        }
    }

    /// A present key is `Some`; absent keys never reach the deserializer.
    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, DeError> {
        visitor.visit_some(self)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, DeError> {
        match self.0 {
            Value::String(s) => visitor.visit_enum(s.as_str().into_deserializer()),
            other => Err(DeError::WrongType {
                found: found_of(other),
                expected: format!("a string, one of: {}", variants.join(", ")),
            }),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(self, _name: &'static str, visitor: V) -> Result<V::Value, DeError> {
        visitor.visit_newtype_struct(self)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf unit
        unit_struct seq tuple tuple_struct map struct identifier ignored_any
    }
}

/// The [`Found`] description of a value.
pub(crate) fn found_of(v: &Value) -> Found {
    match v {
        Value::String(s) => Found::Str(s.clone()),
        Value::Integer(i) => Found::Int(*i),
        Value::Float(x) => Found::Float(*x),
        Value::Boolean(b) => Found::Bool(*b),
        Value::Datetime(d) => Found::Other(format!("a datetime ({d})")),
        Value::Array(a) => Found::Array(Some(a.len())),
        Value::Table(_) => Found::Table,
    }
}

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Seg {
    Key(String),
    Index(usize),
}

/// Dotted form of a path: `operation.steps[1].wob`.
pub(crate) fn dotted(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Deserializes `T` from `v`; on error, the path (from `serde_path_to_error`) and the error.
pub(crate) fn from_value<'a, T: Deserialize<'a>>(v: &'a Value) -> Result<T, (Vec<Seg>, DeError)> {
    serde_path_to_error::deserialize(ValueDe(v)).map_err(|e| {
        let path = e
            .path()
            .iter()
            .filter_map(|s| match s {
                serde_path_to_error::Segment::Seq { index } => Some(Seg::Index(*index)),
                serde_path_to_error::Segment::Map { key } => Some(Seg::Key(key.clone())),
                _ => None,
            })
            .collect();
        (path, e.into_inner())
    })
}

/// The field names of a struct type and the variant names of an enum type, as serde
/// knows them (read by a probe deserializer: no key is written twice).
pub(crate) fn names_of<'de, T: Deserialize<'de>>() -> &'static [&'static str] {
    #[derive(Debug)]
    struct Names(&'static [&'static str]);
    impl fmt::Display for Names {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("probe")
        }
    }
    impl std::error::Error for Names {}
    impl de::Error for Names {
        fn custom<M: fmt::Display>(_: M) -> Self {
            Names(&[])
        }
    }
    struct Probe;
    impl<'de> de::Deserializer<'de> for Probe {
        type Error = Names;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Names> {
            Err(Names(&[]))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Names> {
            Err(Names(fields))
        }
        fn deserialize_enum<V: Visitor<'de>>(
            self,
            _: &'static str,
            variants: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Names> {
            Err(Names(variants))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf option unit
            unit_struct newtype_struct seq tuple tuple_struct map identifier ignored_any
        }
    }
    match T::deserialize(Probe) {
        Err(Names(n)) => n,
        Ok(_) => &[],
    }
}
