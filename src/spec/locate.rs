//! Where a key is written: line numbers from the spans `toml_edit` keeps, and the rule
//! that decides whether an error is blamed on the file or on `--set`.
//!
//! The source text is parsed for spans only when an error needs a line, so a sweep that
//! builds many specs from one parsed table pays nothing for it.

use toml_edit::{Array, ArrayOfTables, ImDocument, Item, TableLike, Value as EditValue};

use super::de::Seg;
use super::overrides::parse_key_path;
use super::SET_ORIGIN;
use crate::error::{InputError, InputErrorKind};

/// 1-based line of byte `offset` in `text`.
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// Parses scenario or controller text; a syntax error carries the parser's line.
pub(crate) fn parse_table(text: &str, file: &str) -> Result<toml::Table, InputError> {
    text.parse::<toml::Table>().map_err(|e| {
        let line = e.span().map(|s| line_of(text, s.start));
        InputError {
            file: file.to_string(),
            key: None,
            line,
            message: format!(
                "{}invalid TOML: {}",
                line.map(|l| format!("line {l}: ")).unwrap_or_default(),
                e.message().trim().replace('\n', "; ")
            ),
            kind: InputErrorKind::Syntax,
        }
    })
}

/// What the source text says about a key path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Place {
    /// Line of the key, else of its closest enclosing table that is written in the text.
    pub line: Option<usize>,
    /// The whole path is written in the text.
    pub exists: bool,
}

#[derive(Clone, Copy)]
enum Node<'a> {
    Table(&'a dyn TableLike),
    Tables(&'a ArrayOfTables),
    Array(&'a Array),
    Leaf,
}

fn node_of_item(item: &Item) -> Node<'_> {
    match item {
        Item::Table(t) => Node::Table(t),
        Item::ArrayOfTables(a) => Node::Tables(a),
        Item::Value(v) => node_of_value(v),
        Item::None => Node::Leaf,
    }
}

fn node_of_value(v: &EditValue) -> Node<'_> {
    match v {
        EditValue::InlineTable(t) => Node::Table(t),
        EditValue::Array(a) => Node::Array(a),
        _ => Node::Leaf,
    }
}

/// Finds `path` in `text` (parsed with `toml_edit` for its spans).
pub(crate) fn place(text: &str, path: &[Seg]) -> Place {
    let Ok(doc) = ImDocument::parse(text) else {
        return Place { line: None, exists: false };
    };
    let mut node = Node::Table(doc.as_table());
    let mut line = None;
    for seg in path {
        let found = match (node, seg) {
            (Node::Table(t), Seg::Key(k)) => {
                t.get_key_value(k).map(|(key, item)| (node_of_item(item), item_header(item).or_else(|| key.span())))
            }
            (Node::Tables(a), Seg::Index(i)) => a.get(*i).map(|t| (Node::Table(t), t.span())),
            (Node::Array(a), Seg::Index(i)) => a.get(*i).map(|v| (node_of_value(v), v.span())),
            _ => None,
        };
        let Some((next, span)) = found else {
            return Place { line, exists: false };
        };
        if let Some(s) = span {
            line = Some(line_of(text, s.start));
        }
        node = next;
    }
    Place { line, exists: true }
}

/// The span of a table's `[header]`, for items that are standard tables.
fn item_header(item: &Item) -> Option<std::ops::Range<usize>> {
    match item {
        Item::Table(t) if !t.is_implicit() => t.span(),
        _ => None,
    }
}

/// Fills in the file and line of an error whose `key` is relative to the source's root.
/// An error on a key that a `--set` override wrote (or under one) is blamed on `--set`,
/// as is one on a table that exists only because an override created it (the unknown
/// table `plantx` of `--set plantx.J_r=1`). `set_prefix` is prepended to the key of an
/// error blamed on `--set` (`controller` for a controller file).
pub(crate) struct Blame<'a> {
    pub file: &'a str,
    pub text: Option<&'a str>,
    pub set_paths: &'a [String],
    pub set_prefix: &'a str,
}

impl Blame<'_> {
    pub(crate) fn apply(&self, mut e: InputError) -> InputError {
        let key = e.key.clone().unwrap_or_default();
        let under = |p: &String| key == *p || key.starts_with(&format!("{p}.")) || key.starts_with(&format!("{p}["));
        let over = |p: &String| p.starts_with(&format!("{key}.")) || p.starts_with(&format!("{key}["));
        let segs = parse_key_path(&key).unwrap_or_default();
        let place = match (self.text, key.is_empty()) {
            (Some(text), false) => place(text, &segs),
            _ => Place { line: None, exists: false },
        };
        let from_set =
            !key.is_empty() && (self.set_paths.iter().any(under) || (!place.exists && self.set_paths.iter().any(over)));
        if from_set {
            e.file = SET_ORIGIN.to_string();
            e.line = None;
            if !self.set_prefix.is_empty() {
                e.key = Some(format!("{}.{key}", self.set_prefix));
            }
        } else {
            e.file = self.file.to_string();
            if e.line.is_none() {
                e.line = place.line;
            }
        }
        e
    }
}
