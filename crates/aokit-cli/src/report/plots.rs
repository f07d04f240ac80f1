//! Plots as SVG (plotters' SVG backend: text stays text, so no font files are needed): error
//! against time per table, with its Pareto front, and the complexity sweeps on log-log axes.

use plotters::prelude::*;
use serde_json::Value;

const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A stable colour per method name.
fn colour(method: &str, methods: &[String]) -> RGBColor {
    let k = methods.iter().position(|m| m == method).unwrap_or(0);
    COLOURS[k % COLOURS.len()]
}

/// A log axis range covering `values` with a margin (positive values only).
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| *v > 0.0 && v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.1..1.0;
    }
    if hi <= lo * 1.01 {
        return lo / 2.0..hi * 2.0;
    }
    lo / 1.6..hi * 1.6
}

/// A log axis's label: only at powers of ten (the sub-decade ticks crowd the axis otherwise).
fn decade_label(x: &f64) -> String {
    let k = x.log10();
    if (k - k.round()).abs() > 1e-6 {
        return String::new();
    }
    let k = k.round() as i32;
    if (0..=6).contains(&k) {
        format!("{}", 10f64.powi(k))
    } else {
        format!("1e{k}")
    }
}

fn to_err(e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow::anyhow!("plot: {e:?}")
}

/// The points of a table that no other point beats on both time and error.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut sorted: Vec<(f64, f64)> = points.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in sorted {
        if front.last().is_none_or(|l| p.1 < l.1) {
            front.push(p);
        }
    }
    front
}

/// RMSE against per-frame time for every row of `table`, one colour per method, the Pareto
/// front as a line.
pub fn error_against_time(table: &Value) -> anyhow::Result<String> {
    let rows: Vec<&Value> = table["rows"].as_array().into_iter().flatten().collect();
    let pts: Vec<(String, String, f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            Some((
                r["method"].as_str()?.to_string(),
                r["preset"].as_str()?.to_string(),
                r["evaluate_s"].as_f64()?.max(1e-7),
                r["rmse"].as_f64()?.max(1e-5),
            ))
        })
        .collect();
    let mut methods: Vec<String> = pts.iter().map(|p| p.0.clone()).collect();
    methods.dedup();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(to_err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{}: error against time",
                    table["title"].as_str().unwrap_or("")
                ),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(
                log_range(pts.iter().map(|p| p.2)).log_scale(),
                log_range(pts.iter().map(|p| p.3)).log_scale(),
            )
            .map_err(to_err)?;
        chart
            .configure_mesh()
            .x_desc("seconds per frame")
            .y_desc("RMSE against the reference")
            .x_label_formatter(&decade_label)
            .y_label_formatter(&decade_label)
            .draw()
            .map_err(to_err)?;
        let front = pareto_front(&pts.iter().map(|p| (p.2, p.3)).collect::<Vec<_>>());
        chart
            .draw_series(LineSeries::new(front, BLACK.mix(0.35).stroke_width(1)))
            .map_err(to_err)?;
        for m in &methods {
            let c = colour(m, &methods);
            let mine: Vec<&(String, String, f64, f64)> = pts.iter().filter(|p| &p.0 == m).collect();
            chart
                .draw_series(mine.iter().map(|p| {
                    EmptyElement::at((p.2, p.3))
                        + Circle::new((0, 0), 4, c.filled())
                        + Text::new(p.1.clone(), (6, -6), ("sans-serif", 10).into_font())
                }))
                .map_err(to_err)?
                .label(m.clone())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(to_err)?;
        root.present().map_err(to_err)?;
    }
    Ok(svg)
}

/// One method's sweep: name, (size, seconds) points, fitted exponent.
type Series = (String, Vec<(f64, f64)>, Option<f64>);

/// Seconds against size for every sweep of `variable`, with each fitted line.
pub fn sweep(variable: &str, sweeps: &[&Value]) -> anyhow::Result<String> {
    let series: Vec<Series> = sweeps
        .iter()
        .map(|s| {
            let pts = s["points"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|p| Some((p["size"].as_f64()?, p["seconds"].as_f64()?.max(1e-7))))
                .collect();
            (
                s["method"].as_str().unwrap_or("").to_string(),
                pts,
                s["exponent"].as_f64(),
            )
        })
        .collect();
    let methods: Vec<String> = series.iter().map(|s| s.0.clone()).collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(to_err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("time against {variable}"), ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(
                log_range(series.iter().flat_map(|s| s.1.iter().map(|p| p.0))).log_scale(),
                log_range(series.iter().flat_map(|s| s.1.iter().map(|p| p.1))).log_scale(),
            )
            .map_err(to_err)?;
        chart
            .configure_mesh()
            .x_desc(variable)
            .y_desc("seconds")
            .x_label_formatter(&decade_label)
            .y_label_formatter(&decade_label)
            .draw()
            .map_err(to_err)?;
        for (m, pts, k) in &series {
            let c = colour(m, &methods);
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(to_err)?
                .label(match k {
                    Some(k) => format!("{m}: exponent {k:.2}"),
                    None => m.clone(),
                })
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(to_err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(to_err)?;
        root.present().map_err(to_err)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn labels_only_at_decades() {
        assert_eq!(decade_label(&1000.0), "1000");
        assert_eq!(decade_label(&0.01), "1e-2");
        assert_eq!(decade_label(&2000.0), "");
    }

    #[test]
    fn the_front_keeps_what_nothing_beats() {
        let front = pareto_front(&[(1.0, 0.5), (2.0, 0.6), (3.0, 0.1), (0.5, 0.9)]);
        assert_eq!(front, vec![(0.5, 0.9), (1.0, 0.5), (3.0, 0.1)]);
    }

    #[test]
    fn plots_are_svg_with_their_labels() {
        let table = json!({"title": "T", "rows": [
            {"method": "a", "preset": "p1", "evaluate_s": 0.01, "rmse": 0.05},
            {"method": "b", "preset": "p2", "evaluate_s": 0.1, "rmse": 0.01},
        ]});
        let svg = error_against_time(&table).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("p1") && svg.contains("RMSE"));
        let s = json!({"method": "a", "exponent": 1.0, "points": [
            {"size": 10, "seconds": 0.1}, {"size": 100, "seconds": 1.0}]});
        let svg = sweep("vertices", &[&s]).unwrap();
        assert!(svg.contains("exponent 1.00"), "{svg}");
    }
}
