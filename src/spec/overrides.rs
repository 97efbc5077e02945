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
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() && segs.is_empty() {
            return Err(bad());
        }
        if !name.is_empty() {
            if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(bad());
            }
            if name.chars().all(|c| c.is_ascii_digit()) && !segs.is_empty() {
                segs.push(Seg::Index(name.parse().map_err(|_| bad())?));
            } else {
                segs.push(Seg::Key(name.to_string()));
            }
        } else if rest.is_empty() {
            return Err(bad());
        }
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(bad)?;
            let idx: usize = rest[1..close].trim().parse().map_err(|_| bad())?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(bad());
            }
        }
    }
    Ok(segs)
}

/// Applies one `KEY=VALUE` to the parsed table; returns the normalised dotted key.
pub(crate) fn apply_override(root: &mut Table, arg: &str) -> Result<String, InputError> {
    let (key, value) = parse_override(arg)?;
    let segs = parse_key_path(&key)
        .map_err(|m| InputError::key(SET_ORIGIN, key.as_str(), m).with_kind(InputErrorKind::Override))?;
    let mut cur = Value::Table(std::mem::take(root));
    let res = set_in(&mut cur, &segs, value, &mut Vec::new());
    if let Value::Table(t) = cur {
        *root = t;
    }
    res.map_err(|m| InputError::key(SET_ORIGIN, key.as_str(), m).with_kind(InputErrorKind::Override))?;
    Ok(key)
}

fn set_in(cur: &mut Value, segs: &[Seg], value: Value, done: &mut Vec<Seg>) -> Result<(), String> {
    let Some((seg, rest)) = segs.split_first() else {
        *cur = value;
        return Ok(());
    };
    let here = if done.is_empty() { "the scenario".to_string() } else { format!("`{}`", dotted(done)) };
    match (seg, cur) {
        (Seg::Key(k), Value::Table(t)) => {
            if let (false, Some(Seg::Index(i))) = (t.contains_key(k), rest.first()) {
                done.push(seg.clone());
                return Err(format!(
                    "index {i}: `{}` does not exist (--set can index only an existing array)",
                    dotted(done)
                ));
            }
            let child = t.entry(k.clone()).or_insert_with(|| Value::Table(Table::new()));
            done.push(seg.clone());
            set_in(child, rest, value, done)
        }
        (Seg::Index(i), Value::Array(a)) => {
            let n = a.len();
            let child = a.get_mut(*i).ok_or_else(|| format!("index {i} out of range: {here} has {n} elements"))?;
            done.push(seg.clone());
            set_in(child, rest, value, done)
        }
        (Seg::Key(_), other) => Err(format!("{here} is {}, not a table", Found(other.clone()))),
        (Seg::Index(_), other) => Err(format!("{here} is {}, not an array", Found(other.clone()))),
    }
}

/// Splits `--set` arguments into (scenario overrides, controller overrides): those whose
/// key starts with `controller.` go to the second list. Use it with `--controller FILE`:
/// the controller overrides then apply to the file's controller
/// ([`load_controller_with`]), not to the scenario's inline one.
pub fn split_controller_overrides(overrides: &[String]) -> (Vec<String>, Vec<String>) {
    overrides.iter().cloned().partition(|o| !o.trim_start().starts_with("controller."))
}

/// Parses one `--set` argument `KEY=VALUE` into (dotted key, TOML value). VALUE is a
/// TOML value (number, bool, array, inline table, quoted string); an unquoted word that
/// is not a number is taken as a string (`sim.solver=fixed-step`).
pub fn parse_override(arg: &str) -> Result<(String, Value), InputError> {
    parse_value(arg).map_err(|e| e.with_kind(InputErrorKind::Override))
}

fn parse_value(arg: &str) -> Result<(String, Value), InputError> {
    let Some((k, v)) = arg.split_once('=') else {
        return Err(InputError::file(SET_ORIGIN, format!("`{arg}`: expected KEY=VALUE (e.g. friction.bit.mu_s=0.7)")));
    };
    let key = k.trim();
    if key.is_empty() {
        return Err(InputError::file(SET_ORIGIN, format!("`{arg}`: empty KEY before `=` (expected KEY=VALUE)")));
    }
    let segs = parse_key_path(key).map_err(|m| InputError::key(SET_ORIGIN, key, m))?;
    let key = dotted(&segs);
    let v = v.trim();
    if v.is_empty() {
        return Err(InputError::key(SET_ORIGIN, key, "missing VALUE after `=`"));
    }
    match toml::from_str::<Table>(&format!("v = {v}")) {
        Ok(mut t) if t.len() == 1 && t.contains_key("v") => Ok((key, t.remove("v").unwrap_or(Value::Boolean(false)))),
        _ => {
            let numeric_looking = v.starts_with(|c: char| c.is_ascii_digit() || c == '+' || c == '-' || c == '.');
            let structured = v.starts_with(['[', '{', '"', '\'']);
            let word = v.chars().all(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | '.' | '+' | '/' | ':'));
            if !numeric_looking && !structured && word {
                Ok((key, Value::String(v.to_string())))
            } else {
                Err(InputError::key(
                    SET_ORIGIN,
                    key,
                    format!(
                        "`{v}` is not a valid value: use a number, true/false, [a, b], a quoted string or a bare word"
                    ),
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_paths() {
        assert_eq!(dotted(&parse_key_path("operation.steps.1.wob").unwrap()), "operation.steps[1].wob");
        assert_eq!(dotted(&parse_key_path("operation.steps[1].wob").unwrap()), "operation.steps[1].wob");
        assert!(parse_key_path("a..b").is_err());
        assert!(parse_key_path("a b").is_err());
        assert!(parse_key_path("[0]").is_err());
    }

    #[test]
    fn override_values() {
        assert_eq!(parse_override("sim.solver=fixed-step").unwrap().1, Value::String("fixed-step".into()));
        assert_eq!(parse_override("a=1").unwrap().1, Value::Integer(1));
        assert_eq!(parse_override("a = \"x y\"").unwrap().1, Value::String("x y".into()));
        assert!(parse_override("a=1e").is_err());
        assert!(parse_override("a=[1,").is_err());
        assert!(parse_override("a").is_err());
        assert!(parse_override("=1").is_err());
    }
}
