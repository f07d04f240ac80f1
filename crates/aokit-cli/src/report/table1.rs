//! The report's Table 1, measured: each column derived from what the method did on the suite.
//!
//! - **p** (preprocessing): the first preparation against one frame's evaluation on the
//!   method's home table: `+` when preparing costs at least a frame, `≪` when at least 1 % of
//!   one, `-` below (the report's `≪` is "a mesh approximation, which can be done in a
//!   precomputation step"). Pose models' preparation is their training.
//! - **i**, **s**, **d**: `+` when the method reproduces at least half of the effect
//!   ([`SIGNAL_FOR_PLUS`]) as its captured fraction measures it (see `measure.rs`), `-` below;
//!   `n/a` where the suite cannot measure it (a pose model is one character: no other object).
//!   i: the rigid-object scene (per vertex, or per pixel for image-space methods; the
//!   inter-object methods against the other-objects truth); s: the meshes alone (mean over
//!   them; per pixel, the bunny's view; pose models, the character's held-out poses); d: the
//!   characters' held-out poses against the rest pose's AO (per pixel for image-space
//!   methods), mean over the held-out groups.
//! - **complexity**: the exponent fitted to each sweep (`sweeps.rs`) beside the claim.
//!
//! Everything here is read from, and written back into, results.json.

use serde_json::{json, Value};

/// A captured fraction at or above this earns a `+`.
pub const SIGNAL_FOR_PLUS: f64 = 0.5;

/// Where a method's measurements are read from.
struct Homes {
    /// Table whose first preparation and per-frame time are shown.
    cost: Vec<String>,
    s: Vec<String>,
    i: Vec<String>,
    d: Vec<String>,
}

fn ids(tables: &[Value], pred: impl Fn(&str) -> bool) -> Vec<String> {
    tables
        .iter()
        .filter_map(|t| t["id"].as_str())
        .filter(|id| pred(id))
        .map(str::to_string)
        .collect()
}

fn homes(tables: &[Value], kind: &str) -> Homes {
    let held_out = |id: &str| {
        id.starts_with("character-") && (id.ends_with("-between") || id.ends_with("-clip"))
    };
    let views = |id: &str| id.starts_with("character-") && id.ends_with("-view");
    let first_self = ids(tables, |id| id.starts_with("self-"))
        .into_iter()
        .take(1)
        .collect();
    match kind {
        "pose" => Homes {
            cost: ids(tables, held_out).into_iter().take(1).collect(),
            s: ids(tables, held_out),
            i: Vec::new(),
            d: ids(tables, held_out),
        },
        "inter" => Homes {
            cost: vec!["scene-others".into()],
            s: ids(tables, |id| id.starts_with("self-")),
            i: vec!["scene-others".into()],
            d: ids(tables, held_out),
        },
        "pixels" => Homes {
            cost: vec!["view-scene".into()],
            s: vec!["view-self".into()],
            i: vec!["view-scene".into()],
            d: ids(tables, views),
        },
        _ => Homes {
            cost: first_self,
            s: ids(tables, |id| id.starts_with("self-")),
            i: vec!["scene-all".into()],
            d: ids(tables, held_out),
        },
    }
}

/// The representative row of `method` in table `id`.
fn rep_row<'a>(tables: &'a [Value], id: &str, method: &str) -> Option<&'a Value> {
    tables
        .iter()
        .find(|t| t["id"] == id)?
        .get("rows")?
        .as_array()?
        .iter()
        .find(|r| r["method"] == method && r["representative"] == true)
}

/// The mean captured fraction of `effect` over `ids`, with the tables it came from.
fn captured(tables: &[Value], ids: &[String], method: &str, effect: &str) -> Value {
    let found: Vec<(String, f64)> = ids
        .iter()
        .filter_map(|id| {
            let c = rep_row(tables, id, method)?["captured"][effect].as_f64()?;
            Some((id.clone(), c))
        })
        .collect();
    if found.is_empty() {
        return json!({"symbol": "n/a", "captured": null, "tables": []});
    }
    let mean = found.iter().map(|f| f.1).sum::<f64>() / found.len() as f64;
    json!({
        "symbol": if mean >= SIGNAL_FOR_PLUS { "+" } else { "-" },
        "captured": mean,
        "tables": found.iter().map(|f| &f.0).collect::<Vec<_>>(),
    })
}

/// Table 1's rows from the suite's `tables` and `sweeps`: every registered method, then the
/// pose models.
pub fn derive(tables: &[Value], sweeps: &[Value]) -> Vec<Value> {
    let mut entries: Vec<(String, String, String, Value, String, String)> = Vec::new();
    for info in aokit::registry::methods() {
        let kind = if info.inter_object {
            "inter"
        } else if info
            .receivers
            .contains(&aokit::method::ReceiverKind::Vertices)
        {
            "vertices"
        } else {
            "pixels"
        };
        let survey = info.survey.map(|s| {
            json!({"section": s.section, "family": s.family, "p": s.p, "i": s.i, "s": s.s, "d": s.d})
        });
        entries.push((
            info.name.into(),
            info.title.into(),
            info.paper.into(),
            survey.unwrap_or(Value::Null),
            info.complexity.into(),
            kind.into(),
        ));
    }
    for m in aokit::animated::MODELS {
        entries.push((
            m.name.into(),
            m.help.into(),
            "§5 of the report (not in its Table 1)".into(),
            Value::Null,
            "O(n_v n_j) per frame".into(),
            "pose".into(),
        ));
    }
    entries
        .into_iter()
        .map(|(name, title, paper, survey, complexity, kind)| {
            let h = homes(tables, &kind);
            let cost = h
                .cost
                .first()
                .and_then(|id| rep_row(tables, id, &name).map(|r| (id.clone(), r)));
            let p = match cost {
                Some((id, r)) => {
                    let pre = r["precompute_s"].as_f64().unwrap_or(0.0);
                    let frame = r["evaluate_s"].as_f64().unwrap_or(0.0);
                    let ratio = pre / frame.max(1e-12);
                    json!({
                        "symbol": if ratio >= 1.0 { "+" } else if ratio >= 0.01 { "≪" } else { "-" },
                        "precompute_s": pre, "evaluate_s": frame, "ratio": ratio,
                        "memory_bytes": r["memory_bytes"], "table": id,
                    })
                }
                None => json!({"symbol": "n/a"}),
            };
            // Per table the method ran in: its representative row's `key`.
            let per_table = |key: &str| -> serde_json::Map<String, Value> {
                tables
                    .iter()
                    .filter_map(|t| {
                        let id = t["id"].as_str()?;
                        let r = rep_row(tables, id, &name)?;
                        Some((id.to_string(), r[key].clone()))
                    })
                    .collect()
            };
            let (rmse, max_abs) = (per_table("rmse"), per_table("max_abs"));
            let measured_complexity: Vec<Value> = sweeps
                .iter()
                .filter(|s| s["method"] == name.as_str())
                .map(|s| json!({"variable": s["variable"], "exponent": s["exponent"]}))
                .collect();
            json!({
                "method": name,
                "title": title,
                "paper": paper,
                "kind": kind,
                "survey": survey,
                "claimed_complexity": complexity,
                "p": p,
                "i": captured(tables, &h.i, &name, "inter-object"),
                "s": captured(tables, &h.s, &name, "self-occlusion"),
                "d": captured(tables, &h.d, &name, "deformation"),
                "rmse": rmse,
                "max_abs": max_abs,
                "complexity": measured_complexity,
            })
        })
        .collect()
}

/// A measured column as printed: its symbol and, when measured, the captured fraction.
pub fn symbol(v: &Value) -> String {
    let s = v["symbol"].as_str().unwrap_or("n/a");
    match v["captured"].as_f64() {
        Some(c) => format!("{s} ({c:.2})"),
        None => s.to_string(),
    }
}

/// The report's own symbol for column `col` (— for methods beyond its Table 1).
pub fn claimed(row: &Value, col: &str) -> String {
    row["survey"][col].as_str().unwrap_or("—").to_string()
}

/// Seconds as a short figure with its unit.
pub fn duration(s: f64) -> String {
    if s >= 1.0 {
        format!("{s:.2} s")
    } else if s >= 1e-3 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{:.1} µs", s * 1e6)
    }
}

pub fn bytes(b: f64) -> String {
    if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.1} KB", b / 1e3)
    } else {
        format!("{b:.0} B")
    }
}

/// The RMSE shown in the table: on the method's cost table (its home scene).
fn home_rmse(row: &Value) -> String {
    let id = row["p"]["table"].as_str().unwrap_or("");
    match row["rmse"][id].as_f64() {
        Some(e) => format!("{e:.4} ({id})"),
        None => "—".into(),
    }
}

/// The fitted exponents of a method's sweeps, e.g. `1.02 in vertices`.
pub fn exponents(row: &Value) -> String {
    let parts: Vec<String> = row["complexity"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|c| {
                    Some(format!(
                        "{:.2} in {}",
                        c["exponent"].as_f64()?,
                        c["variable"].as_str()?
                    ))
                })
                .collect()
        })
        .unwrap_or_default();
    if parts.is_empty() {
        "not swept".into()
    } else {
        parts.join(", ")
    }
}

/// Each method's RMSE / max error on every table it ran in, as (table ids, rows of cells).
pub fn errors_by_scene(results: &Value) -> (Vec<String>, Vec<(String, Vec<String>)>) {
    let ids: Vec<String> = results["tables"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|t| t["id"].as_str().map(str::to_string))
        .collect();
    let rows = results["table1"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|row| {
            let cells = ids
                .iter()
                .map(
                    |id| match (row["rmse"][id].as_f64(), row["max_abs"][id].as_f64()) {
                        (Some(e), Some(m)) => format!("{e:.4} / {m:.3}"),
                        _ => "—".into(),
                    },
                )
                .collect();
            (row["method"].as_str().unwrap_or("").to_string(), cells)
        })
        .collect();
    (ids, rows)
}

/// Table 1 as Markdown, from results.json's `table1`: the report's claim → what was measured.
pub fn markdown(results: &Value) -> String {
    let mut s = String::from(
        "| method | § | p | i | s | d | precompute | per frame | memory | RMSE (scene) | complexity claimed | measured exponent |\n|---|---|---|---|---|---|---:|---:|---:|---:|---|---|\n",
    );
    for row in results["table1"].as_array().into_iter().flatten() {
        let pair = |col: &str| format!("{} → {}", claimed(row, col), symbol(&row[col]));
        let p = &row["p"];
        s.push_str(&format!(
            "| {} | {} | {} → {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            row["method"].as_str().unwrap_or(""),
            row["survey"]["section"].as_str().unwrap_or("—"),
            claimed(row, "p"),
            p["symbol"].as_str().unwrap_or("n/a"),
            pair("i"),
            pair("s"),
            pair("d"),
            p["precompute_s"].as_f64().map_or("—".into(), duration),
            p["evaluate_s"].as_f64().map_or("—".into(), duration),
            p["memory_bytes"].as_f64().map_or("—".into(), bytes),
            home_rmse(row),
            row["claimed_complexity"].as_str().unwrap_or("—"),
            exponents(row),
        ));
    }
    let (ids, rows) = errors_by_scene(results);
    s.push_str(&format!(
        "\nRMSE / max error against the reference, each method's representative preset, per table:\n\n| method | {} |\n|---|{}\n",
        ids.join(" | "),
        "---:|".repeat(ids.len())
    ));
    for (m, cells) in rows {
        s.push_str(&format!("| {m} | {} |\n", cells.join(" | ")));
    }
    s.push_str(&format!(
        "\nClaimed (the report's Table 1) → measured by `{}` (suite {}, {}, {}). i, s, d: `+` when the method reproduces at least half of the effect (the captured fraction in brackets: 1 exact, 0 no better than ignoring the effect); p: `+` when preparing costs at least one frame's evaluation, `≪` at least 1 % of one. Per frame: evaluation (for image-space methods including aokit's software G-buffer), plus re-preparation where a frame changes the scene. RMSE on the table named; the second table lists every table.\n",
        results["command"].as_str().unwrap_or("aokit report"),
        results["suite"]["name"].as_str().unwrap_or("?"),
        results["machine"]["summary"].as_str().unwrap_or("?"),
        results["date"].as_str().unwrap_or("?"),
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(id: &str, method: &str, captured: Value, pre: f64, eval: f64) -> Value {
        json!({"id": id, "rows": [
            {"method": method, "representative": true, "captured": captured,
             "precompute_s": pre, "evaluate_s": eval, "memory_bytes": 10, "rmse": 0.01},
            {"method": method, "representative": false, "captured": {"self-occlusion": -5.0},
             "precompute_s": 0, "evaluate_s": 1, "memory_bytes": 0, "rmse": 0.5},
        ]})
    }

    #[test]
    fn columns_follow_the_measurements() {
        let tables = vec![
            table("self-a", "discs", json!({"self-occlusion": 0.9}), 0.01, 0.1),
            table("self-b", "discs", json!({"self-occlusion": 0.7}), 0.01, 0.1),
            table("scene-all", "discs", json!({"inter-object": 0.2}), 0.0, 0.1),
            table(
                "character-x-between",
                "discs",
                json!({"deformation": 0.6}),
                0.0,
                0.1,
            ),
        ];
        let sweeps = vec![json!({"method": "discs", "variable": "vertices", "exponent": 1.1})];
        let rows = derive(&tables, &sweeps);
        let discs = rows.iter().find(|r| r["method"] == "discs").unwrap();
        assert_eq!(discs["s"]["symbol"], "+");
        assert!((discs["s"]["captured"].as_f64().unwrap() - 0.8).abs() < 1e-12);
        assert_eq!(discs["i"]["symbol"], "-");
        assert_eq!(discs["d"]["symbol"], "+");
        assert_eq!(discs["p"]["symbol"], "≪", "{}", discs["p"]);
        assert_eq!(discs["complexity"][0]["exponent"], 1.1);
        assert_eq!(discs["survey"]["section"], "3.1");
        // A method the tables never ran has nothing measured, and says so.
        let grid = rows.iter().find(|r| r["method"] == "grid").unwrap();
        assert_eq!(grid["i"]["symbol"], "n/a");
        let md =
            markdown(&json!({"table1": rows, "command": "aokit report", "suite": {"name": "t"}}));
        assert!(
            md.contains("| discs | 3.1 | ≪ → ≪ | + → - (0.20) | + → + (0.80) | + → + (0.60) |"),
            "{md}"
        );
        assert!(md.contains("1.10 in vertices"), "{md}");
    }

    #[test]
    fn units() {
        assert_eq!(duration(2.5), "2.50 s");
        assert_eq!(duration(0.0125), "12.50 ms");
        assert_eq!(duration(2.5e-5), "25.0 µs");
        assert_eq!(bytes(86016.0), "86.0 KB");
    }
}
