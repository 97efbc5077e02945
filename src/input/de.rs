//! serde plumbing: a `Deserializer` over a parsed [`toml::Value`] whose error type keeps
//! what serde knows (the unknown key and the allowed ones, the missing key, the value
//! of the wrong type), so messages are built from data, not from serde's error text.
//! Used with `serde_path_to_error`, which supplies the dotted key path.

use std::fmt;

use serde::de::{self, value::MapDeserializer, value::SeqDeserializer, IntoDeserializer, Unexpected, Visitor};
use serde::Deserialize;
use toml::Value;

use crate::control::ControllerSpec;
use crate::error::{InputError, InputErrorKind};

/// The value a wrong-type error found, as a TOML value (arrays and tables empty: only
/// their type is known).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Found(pub Value);

impl Found {
    fn of(u: Unexpected) -> Self {
        Found(match u {
            Unexpected::Bool(b) => Value::Boolean(b),
            Unexpected::Signed(i) => Value::Integer(i),
            Unexpected::Unsigned(i) => i64::try_from(i).map(Value::Integer).unwrap_or(Value::Float(i as f64)),
            Unexpected::Float(x) => Value::Float(x),
            Unexpected::Str(s) => Value::String(s.to_string()),
            Unexpected::Map => Value::Table(Default::default()),
            _ => Value::Array(Vec::new()),
        })
    }

    /// True when `v` is a value this error could have been raised on.
    pub(crate) fn matches(&self, v: &Value) -> bool {
        match (&self.0, v) {
            (Value::Array(_), Value::Array(_)) | (Value::Table(_), Value::Table(_)) => true,
            (a, b) => a == b,
        }
    }
}

impl fmt::Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.0 {
            Value::String(s) => write!(f, "a string ({s:?})"),
            Value::Integer(i) => write!(f, "an integer ({i})"),
            Value::Float(x) => write!(f, "a float ({x})"),
            Value::Boolean(b) => write!(f, "a boolean ({b})"),
            Value::Datetime(d) => write!(f, "a datetime ({d})"),
            Value::Array(a) if a.is_empty() => write!(f, "an array"),
            Value::Array(a) => write!(f, "an array of {} elements", a.len()),
            Value::Table(_) => write!(f, "a table"),
        }
    }
}

/// serde's errors, kept as data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum DeError {
    /// `key` is not a field; `allowed` are.
    #[error("unknown key; allowed keys: {}", allowed.join(", "))]
    UnknownKey { key: String, allowed: &'static [&'static str] },
    /// `value` is not one of `allowed` (an enum / kind).
    #[error("`{value}` is not allowed; one of: {}", allowed.join(", "))]
    UnknownVariant { value: String, allowed: &'static [&'static str] },
    /// A required field is absent.
    #[error("missing required key")]
    Missing { key: &'static str },
    /// `found` where `expected` (in words, see [`expected_words`]) belongs.
    #[error("expected {expected}, found {found}")]
    WrongType { found: Found, expected: String },
    /// Anything else.
    #[error("{0}")]
    Custom(String),
}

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
        let found = Found(Value::Array(vec![Value::Boolean(false); len]));
        DeError::WrongType { found, expected: expected_words(&exp.to_string()) }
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
        e if e.ends_with(" elements in sequence") => format!("an array of {}", e.trim_end_matches(" in sequence")),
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
                found: Found(other.clone()),
                expected: format!("a string, one of: {}", variants.join(", ")),
            }),
        }
    }

    /// A table only: serde would also read an array as a struct, field by field.
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, DeError> {
        match self.0 {
            Value::Array(_) => Err(DeError::WrongType { found: Found(self.0.clone()), expected: "a table".into() }),
            _ => self.deserialize_any(visitor),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(self, _name: &'static str, visitor: V) -> Result<V::Value, DeError> {
        visitor.visit_newtype_struct(self)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf unit
        unit_struct seq tuple tuple_struct map identifier ignored_any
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
            Seg::Key(k) if s.is_empty() => s.push_str(k),
            Seg::Key(k) => s.push_str(&format!(".{k}")),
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

/// The keys of a struct type or the variants of an enum type, as serde knows them: what
/// `deny_unknown_fields` / an unknown variant reports for a probe value. No key is
/// written twice.
pub(crate) fn names_of<T: serde::de::DeserializeOwned>() -> &'static [&'static str] {
    let probe =
        [Value::Table([("\0".to_string(), Value::Boolean(true))].into_iter().collect()), Value::String("\0".into())];
    probe
        .iter()
        .find_map(|p| match from_value::<T>(p) {
            Err((_, DeError::UnknownKey { allowed, .. } | DeError::UnknownVariant { allowed, .. })) => Some(allowed),
            _ => None,
        })
        .unwrap_or(&[])
}

// ---------------------------------------------------------------------------------
// Failures -> InputError (key dotted from the root; file and line are filled in by
// `locate::Blame`).

fn at_path(path: &[Seg], kind: InputErrorKind, message: impl Into<String>) -> InputError {
    InputError { key: Some(dotted(path)).filter(|k| !k.is_empty()), ..InputError::file("", message).with_kind(kind) }
}

fn get<'a>(root: &'a Value, path: &[Seg]) -> Option<&'a Value> {
    path.iter().try_fold(root, |v, seg| match (seg, v) {
        (Seg::Key(k), Value::Table(t)) => t.get(k),
        (Seg::Index(i), Value::Array(a)) => a.get(*i),
        _ => None,
    })
}

/// Paths (relative to `v`) of every value in `v` satisfying `pick`, in key order.
fn find_all(v: &Value, pick: &dyn Fn(&Value) -> bool) -> Vec<Vec<Seg>> {
    let children: Vec<(Seg, &Value)> = match v {
        Value::Table(t) => t.iter().map(|(k, x)| (Seg::Key(k.clone()), x)).collect(),
        Value::Array(a) => a.iter().enumerate().map(|(i, x)| (Seg::Index(i), x)).collect(),
        _ => Vec::new(),
    };
    let below = children
        .into_iter()
        .flat_map(|(seg, x)| find_all(x, pick).into_iter().map(move |p| [std::slice::from_ref(&seg), &p[..]].concat()));
    pick(v).then(Vec::new).into_iter().chain(below).collect()
}

/// A deserialisation failure at `path` as an InputError. `ctrl` is the path of the
/// controller table: serde reads a controller (an internally tagged enum) through a
/// buffer, so its errors arrive at `ctrl` and are located here, in the table itself.
pub(crate) fn de_failure(root: &Value, path: Vec<Seg>, e: DeError, ctrl: &[Seg]) -> InputError {
    use InputErrorKind::*;
    let Some(Value::Table(table)) = get(root, ctrl).filter(|_| path.starts_with(ctrl)) else {
        return generic(path, e);
    };
    let (kinds, table) = (ControllerSpec::KINDS.join(", "), Value::Table(table.clone()));
    let kind = table.get("kind").and_then(Value::as_str).unwrap_or("?");
    let at = |rel: &[Seg], k, msg: String| at_path(&[ctrl, rel].concat(), k, msg);
    let (rel, key) = (&path[ctrl.len()..], |k: &str| [Seg::Key(k.into())]);
    match e {
        DeError::UnknownVariant { value, .. } if rel == key("kind") => {
            at_path(&path, BadValue, format!("unknown controller kind `{value}`; known kinds: {kinds}"))
        }
        DeError::WrongType { found, .. } if rel == key("kind") => {
            at_path(&path, WrongType, format!("expected a string, found {found}; known kinds: {kinds}"))
        }
        DeError::Missing { key: "kind" } if rel.is_empty() => {
            at(&key("kind"), MissingKey, format!("missing required key: the controller kind, one of {kinds}"))
        }
        DeError::Missing { key: k } if rel.is_empty() => {
            at(&key(k), MissingKey, format!("missing required key for controller kind `{kind}`"))
        }
        DeError::UnknownKey { key: k, allowed } if rel.is_empty() => {
            // The table holding `k`, preferring one whose other keys are all allowed.
            let ok = |x: &String| *x == k || x == "kind" || allowed.contains(&x.as_str());
            let holds = find_all(&table, &|v| v.as_table().is_some_and(|t| t.contains_key(&k)));
            let fits = find_all(&table, &|v| v.as_table().is_some_and(|t| t.keys().all(ok)));
            let mut rel = holds.iter().find(|h| fits.contains(h)).or(holds.first()).cloned().unwrap_or_default();
            rel.push(Seg::Key(k.clone()));
            let allowed = if allowed.is_empty() { "none".to_string() } else { allowed.join(", ") };
            at(&rel, UnknownKey, format!("unknown key `{k}` for kind `{kind}`, allowed: {allowed}"))
        }
        DeError::WrongType { found, expected } if rel.is_empty() => {
            let msg = format!("expected {expected}, found {found}");
            match &find_all(&table, &|v| found.matches(v))[..] {
                [one] => at(one, WrongType, msg),
                hits => {
                    let keys: Vec<String> = hits.iter().map(|h| dotted(h)).collect();
                    at_path(&path, WrongType, format!("{msg} (at one of: {}) for kind `{kind}`", keys.join(", ")))
                }
            }
        }
        e => generic(path, e),
    }
}

fn generic(mut path: Vec<Seg>, e: DeError) -> InputError {
    let kind = match &e {
        DeError::UnknownKey { .. } => InputErrorKind::UnknownKey,
        DeError::Missing { key } => {
            path.push(Seg::Key(key.to_string()));
            InputErrorKind::MissingKey
        }
        DeError::WrongType { .. } => InputErrorKind::WrongType,
        DeError::UnknownVariant { .. } | DeError::Custom(_) => InputErrorKind::BadValue,
    };
    at_path(&path, kind, e.to_string())
}

/// Every float in the table must be finite (`nan`, `inf` are valid TOML, not valid input).
/// An array is named as a whole (`sim.window`).
pub(crate) fn finite(v: &Value, here: &mut Vec<Seg>) -> Result<(), InputError> {
    match v {
        Value::Float(x) if !x.is_finite() => {
            let msg = format!("must be a finite number; nan and inf are not allowed (got {x})");
            Err(at_path(here, InputErrorKind::OutOfRange, msg))
        }
        Value::Table(t) => t.iter().try_for_each(|(k, x)| {
            here.push(Seg::Key(k.clone()));
            finite(x, here)?;
            here.pop();
            Ok(())
        }),
        Value::Array(a) => a.iter().try_for_each(|x| finite(x, here)),
        _ => Ok(()),
    }
}
