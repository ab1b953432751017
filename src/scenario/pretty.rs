//! The scenario file as a person writes it (`colift scenario show`,
//! [`super::ScenarioFile::to_toml_for_people`]): numbers in their
//! shortest usual form (`50`, `0.004`, `1e-10`, not `50.0` or `0.0000000001`) and the unit
//! of every physical value as a comment (`duration = 50  # s`). Every number keeps its
//! exact value: Rust's shortest round-trip digits, in plain or exponent notation.

use toml_edit::{DocumentMut, Item, Table, Value};

/// A float as a person writes it: plain from `1e-3` up to `1e6` (an integral value without
/// `.0`), else in exponent form (`1e-10`, `2.5e7`); both forms round-trip exactly.
pub fn human_number(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e6).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Unit of a state by name (`x`, `z1`: m; `phi1`: rad; `_dot`: per second).
fn state_unit(name: &str) -> Option<&'static str> {
    let (base, rate) = match name.strip_suffix("_dot") {
        Some(b) => (b, true),
        None => (name, false),
    };
    let angle = base.starts_with("phi");
    if !(angle || base == "x" || base.starts_with('z')) {
        return None;
    }
    Some(match (angle, rate) {
        (true, true) => "rad/s",
        (true, false) => "rad",
        (false, true) => "m/s",
        (false, false) => "m",
    })
}

/// The unit of `key` in the table at `path` (`""`, `params`, `events`, ..), given the
/// state the table names (`set`, `reference` or `state`), if any.
fn unit(path: &str, key: &str, state: Option<&str>) -> Option<&'static str> {
    match (path, key) {
        ("", "duration" | "ts") => Some("s"),
        ("params", "m_ball" | "m_beam" | "m_drones") => Some("kg"),
        ("params", "half_length") => Some("m (half the beam length L)"),
        ("params", "cable") => Some("m"),
        ("params", "damping") => Some("1/s"),
        ("params", "gravity") => Some("m/s^2"),
        ("initial" | "reference", k) => state_unit(k),
        ("input_bounds", "lower" | "upper") => Some("N (lift deviation from hover)"),
        ("events", "t") => Some("s"),
        ("events", "value") | ("state_bounds", "lower" | "upper") => state.and_then(state_unit),
        ("controller", "horizon") => Some("steps of ts"),
        _ => None,
    }
}

fn rewrite(value: &mut Value, suffix: Option<&str>) {
    match value {
        Value::Float(f) => {
            let text = human_number(*f.value());
            if let Ok(mut v) = text.parse::<Value>() {
                *v.decor_mut() = f.decor().clone();
                *value = v;
            }
        }
        Value::Array(a) => {
            for v in a.iter_mut() {
                rewrite(v, None);
            }
            // On one line, `[10, 10]`, as a person writes a short list.
            a.fmt();
        }
        Value::InlineTable(t) => {
            for (_, v) in t.iter_mut() {
                rewrite(v, None);
            }
        }
        _ => {}
    }
    if let Some(u) = suffix {
        value.decor_mut().set_suffix(format!("  # {u}"));
    }
}

fn walk(table: &mut Table, path: &str) {
    let state = ["set", "reference", "state"]
        .iter()
        .find_map(|k| table.get(k).and_then(|i| i.as_str()).map(String::from));
    for (key, item) in table.iter_mut() {
        let key = key.get().to_string();
        match item {
            Item::Value(v) => {
                let numeric = matches!(v, Value::Float(_) | Value::Integer(_))
                    || v.as_array().is_some_and(|a| {
                        a.iter()
                            .all(|x| matches!(x, Value::Float(_) | Value::Integer(_)))
                    });
                let u = if numeric {
                    unit(path, &key, state.as_deref())
                } else {
                    None
                };
                rewrite(v, u);
            }
            Item::Table(t) => walk(t, &key),
            Item::ArrayOfTables(a) => {
                for t in a.iter_mut() {
                    walk(t, &key);
                }
            }
            Item::None => {}
        }
    }
}

/// `text` (a scenario file as serialized) with numbers as a person writes them and units
/// as comments; `text` unchanged if it does not parse (it always does: it is colift's own).
pub fn humanize(text: &str) -> String {
    let Ok(mut doc) = text.parse::<DocumentMut>() else {
        return text.to_string();
    };
    walk(doc.as_table_mut(), "");
    doc.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{builtin, parse, ScenarioFile, BUILTINS};
    use proptest::prelude::*;

    #[test]
    fn numbers_read_as_written() {
        for (v, s) in [
            (1e-10, "1e-10"),
            (0.004, "0.004"),
            (50.0, "50"),
            (-35.0, "-35"),
            (100000.0, "100000"),
            (1e6, "1e6"),
            (2.5e7, "2.5e7"),
            (0.0005, "5e-4"),
            (9.81, "9.81"),
            (0.0, "0"),
        ] {
            assert_eq!(human_number(v), s);
        }
    }

    #[test]
    fn shown_files_have_units_and_parse_back_identically() {
        for name in BUILTINS {
            let sc = builtin(name).unwrap();
            let text = ScenarioFile::from_scenario(&sc).to_toml_for_people();
            assert_eq!(parse("shown.toml", &text).unwrap(), sc, "{name}");
            assert!(text.contains("duration = "), "{text}");
            assert!(!text.contains("0.0000000001"), "{text}");
            if text.contains("tolerance") {
                assert!(text.contains("tolerance = 1e-10"), "{text}");
            }
            assert!(text.contains("ts = 0.2  # s\n"), "{text}");
            assert!(text.contains("m_beam = 4  # kg\n"), "{text}");
            assert!(text.contains("lower = -35  # N"), "{text}");
        }
        let fig5 = ScenarioFile::from_scenario(&builtin("fig5").unwrap()).to_toml_for_people();
        assert!(fig5.contains("set = \"x\"\nvalue = 0.5  # m\n"), "{fig5}");
        assert!(fig5.contains("z1 = 4.5  # m\n"), "{fig5}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn every_float_keeps_its_value(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assume!(v.is_finite());
            let doc: DocumentMut = format!("v = {}", human_number(v)).parse().unwrap();
            let back = doc["v"].as_float().or_else(|| doc["v"].as_integer().map(|i| i as f64));
            prop_assert_eq!(back, Some(v));
        }
    }
}
