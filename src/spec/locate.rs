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
    /// How many leading segments of the path are written in the text.
    pub found: usize,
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
        return Place { line: None, found: 0 };
    };
    let mut node = Node::Table(doc.as_table());
    let mut line = None;
    for (depth, seg) in path.iter().enumerate() {
        let found = match (node, seg) {
            (Node::Table(t), Seg::Key(k)) => {
                t.get_key_value(k).map(|(key, item)| (node_of_item(item), item_header(item).or_else(|| key.span())))
            }
            (Node::Tables(a), Seg::Index(i)) => a.get(*i).map(|t| (Node::Table(t), t.span())),
            (Node::Array(a), Seg::Index(i)) => a.get(*i).map(|v| (node_of_value(v), v.span())),
            _ => None,
        };
        let Some((next, span)) = found else {
            return Place { line, found: depth };
        };
        if let Some(s) = span {
            line = Some(line_of(text, s.start));
        }
        node = next;
    }
    Place { line, found: path.len() }
}

/// The span of a table's `[header]`, for items that are standard tables.
fn item_header(item: &Item) -> Option<std::ops::Range<usize>> {
    match item {
        Item::Table(t) if !t.is_implicit() => t.span(),
        _ => None,
    }
}

/// Fills in the file and line of an error whose `key` is relative to the source's root.
/// An error is blamed on `--set` when its key is one an override wrote (or under one),
/// or when the first part of its key missing from the text was created by an override
/// (the unknown table `plantx` of `--set plantx.J_r=1`, a key missing from a table that
/// only `--set` wrote). `set_prefix` is prepended to the key of an error blamed on
/// `--set` (`controller` for a controller file).
pub(crate) struct Blame<'a> {
    pub file: &'a str,
    pub text: Option<&'a str>,
    pub set_paths: &'a [String],
    pub set_prefix: &'a str,
}

impl Blame<'_> {
    pub(crate) fn apply(&self, mut e: InputError) -> InputError {
        let key = e.key.clone().unwrap_or_default();
        let segs = parse_key_path(&key).unwrap_or_default();
        let place = match self.text {
            Some(text) if !segs.is_empty() => place(text, &segs),
            _ => Place { line: None, found: 0 },
        };
        let from_set = !segs.is_empty()
            && self.set_paths.iter().filter_map(|p| parse_key_path(p).ok()).any(|p| {
                segs.starts_with(&p)
                    || (self.text.is_some() && place.found < segs.len() && p.starts_with(&segs[..=place.found]))
            });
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn place_finds_keys_tables_array_elements_and_inline_tables() {
        let text = "name = \"x\"\n[sim]\nduration = 1 # c\n[sensors]\nbit_speed = { delay = 0.1, noise_std = 2 }\n\
                    [[operation.steps]]\nat = 1\n[[operation.steps]]\nat = 2\n[friction.bit]\nmu_s = 0.8\n";
        let at = |k: &str| place(text, &parse_key_path(k).unwrap());
        assert_eq!(at("name"), Place { line: Some(1), found: 1 });
        assert_eq!(at("sim.duration"), Place { line: Some(3), found: 2 });
        assert_eq!(at("sim.window"), Place { line: Some(2), found: 1 });
        assert_eq!(at("sensors.bit_speed.noise_std"), Place { line: Some(5), found: 3 });
        assert_eq!(at("operation.steps[1].at"), Place { line: Some(9), found: 4 });
        assert_eq!(at("operation.steps[0].wob"), Place { line: Some(6), found: 3 });
        assert_eq!(at("friction.bit.mu_s"), Place { line: Some(11), found: 3 });
        assert_eq!(at("plant.J_r"), Place { line: None, found: 0 });
    }
}
