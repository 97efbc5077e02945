//! The `--set KEY=VALUE` language, applied to the parsed table before deserialising:
//! KEY is a dotted path (`friction.bit.mu_s`, `operation.steps[1].wob` or
//! `operation.steps.1.wob`); VALUE a TOML value or a bare word. Missing tables on the way
//! are created; an index must name an existing array element.

use toml::{Table, Value};

use super::de::{dotted, Found, Seg};
use super::SET_ORIGIN;
use crate::error::{InputError, InputErrorKind};

/// `a.b[0].c` or `a.b.0.c` -> segments.
pub(crate) fn parse_key_path(key: &str) -> Result<Vec<Seg>, String> {
    let bad = || format!("`{key}` is not a dotted key (e.g. friction.bit.mu_s or operation.steps[0].wob)");
    if key.is_empty() {
        return Err("empty KEY before `=`".into());
    }
    let mut segs = Vec::new();
    for part in key.split('.') {
        let part = part.trim();
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        match name {
            "" if segs.is_empty() || rest.is_empty() => return Err(bad()),
            "" => {}
            n if !n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') => return Err(bad()),
            n if !segs.is_empty() && n.chars().all(|c| c.is_ascii_digit()) => {
                segs.push(Seg::Index(n.parse().map_err(|_| bad())?))
            }
            n => segs.push(Seg::Key(n.to_string())),
        }
        while let Some(r) = rest.strip_prefix('[') {
            let (idx, after) = r.split_once(']').ok_or_else(bad)?;
            segs.push(Seg::Index(idx.trim().parse().map_err(|_| bad())?));
            rest = after;
        }
        if !rest.is_empty() {
            return Err(bad());
        }
    }
    Ok(segs)
}

/// Applies one `KEY=VALUE` to the parsed table; returns the normalised dotted key.
pub(crate) fn apply_override(root: &mut Table, arg: &str) -> Result<String, InputError> {
    let (key, value) = parse_override(arg)?;
    let err = |m| InputError::key(SET_ORIGIN, key.as_str(), m).with_kind(InputErrorKind::Override);
    let segs = parse_key_path(&key).map_err(err)?;
    let mut cur = Value::Table(std::mem::take(root));
    let res = set_in(&mut cur, &segs, value, &mut Vec::new());
    if let Value::Table(t) = cur {
        *root = t;
    }
    res.map_err(err).map(|()| key.clone())
}

fn set_in(cur: &mut Value, segs: &[Seg], value: Value, done: &mut Vec<Seg>) -> Result<(), String> {
    let Some((seg, rest)) = segs.split_first() else {
        *cur = value;
        return Ok(());
    };
    let here = if done.is_empty() { "the scenario".to_string() } else { format!("`{}`", dotted(done)) };
    done.push(seg.clone());
    let child = match (seg, cur) {
        (Seg::Key(k), Value::Table(t)) => {
            if let (false, Some(Seg::Index(i))) = (t.contains_key(k), rest.first()) {
                let at = dotted(done);
                return Err(format!("index {i}: `{at}` does not exist (--set can index only an existing array)"));
            }
            t.entry(k.clone()).or_insert_with(|| Value::Table(Table::new()))
        }
        (Seg::Index(i), Value::Array(a)) => {
            let n = a.len();
            a.get_mut(*i).ok_or_else(|| format!("index {i} out of range: {here} has {n} elements"))?
        }
        (Seg::Key(_), other) => return Err(format!("{here} is {}, not a table", Found(other.clone()))),
        (Seg::Index(_), other) => return Err(format!("{here} is {}, not an array", Found(other.clone()))),
    };
    set_in(child, rest, value, done)
}

/// Splits `--set` arguments into (scenario overrides, controller overrides): those whose
/// key starts with `controller.` go to the second list. Use it with `--controller FILE`:
/// the controller overrides then apply to the file's controller
/// ([`load_controller_with`](super::load_controller_with)), not to the scenario's inline one.
pub fn split_controller_overrides(overrides: &[String]) -> (Vec<String>, Vec<String>) {
    overrides.iter().cloned().partition(|o| !o.trim_start().starts_with("controller."))
}

/// Parses one `--set` argument `KEY=VALUE` into (dotted key, TOML value). VALUE is a
/// TOML value (number, bool, array, inline table, quoted string); an unquoted word that
/// is not a number is taken as a string (`sim.solver=fixed-step`).
pub fn parse_override(arg: &str) -> Result<(String, Value), InputError> {
    let err = |key: Option<&str>, message: String| InputError {
        key: key.map(str::to_string),
        kind: InputErrorKind::Override,
        ..InputError::file(SET_ORIGIN, message)
    };
    let Some((k, v)) = arg.split_once('=') else {
        return Err(err(None, format!("`{arg}`: expected KEY=VALUE (e.g. friction.bit.mu_s=0.7)")));
    };
    let (key, v) = (k.trim(), v.trim());
    if key.is_empty() {
        return Err(err(None, format!("`{arg}`: empty KEY before `=` (expected KEY=VALUE)")));
    }
    let key = dotted(&parse_key_path(key).map_err(|m| err(Some(key), m))?);
    if v.is_empty() {
        return Err(err(Some(&key), "missing VALUE after `=`".into()));
    }
    if let Ok(mut t) = toml::from_str::<Table>(&format!("v = {v}")) {
        if let (1, Some(value)) = (t.len(), t.remove("v")) {
            return Ok((key, value));
        }
    }
    let numeric_looking = v.starts_with(|c: char| c.is_ascii_digit() || c == '+' || c == '-' || c == '.');
    let structured = v.starts_with(['[', '{', '"', '\'']);
    let word = v.chars().all(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | '.' | '+' | '/' | ':'));
    if !numeric_looking && !structured && word {
        return Ok((key, Value::String(v.to_string())));
    }
    let msg = format!("`{v}` is not a valid value: use a number, true/false, [a, b], a quoted string or a bare word");
    Err(err(Some(&key), msg))
}
