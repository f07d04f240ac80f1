//! `index.html`: one static page (no script, no server: it opens from the file system) drawn
//! from results.json alone, so every number on it traces to that file.

use super::measure::HEAT_RANGE;
use super::table1::{bytes, claimed, duration, exponents, symbol};
use serde_json::Value;

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(v: &Value, digits: usize) -> String {
    match v.as_f64() {
        Some(x) => format!("{x:.digits$}"),
        None => "—".into(),
    }
}

fn text(v: &Value) -> String {
    esc(v.as_str().unwrap_or("—"))
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.85em}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:right;white-space:nowrap}
td.wrap{white-space:normal}
th{background:#f3f3f3}
td.l,th.l{text-align:left}
tr.rep td{font-weight:600}
figure{display:inline-block;margin:4px;text-align:center;font-size:0.8em}
figure img{display:block;image-rendering:pixelated}
.meta td{text-align:left}
pre{background:#f7f7f7;padding:0.6em;overflow-x:auto;font-size:0.8em}
.note{color:#555;font-size:0.9em}";

fn table1(results: &Value) -> String {
    let mut s = String::from(
        "<table id=\"table1\"><tr><th class=\"l\">method</th><th>§</th><th>p</th><th>i</th><th>s</th><th>d</th><th>precompute</th><th>per frame</th><th>memory</th><th>RMSE (scene)</th><th class=\"l\">complexity claimed</th><th class=\"l\">measured exponent</th></tr>\n",
    );
    for row in results["table1"].as_array().into_iter().flatten() {
        let cell = |col: &str| {
            format!(
                "<td>{} → {}</td>",
                esc(&claimed(row, col)),
                esc(&symbol(&row[col]))
            )
        };
        let p = &row["p"];
        let id = p["table"].as_str().unwrap_or("");
        let rmse = match row["rmse"][id].as_f64() {
            Some(e) => format!("{e:.4} (<a href=\"#{0}\">{0}</a>)", esc(id)),
            None => "—".into(),
        };
        s.push_str(&format!(
            "<tr><td class=\"l\" title=\"{}\">{}</td><td>{}</td><td>{} → {}</td>{}{}{}<td>{}</td><td>{}</td><td>{}</td><td>{rmse}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>\n",
            text(&row["title"]),
            text(&row["method"]),
            text(&row["survey"]["section"]),
            text(&row["survey"]["p"]),
            text(&p["symbol"]),
            cell("i"),
            cell("s"),
            cell("d"),
            p["precompute_s"].as_f64().map_or("—".into(), duration),
            p["evaluate_s"].as_f64().map_or("—".into(), duration),
            p["memory_bytes"].as_f64().map_or("—".into(), bytes),
            text(&row["claimed_complexity"]),
            esc(&exponents(row)),
        ));
    }
    s.push_str("</table>\n");
    s
}

fn table_section(t: &Value) -> String {
    let id = text(&t["id"]);
    let r = &t["reference"];
    let effects: Vec<String> = t["effects"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|e| e["effect"].as_str().unwrap_or("").to_string())
        .collect();
    let mut s = format!(
        "<section id=\"{id}\"><h2>{}</h2><p>{}</p><p class=\"note\">Judged on {} {} receivers; reference: {} rays per receiver (seed {}), mean standard error {}, RMS {} ({} s). Receivers carrying each effect: {}.</p>\n",
        text(&t["title"]),
        text(&t["about"]),
        t["judged_receivers"],
        text(&t["receivers"]),
        r["samples"],
        r["seed"],
        num(&r["mean_std_error"], 5),
        num(&r["rms_std_error"], 5),
        num(&r["seconds"], 2),
        t["effects"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|e| format!("{} {}", text(&e["effect"]), e["receivers"]))
            .collect::<Vec<_>>()
            .join(", "),
    );
    s.push_str("<table class=\"rows\"><tr><th class=\"l\">method</th><th class=\"l\">preset</th><th>precompute s</th><th>per frame s</th><th>memory</th><th>RMSE</th><th>RMSE less reference noise</th><th>MAE</th><th>max error</th><th>bias</th><th>worst frame RMSE</th>");
    for e in &effects {
        s.push_str(&format!("<th>captured {}</th>", esc(e)));
    }
    s.push_str("<th class=\"l\">parameters</th></tr>\n");
    for row in t["rows"].as_array().into_iter().flatten() {
        let params: Vec<String> = row["params"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, v)| format!("{k}={}", v.as_str().unwrap_or("")))
            .collect();
        s.push_str(&format!(
            "<tr{}><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>",
            if row["representative"] == true { " class=\"rep\"" } else { "" },
            text(&row["method"]),
            text(&row["preset"]),
            num(&row["precompute_s"], 4),
            num(&row["evaluate_s"], 4),
            row["memory_bytes"].as_f64().map_or("—".into(), bytes),
            num(&row["rmse"], 4),
            num(&row["rmse_corrected"], 4),
            num(&row["mae"], 4),
            num(&row["max_abs"], 3),
            num(&row["bias"], 4),
            num(&row["worst_frame_rmse"], 4),
        ));
        for e in &effects {
            s.push_str(&format!("<td>{}</td>", num(&row["captured"][e], 2)));
        }
        s.push_str(&format!(
            "<td class=\"l wrap\">{}</td></tr>\n",
            esc(&params.join(" "))
        ));
    }
    s.push_str("</table>\n<p class=\"note\">Bold rows: each method's representative preset, pictured below. Captured: share of the effect reproduced (1 exact, 0 no better than ignoring it). RMSE less reference noise: √(RMSE² − RMS standard error²).</p>\n");
    if let Some(reference) = t["images"]["reference"].as_str() {
        s.push_str(&format!(
            "<div class=\"pictures\"><figure><img src=\"{}\" alt=\"reference\"><figcaption>reference</figcaption></figure>\n",
            esc(reference)
        ));
        for row in t["rows"].as_array().into_iter().flatten() {
            if let (Some(ao), Some(err)) = (
                row["images"]["ao"].as_str(),
                row["images"]["error"].as_str(),
            ) {
                let m = text(&row["method"]);
                s.push_str(&format!(
                    "<figure><img src=\"{}\" alt=\"{m} AO\"><figcaption>{m} @{}</figcaption></figure><figure><img src=\"{}\" alt=\"{m} error\"><figcaption>{m}: |error|, bar 0 → {HEAT_RANGE}</figcaption></figure>\n",
                    esc(ao),
                    text(&row["preset"]),
                    esc(err)
                ));
            }
        }
        s.push_str("</div>\n");
    }
    if let Some(plot) = t["plot"].as_str() {
        s.push_str(&format!(
            "<p><img src=\"{}\" alt=\"error against time, {id}\"></p>\n",
            esc(plot)
        ));
    }
    s.push_str("</section>\n");
    s
}

fn sweeps_section(results: &Value) -> String {
    let mut s = String::from(
        "<section id=\"complexity\"><h2>Measured complexity</h2><p>Each method's time against the size its cost is claimed to grow with; the exponent is the slope of a least-squares line through (ln size, ln seconds), each point the fastest of the repeats.</p><table id=\"sweeps\"><tr><th class=\"l\">method</th><th class=\"l\">preset</th><th class=\"l\">variable</th><th class=\"l\">timed</th><th class=\"l\">claimed</th><th>exponent</th><th class=\"l\">points (size: seconds)</th></tr>\n",
    );
    for sw in results["sweeps"].as_array().into_iter().flatten() {
        let pts: Vec<String> = sw["points"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|p| format!("{}: {}", p["size"], num(&p["seconds"], 5)))
            .collect();
        s.push_str(&format!(
            "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td></tr>\n",
            text(&sw["method"]),
            text(&sw["preset"]),
            text(&sw["variable"]),
            text(&sw["timed"]),
            text(&sw["claimed"]),
            num(&sw["exponent"], 2),
            esc(&pts.join(", ")),
        ));
    }
    s.push_str("</table>\n");
    for plot in results["sweep_plots"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "<p><img src=\"{}\" alt=\"time against {}\"></p>\n",
            text(&plot["file"]),
            text(&plot["variable"])
        ));
    }
    s.push_str("</section>\n");
    s
}

fn characters_section(results: &Value) -> String {
    let mut s = String::from("<section id=\"characters\"><h2>Pose models</h2><table><tr><th class=\"l\">character</th><th>vertices</th><th>training poses</th><th class=\"l\">held-out clip</th><th>training reference s</th><th class=\"l\">model</th><th>fit s</th><th>bytes</th><th>smaller than the training AO</th></tr>\n");
    for c in results["characters"].as_array().into_iter().flatten() {
        for m in c["models"].as_array().into_iter().flatten() {
            s.push_str(&format!(
                "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}×</td></tr>\n",
                text(&c["asset"]),
                c["vertices"],
                c["training_poses"],
                text(&c["test_clip"]),
                num(&c["training_reference_s"], 2),
                text(&m["model"]),
                num(&m["fit_s"], 3),
                m["bytes"],
                num(&m["ratio_to_training_ao"], 1),
            ));
        }
    }
    s.push_str("</table></section>\n");
    s
}

/// The whole page.
pub fn render(results: &Value) -> String {
    let m = &results["machine"];
    let mut s = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>aokit report ({})</title><style>{STYLE}</style></head><body>\n<h1>aokit report: ambient occlusion methods, measured</h1>\n<table class=\"meta\"><tr><th class=\"l\">aokit</th><td>{}</td></tr><tr><th class=\"l\">command</th><td><code>{}</code></td></tr><tr><th class=\"l\">suite</th><td>{} — {}</td></tr><tr><th class=\"l\">machine</th><td>{} ({} threads used, {} {})</td></tr><tr><th class=\"l\">date</th><td>{}</td></tr><tr><th class=\"l\">run time</th><td>{} s</td></tr></table>\n<p><a href=\"results.json\">results.json</a> holds every number on this page; <a href=\"table1.md\">table1.md</a> is Table 1 as Markdown.</p>\n",
        text(&results["suite"]["name"]),
        text(&results["version"]),
        text(&results["command"]),
        text(&results["suite"]["name"]),
        text(&results["suite"]["about"]),
        text(&m["summary"]),
        m["threads"],
        text(&m["os"]),
        text(&m["arch"]),
        text(&results["date"]),
        num(&results["seconds"], 1),
    );
    s.push_str("<h2 id=\"table-1\">Table 1, measured</h2>\n<p>Each cell: the report's claim → what this run measured. i, s, d: <b>+</b> when the method reproduces at least half of the effect on the suite (its captured fraction in brackets: 1 exact, 0 no better than ignoring the effect; i on the rigid-object scene, s on the meshes alone, d on a character's held-out poses against its rest-pose AO carried by the skin). p: <b>+</b> when preparing costs at least one frame's evaluation, <b>≪</b> at least 1 % of one. Per frame: evaluation (for image-space methods including aokit's software G-buffer), plus any re-preparation a frame forces; object-space methods on a deforming character re-precompute every frame. RMSE on the scene named, against the reference.</p>\n");
    s.push_str(&table1(results));
    let (ids, rows) = super::table1::errors_by_scene(results);
    s.push_str("<p>RMSE / max error against the reference of each method's representative preset, per table:</p><table id=\"errors\"><tr><th class=\"l\">method</th>");
    for id in &ids {
        s.push_str(&format!("<th><a href=\"#{0}\">{0}</a></th>", esc(id)));
    }
    s.push_str("</tr>\n");
    for (m, cells) in rows {
        s.push_str(&format!("<tr><td class=\"l\">{}</td>", esc(&m)));
        for c in cells {
            s.push_str(&format!("<td>{}</td>", esc(&c)));
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    s.push_str("<p>Contents: ");
    let links: Vec<String> = results["tables"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|t| {
            format!(
                "<a href=\"#{0}\">{1}</a>",
                text(&t["id"]),
                text(&t["title"])
            )
        })
        .collect();
    s.push_str(&links.join(" · "));
    s.push_str(" · <a href=\"#characters\">pose models</a> · <a href=\"#complexity\">complexity</a> · <a href=\"#parameters\">parameters</a></p>\n");
    for t in results["tables"].as_array().into_iter().flatten() {
        s.push_str(&table_section(t));
    }
    s.push_str(&characters_section(results));
    s.push_str(&sweeps_section(results));
    s.push_str(&format!(
        "<section id=\"parameters\"><h2>Parameters</h2><p>The suite's settings (each table lists its rows' parameters):</p><pre>{}</pre></section>\n</body></html>\n",
        esc(&serde_json::to_string_pretty(&results["suite"]).unwrap_or_default())
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn escapes_and_draws_every_table_from_the_results() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
        let results = json!({
            "version": "0", "command": "aokit report", "date": "d", "seconds": 1.0,
            "suite": {"name": "quick", "about": "x"},
            "machine": {"summary": "cpu, 2 cores", "threads": 2, "os": "linux", "arch": "x86_64"},
            "table1": [{"method": "discs", "title": "t", "survey": {"section": "3.1", "p": "≪", "i": "+", "s": "+", "d": "+"},
                        "p": {"symbol": "≪", "precompute_s": 0.01, "evaluate_s": 0.1, "memory_bytes": 5, "table": "self-a"},
                        "i": {"symbol": "-", "captured": 0.2}, "s": {"symbol": "+", "captured": 0.9}, "d": {"symbol": "n/a"},
                        "rmse": {"self-a": 0.0123}, "claimed_complexity": "O(n_v log n_v)", "complexity": []}],
            "tables": [{"id": "self-a", "title": "Self <a>", "about": "about", "receivers": "vertices", "judged_receivers": 10,
                        "reference": {"samples": 64, "seed": 1, "mean_std_error": 0.01, "rms_std_error": 0.02, "seconds": 1.0},
                        "effects": [{"effect": "self-occlusion", "receivers": 5}],
                        "images": {"reference": "images/self-a/reference.png"},
                        "plot": "plots/self-a.svg",
                        "rows": [{"method": "discs", "preset": "default", "representative": true, "params": {"passes": "2"},
                                  "rmse": 0.0123, "captured": {"self-occlusion": 0.9},
                                  "images": {"ao": "images/self-a/discs.png", "error": "images/self-a/discs.error.png"}}]}],
            "characters": [], "sweeps": [], "sweep_plots": [],
        });
        let html = render(&results);
        assert!(html.contains("<table id=\"table1\">"));
        assert!(html.contains("+ → - (0.20)") && html.contains("0.0123"));
        assert!(html.contains("Self &lt;a&gt;"), "titles are escaped");
        for img in [
            "images/self-a/reference.png",
            "images/self-a/discs.png",
            "images/self-a/discs.error.png",
            "plots/self-a.svg",
        ] {
            assert!(html.contains(&format!("src=\"{img}\"")), "{img}");
        }
        assert!(!html.contains("<script"), "a static page");
    }
}
