//! Templates of the manifest's text: `{head args…[:format]}` placeholders in markdown.
//!
//! Everywhere: `{mode}`, `{date}` (UTC, YYYY-MM-DD), `{cores}`, `{runs}` (the mode's run
//! folder), `{sets GROUP}` (the mode's override group, as `--set` arguments) and
//! `{value GROUP KEY}` (the value the group gives KEY). In a run's caption also: `{name}`,
//! `{label}` (the name, marked when another mode's run stands in), `{dir}` (its folder),
//! `{set KEY}` (the value its overrides give KEY) and `{summary KEY}` (a field of its
//! summary.json, dotted for nested ones). A number takes a format after a colon: `:.2`
//! (decimals), `:,` (thousands separators), `:,.1` (both). `{{` and `}}` are literal braces.

use std::collections::BTreeMap;

use thiserror::Error;

/// What is wrong with a template, or what it names that is not there.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TemplateError {
    #[error("{what}: '{at}'")]
    Unmatched { what: &'static str, at: String },
    #[error("an empty placeholder: '{at}'")]
    Empty { at: String },
    #[error("format '{spec}': expected '.N', ',' or ',.N'")]
    Format { spec: String },
    #[error("unknown placeholder {{{head}}}")]
    Unknown { head: String },
    #[error("{{{head}}} names a run: only a run's caption may use it")]
    RunOnly { head: String },
    #[error("{{{head}}} takes {want} argument(s), found {found}")]
    Arity {
        head: String,
        want: usize,
        found: usize,
    },
    #[error("mode '{mode}' has no override group '{group}'")]
    NoGroup { mode: String, group: String },
    #[error("{whose} does not set {key}")]
    NotSet { whose: String, key: String },
    #[error("the summary of run '{run}' has no '{key}'")]
    NoSummaryKey { run: String, key: String },
}

/// The value an override list gives `key` (the last one wins, as in `--set`).
pub fn set_value<'a>(sets: &'a [String], key: &str) -> Option<&'a str> {
    sets.iter().rev().find_map(|s| {
        let (k, v) = s.split_once('=')?;
        (k.trim() == key).then(|| v.trim())
    })
}

/// Where a template is used: the placeholders it may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Context {
    Page,
    Run,
}

/// What every template can name.
#[derive(Debug, Clone)]
pub struct PageVars<'a> {
    pub mode: &'a str,
    pub date: String,
    pub cores: usize,
    pub runs: String,
    pub groups: &'a BTreeMap<String, Vec<String>>,
}

/// What a run's caption can name besides.
#[derive(Debug, Clone)]
pub struct RunVars<'a> {
    pub name: &'a str,
    pub label: String,
    pub dir: String,
    pub sets: Vec<String>,
    pub summary: serde_json::Value,
}

#[derive(Debug, Clone, PartialEq)]
enum Piece<'t> {
    Text(&'t str),
    Ref {
        head: &'t str,
        args: Vec<&'t str>,
        format: Format,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Format {
    thousands: bool,
    decimals: Option<usize>,
}

fn parse(text: &str) -> Result<Vec<Piece<'_>>, TemplateError> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(['{', '}']) {
        out.push(Piece::Text(&rest[..i]));
        if rest[i..].starts_with("{{") || rest[i..].starts_with("}}") {
            out.push(Piece::Text(&rest[i..i + 1]));
            rest = &rest[i + 2..];
            continue;
        }
        if rest[i..].starts_with('}') {
            return Err(TemplateError::Unmatched {
                what: "a '}' with no '{' before it",
                at: excerpt(rest, i),
            });
        }
        let end = rest[i..]
            .find('}')
            .ok_or_else(|| TemplateError::Unmatched {
                what: "a '{' with no '}' after it",
                at: excerpt(rest, i),
            })?
            + i;
        let inner = &rest[i + 1..end];
        let (body, spec) = inner.split_once(':').unwrap_or((inner, ""));
        let mut words = body.split_whitespace();
        let head = words.next().ok_or_else(|| TemplateError::Empty {
            at: excerpt(rest, i),
        })?;
        out.push(Piece::Ref {
            head,
            args: words.collect(),
            format: parse_format(spec)?,
        });
        rest = &rest[end + 1..];
    }
    out.push(Piece::Text(rest));
    Ok(out)
}

fn excerpt(text: &str, at: usize) -> String {
    text[at..].chars().take(30).collect()
}

fn parse_format(spec: &str) -> Result<Format, TemplateError> {
    let bad = || TemplateError::Format {
        spec: spec.to_string(),
    };
    let mut f = Format::default();
    let mut s = spec;
    if let Some(r) = s.strip_prefix(',') {
        f.thousands = true;
        s = r;
    }
    if let Some(d) = s.strip_prefix('.') {
        f.decimals = Some(d.parse().map_err(|_| bad())?);
        s = "";
    }
    if s.is_empty() { Ok(f) } else { Err(bad()) }
}

/// The number of arguments of each placeholder, and whether a page template may use it.
fn arity(head: &str) -> Option<(usize, bool)> {
    Some(match head {
        "mode" | "date" | "cores" | "runs" => (0, true),
        "sets" => (1, true),
        "value" => (2, true),
        "name" | "label" | "dir" => (0, false),
        "set" | "summary" => (1, false),
        _ => return None,
    })
}

/// Checks the placeholders of `text` for `context` without rendering it.
pub fn check(text: &str, context: Context) -> Result<(), TemplateError> {
    for p in parse(text)? {
        if let Piece::Ref { head, args, .. } = p {
            let (want, page) = arity(head).ok_or_else(|| TemplateError::Unknown {
                head: head.to_string(),
            })?;
            if !page && context == Context::Page {
                return Err(TemplateError::RunOnly {
                    head: head.to_string(),
                });
            }
            if args.len() != want {
                return Err(TemplateError::Arity {
                    head: head.to_string(),
                    want,
                    found: args.len(),
                });
            }
        }
    }
    Ok(())
}

/// `text` with its placeholders filled.
pub fn render(text: &str, page: &PageVars, run: Option<&RunVars>) -> Result<String, TemplateError> {
    let mut out = String::with_capacity(text.len());
    for p in parse(text)? {
        match p {
            Piece::Text(t) => out.push_str(t),
            Piece::Ref { head, args, format } => {
                let value = lookup(head, &args, page, run)?;
                out.push_str(&format_value(&value, format));
            }
        }
    }
    Ok(out)
}

fn lookup(
    head: &str,
    args: &[&str],
    page: &PageVars,
    run: Option<&RunVars>,
) -> Result<serde_json::Value, TemplateError> {
    use serde_json::Value;
    let group = |g: &str| {
        page.groups.get(g).ok_or_else(|| TemplateError::NoGroup {
            mode: page.mode.to_string(),
            group: g.to_string(),
        })
    };
    let run_only = || {
        run.ok_or_else(|| TemplateError::RunOnly {
            head: head.to_string(),
        })
    };
    let not_set = |whose: String, key: &str| TemplateError::NotSet {
        whose,
        key: key.to_string(),
    };
    Ok(match (head, args) {
        ("mode", []) => Value::from(page.mode),
        ("date", []) => Value::from(page.date.clone()),
        ("cores", []) => Value::from(page.cores),
        ("runs", []) => Value::from(page.runs.clone()),
        ("sets", [g]) => Value::from(
            group(g)?
                .iter()
                .map(|s| format!("--set {s}"))
                .collect::<Vec<_>>()
                .join(" "),
        ),
        ("value", [g, key]) => Value::from(
            set_value(group(g)?, key).ok_or_else(|| not_set(format!("group '{g}'"), key))?,
        ),
        ("name", []) => Value::from(run_only()?.name),
        ("label", []) => Value::from(run_only()?.label.clone()),
        ("dir", []) => Value::from(run_only()?.dir.clone()),
        ("set", [key]) => {
            let r = run_only()?;
            Value::from(
                set_value(&r.sets, key).ok_or_else(|| not_set(format!("run '{}'", r.name), key))?,
            )
        }
        ("summary", [key]) => {
            let r = run_only()?;
            let mut v = &r.summary;
            for part in key.split('.') {
                v = v.get(part).ok_or_else(|| TemplateError::NoSummaryKey {
                    run: r.name.to_string(),
                    key: key.to_string(),
                })?;
            }
            v.clone()
        }
        _ => {
            return Err(TemplateError::Unknown {
                head: head.to_string(),
            });
        }
    })
}

fn format_value(v: &serde_json::Value, f: Format) -> String {
    let number = match v {
        serde_json::Value::String(s) => match s.parse::<f64>() {
            Ok(x) if f != Format::default() => x,
            _ => return s.clone(),
        },
        serde_json::Value::Number(n) => n.as_f64().unwrap_or(f64::NAN),
        other => return other.to_string(),
    };
    let text = match f.decimals {
        Some(d) => format!("{number:.d$}"),
        None if v.is_u64() || v.is_i64() => v.to_string(),
        None => format!("{number}"),
    };
    if f.thousands {
        group_thousands(&text)
    } else {
        text
    }
}

/// `1234567.5` → `1,234,567.5`.
pub fn group_thousands(number: &str) -> String {
    let (sign, rest) = match number.strip_prefix('-') {
        Some(r) => ("-", r),
        None => ("", number),
    };
    let (int, frac) = match rest.find('.') {
        Some(i) => rest.split_at(i),
        None => (rest, ""),
    };
    if !int.bytes().all(|b| b.is_ascii_digit()) {
        return number.to_string();
    }
    let mut out = String::from(sign);
    for (i, c) in int.chars().enumerate() {
        if i > 0 && (int.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out.push_str(frac);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn page(groups: &BTreeMap<String, Vec<String>>) -> PageVars<'_> {
        PageVars {
            mode: "quick",
            date: "2026-01-02".into(),
            cores: 2,
            runs: "runs/paper-quick".into(),
            groups,
        }
    }

    #[test]
    fn placeholders_are_filled_and_formatted() {
        let mut groups = BTreeMap::new();
        groups.insert(
            "bar".to_string(),
            vec!["cache.tolerance=0.02".to_string(), "mesh.nx=20".into()],
        );
        let p = page(&groups);
        let run = RunVars {
            name: "IV-bar",
            label: "IV-bar (quick mode)".into(),
            dir: "runs/x/IV-bar".into(),
            sets: vec!["loading.rate=2e8".into()],
            summary: serde_json::json!({"steps": 12345, "wall_seconds": 1234.5678, "cache": {"hit_rate": 0.5}}),
        };
        let text = "{label}: {summary steps:,} steps, {summary wall_seconds:,.1} s, hit {summary cache.hit_rate:.2}, rate {set loading.rate}, tol {value bar cache.tolerance}, {{x}}, {mode} on {cores}; {sets bar}";
        check(text, Context::Run).unwrap();
        assert_eq!(
            render(text, &p, Some(&run)).unwrap(),
            "IV-bar (quick mode): 12,345 steps, 1,234.6 s, hit 0.50, rate 2e8, tol 0.02, {x}, quick on 2; --set cache.tolerance=0.02 --set mesh.nx=20"
        );
    }

    #[test]
    fn bad_templates_are_refused_before_anything_runs() {
        assert!(
            check("{summary steps}", Context::Page).is_err(),
            "a run's placeholder on the page"
        );
        assert!(check("{nonsense}", Context::Run).is_err());
        assert!(
            check("{value bar}", Context::Page).is_err(),
            "missing argument"
        );
        assert!(check("open {mode", Context::Page).is_err());
        assert!(check("close }", Context::Page).is_err());
        assert!(check("{summary steps:.x}", Context::Run).is_err());
        let groups = BTreeMap::new();
        let err = render("{sets cube}", &page(&groups), None).unwrap_err();
        assert!(
            err.to_string().contains("no override group 'cube'"),
            "{err}"
        );
    }

    #[test]
    fn the_last_override_of_a_key_wins() {
        let sets = vec![
            "cache.tolerance=0.02".to_string(),
            "mesh.nx=20".into(),
            "cache.tolerance = 0.04".into(),
        ];
        assert_eq!(set_value(&sets, "cache.tolerance"), Some("0.04"));
        assert_eq!(set_value(&sets, "mesh.nx"), Some("20"));
        assert_eq!(set_value(&sets, "mesh.nz"), None);
    }

    #[test]
    fn thousands_are_grouped() {
        assert_eq!(group_thousands("1234567.25"), "1,234,567.25");
        assert_eq!(group_thousands("-1000"), "-1,000");
        assert_eq!(group_thousands("999"), "999");
        assert_eq!(group_thousands("NaN"), "NaN");
    }
}
