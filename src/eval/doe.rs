//! Design of experiments: sweep any numeric parameters and keep the Pareto front.
//!
//! 1. [`parse_axis`] reads one axis: `name=a..b:step` (inclusive range), `name=v1,v2,...`
//!    or `name=v`. `name` is a dotted path into the params JSON (`run.scan.mast_m`) or a
//!    bare field name that occurs exactly once anywhere in it (`min_stems`).
//! 2. [`grid`] is the Cartesian product of the axes, in order (the last axis varies fastest).
//! 3. [`apply`] sets the fields of the params' `serde_json::Value` and deserialises it back,
//!    so it works for every `Serialize + DeserializeOwned` params struct; unknown names,
//!    non-numeric fields and fractional values for integer fields are errors.
//! 4. [`pareto_front`] marks the settings not dominated in (lower error, higher fix rate).

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

use crate::error::{Error, Result};

/// Largest number of settings a sweep may expand to.
pub const MAX_SETTINGS: usize = 100_000;

/// One swept parameter and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Dotted path into the params JSON, or a bare field name that occurs once in it.
    pub name: String,
    /// The values to sweep, in order.
    pub values: Vec<f64>,
}

/// One point of the sweep: `(name, value)` per axis.
pub type Setting = Vec<(String, f64)>;

fn bad(msg: String) -> Error {
    Error::param(None, msg)
}

fn number(s: &str, spec: &str) -> Result<f64> {
    let v: f64 = s.trim().parse().map_err(|_| bad(format!("sweep '{spec}': '{s}' is not a number")))?;
    if !v.is_finite() {
        return Err(bad(format!("sweep '{spec}': '{s}' is not finite")));
    }
    Ok(v)
}

/// Parses `name=a..b:step`, `name=v1,v2` or `name=v`.
pub fn parse_axis(spec: &str) -> Result<Axis> {
    let (name, rhs) = spec.split_once('=').ok_or_else(|| bad(format!("sweep '{spec}': expected name=values")))?;
    let name = name.trim();
    if name.is_empty() {
        return Err(bad(format!("sweep '{spec}': empty parameter name")));
    }
    let values = if let Some((range, step)) = rhs.split_once("..").map(|(a, b)| (a, b.split_once(':'))) {
        let (b, step) = step.ok_or_else(|| bad(format!("sweep '{spec}': a range needs a step (a..b:step)")))?;
        let (a, b, st) = (number(range, spec)?, number(b, spec)?, number(step, spec)?);
        if st <= 0.0 || b < a {
            return Err(bad(format!("sweep '{spec}': need a <= b and step > 0")));
        }
        let n = ((b - a) / st + 1e-9).floor() as usize + 1;
        if n > MAX_SETTINGS {
            return Err(bad(format!("sweep '{spec}': {n} values is too many")));
        }
        (0..n).map(|i| a + i as f64 * st).collect()
    } else {
        rhs.split(',').map(|v| number(v, spec)).collect::<Result<Vec<_>>>()?
    };
    Ok(Axis { name: name.to_string(), values })
}

/// The Cartesian product of `axes` (last axis fastest).
pub fn grid(axes: &[Axis]) -> Result<Vec<Setting>> {
    let total = axes.iter().try_fold(1usize, |acc, a| acc.checked_mul(a.values.len().max(1)));
    if total.is_none_or(|t| t > MAX_SETTINGS) {
        return Err(bad(format!("sweep expands to more than {MAX_SETTINGS} settings")));
    }
    let mut out: Vec<Setting> = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|s| {
                a.values.iter().map(move |&v| {
                    let mut s2 = s.clone();
                    s2.push((a.name.clone(), v));
                    s2
                })
            })
            .collect();
    }
    Ok(out)
}

/// Every dotted path to a leaf named `key` in `v`.
fn find_key(v: &Value, key: &str, prefix: &str, out: &mut Vec<String>) {
    if let Value::Object(m) = v {
        for (k, child) in m {
            let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            if k == key && !child.is_object() {
                out.push(path.clone());
            }
            find_key(child, key, &path, out);
        }
    }
}

/// Resolves a name to a dotted path in `v`: the path itself, or the unique leaf so named.
pub fn resolve(v: &Value, name: &str) -> Result<String> {
    if v.pointer(&format!("/{}", name.replace('.', "/"))).is_some() {
        return Ok(name.to_string());
    }
    let mut found = Vec::new();
    find_key(v, name.rsplit('.').next().unwrap_or(name), "", &mut found);
    found.retain(|p| p.ends_with(name));
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(bad(format!("sweep: no parameter '{name}'"))),
        _ => Err(bad(format!("sweep: '{name}' is ambiguous: {}", found.join(", ")))),
    }
}

fn set(v: &mut Value, path: &str, x: f64) -> Result<()> {
    let slot = v
        .pointer_mut(&format!("/{}", path.replace('.', "/")))
        .ok_or_else(|| bad(format!("sweep: no parameter '{path}'")))?;
    *slot = match slot {
        Value::Number(n) if n.is_u64() || n.is_i64() => {
            if x.fract() != 0.0 {
                return Err(bad(format!("sweep: '{path}' is an integer, got {x}")));
            }
            if n.is_u64() && x < 0.0 {
                return Err(bad(format!("sweep: '{path}' must not be negative, got {x}")));
            }
            if x < 0.0 {
                Value::from(x as i64)
            } else {
                Value::from(x as u64)
            }
        }
        Value::Number(_) => {
            serde_json::Number::from_f64(x).map(Value::Number).ok_or_else(|| bad(format!("sweep: '{path}' = {x}")))?
        }
        Value::Bool(_) => Value::Bool(x != 0.0),
        other => return Err(bad(format!("sweep: '{path}' is not numeric (it is {other})"))),
    };
    Ok(())
}

/// `base` with the fields of `setting` changed.
pub fn apply<T: Serialize + DeserializeOwned>(base: &T, setting: &Setting) -> Result<T> {
    let mut v = serde_json::to_value(base).map_err(|e| bad(format!("sweep: params to JSON: {e}")))?;
    for (name, x) in setting {
        let path = resolve(&v, name)?;
        set(&mut v, &path, *x)?;
    }
    serde_json::from_value(v).map_err(|e| bad(format!("sweep: params from JSON: {e}")))
}

/// Indices of the settings on the Pareto front of (minimise `error`, maximise `rate`);
/// settings with a NaN error are never on it.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (e, r) = points[i];
            e.is_finite()
                && !points
                    .iter()
                    .enumerate()
                    .any(|(j, &(e2, r2))| j != i && e2.is_finite() && e2 <= e && r2 >= r && (e2 < e || r2 > r))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
    #[serde(default, deny_unknown_fields)]
    struct Inner {
        min_stems: usize,
        gate_m: f64,
    }
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
    #[serde(default, deny_unknown_fields)]
    struct Outer {
        matching: Inner,
        sigma_m: f64,
        name: String,
    }

    #[test]
    fn axis_syntax() {
        assert_eq!(parse_axis("min_stems=2..20:2").unwrap().values.len(), 10);
        assert_eq!(parse_axis("a=0..1:0.25").unwrap().values, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(parse_axis("a=1,3").unwrap().values, vec![1.0, 3.0]);
        assert!(parse_axis("a=2..1:1").is_err() && parse_axis("a").is_err() && parse_axis("a=1..2").is_err());
        let g = grid(&[parse_axis("a=1,2").unwrap(), parse_axis("b=5,6,7").unwrap()]).unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(g[1], vec![("a".into(), 1.0), ("b".into(), 6.0)]);
    }

    #[test]
    fn apply_sets_nested_fields_generically() {
        let base = Outer::default();
        let s =
            vec![("min_stems".to_string(), 6.0), ("matching.gate_m".to_string(), 0.5), ("sigma_m".to_string(), 2.0)];
        let o = apply(&base, &s).unwrap();
        assert_eq!((o.matching.min_stems, o.matching.gate_m, o.sigma_m), (6, 0.5, 2.0));
        let e = apply(&base, &vec![("min_stems".to_string(), 2.5)]).unwrap_err().to_string();
        assert!(e.contains("integer"), "{e}");
        let e = apply(&base, &vec![("nope".to_string(), 1.0)]).unwrap_err().to_string();
        assert!(e.contains("nope"), "{e}");
        let e = apply(&base, &vec![("name".to_string(), 1.0)]).unwrap_err().to_string();
        assert!(e.contains("not numeric"), "{e}");
    }

    #[test]
    fn pareto() {
        let pts = [(1.0, 0.5), (0.5, 0.9), (2.0, 0.95), (0.6, 0.8), (f64::NAN, 1.0)];
        assert_eq!(pareto_front(&pts), vec![1, 2]);
    }
}
