//! Where a key is written: line numbers from the spans `toml_edit` keeps, and the rule
//! that decides whether an error is blamed on the file or on `--set`.
//!
//! The source text is parsed for spans only when an error needs a line, so a sweep that
//! builds many specs from one parsed table pays nothing for it.

use toml_edit::{ImDocument, Item};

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
        let at = line.map(|l| format!("line {l}: ")).unwrap_or_default();
        let msg = format!("{at}invalid TOML: {}", e.message().trim().replace('\n', "; "));
        InputError { line, ..InputError::file(file, msg).with_kind(InputErrorKind::Syntax) }
    })
}

/// Where `path` is written in `text` (parsed with `toml_edit` for its spans): the line
/// of the key, else of its closest enclosing table written in the text; and how many
/// leading segments of the path the text has.
pub(crate) fn place(text: &str, path: &[Seg]) -> (Option<usize>, usize) {
    let Ok(doc) = ImDocument::parse(text) else {
        return (None, 0);
    };
    let (mut item, mut line) = (Item::Table(doc.as_table().clone()), None);
    for (depth, seg) in path.iter().enumerate() {
        let found = match seg {
            Seg::Key(k) => item.as_table_like().and_then(|t| t.get_key_value(k)).map(|(key, it)| {
                let header = it.as_table().filter(|t| !t.is_implicit()).and_then(|t| t.span());
                (it.clone(), header.or_else(|| key.span()))
            }),
            Seg::Index(i) => match &item {
                Item::ArrayOfTables(a) => a.get(*i).map(|t| (Item::Table(t.clone()), t.span())),
                _ => item.as_array().and_then(|a| a.get(*i)).map(|v| (Item::Value(v.clone()), v.span())),
            },
        };
        let Some((next, span)) = found else {
            return (line, depth);
        };
        line = span.map(|s| line_of(text, s.start)).or(line);
        item = next;
    }
    (line, path.len())
}

/// Fills in the file and line of an error whose `key` is relative to the source's root
/// (`file`, `text`). An error is blamed on `--set` when its key is one an override wrote
/// (`set_paths`, or under one), or when the first part of its key missing from the text
/// was created by an override (the unknown table `plantx` of `--set plantx.J_r=1`, a key
/// missing from a table that only `--set` wrote). `set_prefix` is prepended to the key
/// of an error blamed on `--set` (`controller.` for a controller file).
pub(crate) fn blame(
    mut e: InputError,
    (file, text): (&str, &str),
    set_paths: &[String],
    set_prefix: &str,
) -> InputError {
    let key = e.key.clone().unwrap_or_default();
    let segs = parse_key_path(&key).unwrap_or_default();
    let (line, found) = if segs.is_empty() { (None, 0) } else { place(text, &segs) };
    let from_set = !segs.is_empty()
        && set_paths
            .iter()
            .filter_map(|p| parse_key_path(p).ok())
            .any(|p| segs.starts_with(&p) || (found < segs.len() && p.starts_with(&segs[..=found])));
    if from_set {
        (e.file, e.line, e.key) = (SET_ORIGIN.to_string(), None, Some(format!("{set_prefix}{key}")));
    } else {
        e.file = file.to_string();
        e.line = e.line.or(line);
    }
    e
}
