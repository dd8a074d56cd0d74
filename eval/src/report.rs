//! Aggregation over scenes, and the outputs: Markdown tables in the layout of the paper's
//! Tables 3 and 4, and an SVG plot of the downstream score against the pixel budget.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use crate::sim::RunResult;
use crate::spec::{Method, Task};

/// Mean over scenes of one (task, method, budget).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Cell {
    /// Task.
    pub task: Task,
    /// Method.
    pub method: Method,
    /// Budget.
    pub budget: f64,
    /// Mean downstream IoU (tracking) or text recall (text).
    pub score: Option<f64>,
    /// Mean target-in-ROI rate.
    pub target_in_roi: f64,
    /// Mean pixels read per frame, fraction of the sensor.
    pub pixels_read: f64,
    /// Scenes averaged.
    pub scenes: usize,
}

fn key(b: f64) -> u64 {
    (b * 1e9).round() as u64
}

/// Means over scenes.
pub fn aggregate(results: &[RunResult]) -> Vec<Cell> {
    let mut groups: BTreeMap<(Task, Method, u64), Vec<&RunResult>> = BTreeMap::new();
    for r in results {
        groups.entry((r.task, r.method, key(r.budget))).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|((task, method, _), rs)| {
            let scores: Vec<f64> = rs
                .iter()
                .filter_map(|r| if task == Task::Text { r.text_recall } else { r.iou })
                .collect();
            let n = rs.len() as f64;
            Cell {
                task,
                method,
                budget: rs[0].budget,
                score: (!scores.is_empty())
                    .then(|| scores.iter().sum::<f64>() / scores.len() as f64),
                target_in_roi: rs.iter().map(|r| r.target_in_roi).sum::<f64>() / n,
                pixels_read: rs.iter().map(|r| r.pixels_read).sum::<f64>() / n,
                scenes: rs.len(),
            }
        })
        .collect()
}

fn find(cells: &[Cell], task: Task, method: Method, budget: f64) -> Option<&Cell> {
    cells.iter().find(|c| c.task == task && c.method == method && key(c.budget) == key(budget))
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.3}"))
}

fn budget_name(b: f64) -> String {
    let inv = 1.0 / b;
    if (inv - inv.round()).abs() < 1e-6 { format!("1/{}", inv.round()) } else { format!("{b:.3}") }
}

/// A Markdown table's header: the leading columns, then one right-aligned column per method.
fn table_head(s: &mut String, leading: &[&str], methods: &[Method]) {
    s.push('|');
    for c in leading {
        let _ = write!(s, " {c} |");
    }
    for m in methods {
        let _ = write!(s, " {} |", m.name());
    }
    s.push_str("\n|");
    for _ in leading {
        s.push_str(" --- |");
    }
    for _ in methods {
        s.push_str(" ---: |");
    }
    s.push('\n');
}

/// Markdown: per task, a table of methods × budgets (score, and target-in-ROI rate), then the
/// paper-style tables.
pub fn markdown(cells: &[Cell], budgets: &[f64], methods: &[Method], tasks: &[Task]) -> String {
    let mut s = String::new();
    let metric = |t: Task| if t == Task::Text { "text recall" } else { "tracking IoU" };
    // Table 3 layout: tracking subjects × methods at the middle budget (1/8 when present).
    let mid = budgets
        .iter()
        .copied()
        .find(|b| key(*b) == key(0.125))
        .or_else(|| budgets.first().copied())
        .unwrap_or(0.125);
    let _ = writeln!(
        s,
        "### Tracking subjects at pixel budget {} (IoU ↑; like Table 3)\n",
        budget_name(mid)
    );
    table_head(&mut s, &["subject"], methods);
    for t in tasks.iter().filter(|t| t.is_tracking()) {
        let _ = write!(s, "| {} |", t.name());
        for m in methods {
            let _ = write!(s, " {} |", fmt(find(cells, *t, *m, mid).and_then(|c| c.score)));
        }
        s.push('\n');
    }
    // Table 4 layout: task × budget, methods as columns.
    let _ = writeln!(s, "\n### Pixel-budget sensitivity (like Table 4)\n");
    table_head(&mut s, &["task", "budget"], methods);
    for t in tasks {
        for b in budgets {
            let _ = write!(s, "| {} ({}) | {} |", t.name(), metric(*t), budget_name(*b));
            for m in methods {
                let _ = write!(s, " {} |", fmt(find(cells, *t, *m, *b).and_then(|c| c.score)));
            }
            s.push('\n');
        }
    }
    let _ = writeln!(
        s,
        "\n### Target-in-ROI rate (fraction of frames with the target wholly in full-resolution pixels)\n"
    );
    table_head(&mut s, &["task", "budget"], methods);
    for t in tasks {
        for b in budgets {
            let _ = write!(s, "| {} | {} |", t.name(), budget_name(*b));
            for m in methods {
                let _ = write!(s, " {} |", fmt(find(cells, *t, *m, *b).map(|c| c.target_in_roi)));
            }
            s.push('\n');
        }
    }
    s
}

/// An SVG with one panel per task: score against budget, one line per method.
pub fn svg(cells: &[Cell], budgets: &[f64], methods: &[Method], tasks: &[Task]) -> String {
    const PW: f64 = 300.0;
    const PH: f64 = 220.0;
    const M: f64 = 40.0;
    let colours = [
        "#000000", "#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00", "#a65628", "#f781bf",
        "#999999", "#66c2a5",
    ];
    let width = M + tasks.len() as f64 * (PW + M);
    let height = PH + 2.0 * M + 20.0 * methods.len().div_ceil(5) as f64;
    let mut b: Vec<f64> = budgets.to_vec();
    b.sort_by(|x, y| x.total_cmp(y));
    let xs = |i: usize| if b.len() <= 1 { PW / 2.0 } else { i as f64 / (b.len() - 1) as f64 * PW };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for (ti, t) in tasks.iter().enumerate() {
        let ox = M + ti as f64 * (PW + M);
        let oy = M;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-size=\"13\">{} ({})</text>",
            ox + PW / 2.0,
            oy - 12.0,
            t.name(),
            if *t == Task::Text { "text recall" } else { "IoU" }
        );
        let _ = writeln!(
            s,
            "<rect x=\"{ox}\" y=\"{oy}\" width=\"{PW}\" height=\"{PH}\" fill=\"none\" stroke=\"#888\"/>"
        );
        for k in 0..=5 {
            let y = oy + PH - k as f64 / 5.0 * PH;
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{:.1}</text>",
                ox - 4.0,
                y + 4.0,
                k as f64 / 5.0
            );
        }
        for (i, bv) in b.iter().enumerate() {
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                ox + xs(i),
                oy + PH + 14.0,
                budget_name(*bv)
            );
        }
        for (mi, m) in methods.iter().enumerate() {
            let pts: Vec<String> = b
                .iter()
                .enumerate()
                .filter_map(|(i, bv)| {
                    find(cells, *t, *m, *bv).and_then(|c| c.score).map(|v| {
                        format!("{:.1},{:.1}", ox + xs(i), oy + PH - v.clamp(0.0, 1.0) * PH)
                    })
                })
                .collect();
            if pts.is_empty() {
                continue;
            }
            let c = colours[mi % colours.len()];
            let _ = writeln!(
                s,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"2\"/>",
                pts.join(" ")
            );
        }
    }
    for (mi, m) in methods.iter().enumerate() {
        let x = M + (mi % 5) as f64 * 120.0;
        let y = M + PH + 36.0 + (mi / 5) as f64 * 18.0;
        let c = colours[mi % colours.len()];
        let _ = writeln!(
            s,
            "<line x1=\"{x}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{c}\" stroke-width=\"3\"/><text x=\"{}\" y=\"{}\">{}</text>",
            x + 20.0,
            x + 26.0,
            y + 4.0,
            m.name()
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(method: Method, task: Task, budget: f64, seed: u64, v: f64) -> RunResult {
        RunResult {
            seed,
            budget,
            method,
            task,
            iou: (task != Task::Text).then_some(v),
            target_in_roi: v,
            text_recall: (task == Task::Text).then_some(v),
            text_read: 0,
            text_total: 0,
            pixels_read: budget,
            frames: 10,
        }
    }

    #[test]
    fn means_over_scenes_and_tables() {
        let rs = vec![
            r(Method::Fixed, Task::Ball, 0.125, 1, 0.2),
            r(Method::Fixed, Task::Ball, 0.125, 2, 0.4),
            r(Method::Spatial, Task::Text, 0.125, 1, 0.5),
        ];
        let cells = aggregate(&rs);
        let c = find(&cells, Task::Ball, Method::Fixed, 0.125).unwrap();
        assert!((c.score.unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(c.scenes, 2);
        let md = markdown(
            &cells,
            &[0.125],
            &[Method::Fixed, Method::Spatial],
            &[Task::Ball, Task::Text],
        );
        assert!(md.contains("| ball | 0.300 | – |"), "{md}");
        assert!(md.contains("| text (text recall) | 1/8 | – | 0.500 |"), "{md}");
        let svg = svg(&cells, &[0.125, 0.25], &[Method::Fixed], &[Task::Ball]);
        assert!(svg.starts_with("<svg") && svg.contains("polyline"));
    }
}
