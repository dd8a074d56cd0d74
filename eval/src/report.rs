//! Aggregation over scenes, and the outputs: Markdown tables in the layout of the paper's
//! Tables 3 and 4, and an SVG plot of the downstream score against the pixel budget.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use crate::sim::RunResult;
use crate::spec::{Method, Task};

/// A mean over scenes with its 95 % bootstrap interval (percentiles of the means of scenes
/// resampled with replacement).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Stat {
    /// Mean over scenes.
    pub mean: f64,
    /// 2.5th percentile of the bootstrap means.
    pub lo: f64,
    /// 97.5th percentile of the bootstrap means.
    pub hi: f64,
    /// Scenes.
    pub n: usize,
}

/// One (task, method, budget) over scenes.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Cell {
    /// Task.
    pub task: Task,
    /// Method.
    pub method: Method,
    /// Budget.
    pub budget: f64,
    /// Downstream IoU (tracking) or word recall (text).
    pub score: Option<Stat>,
    /// Character accuracy (text).
    pub char_accuracy: Option<Stat>,
    /// Target-in-ROI rate.
    pub target_in_roi: Option<Stat>,
    /// Paired difference of the score with spatial downsampling, scene by scene.
    pub minus_spatial: Option<Stat>,
    /// Paired difference of the score with temporal downsampling, scene by scene.
    pub minus_temporal: Option<Stat>,
    /// Mean pixels read per frame, fraction of the sensor.
    pub pixels_read: f64,
    /// Scenes.
    pub scenes: usize,
}

fn key(b: f64) -> u64 {
    (b * 1e9).round() as u64
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Mean of `values` and its 95 % percentile-bootstrap interval from `resamples` resamples
/// drawn with a fixed seed (the same values always give the same interval).
pub fn bootstrap(values: &[f64], resamples: u32, seed: u64) -> Option<Stat> {
    let keyed: Vec<(u64, f64)> = values.iter().enumerate().map(|(i, &v)| (i as u64, v)).collect();
    bootstrap_by_scene(&keyed, resamples, seed)
}

/// [`bootstrap`] over scenes when a scene holds several values (footage: one per target),
/// `values` as `(scene, value)`: each resample draws whole scenes and takes the mean of the
/// values they hold, so the targets of one clip, which are not independent of each other,
/// are one draw. `Stat::n` counts scenes. With one value per scene it is [`bootstrap`], draw
/// for draw.
pub fn bootstrap_by_scene(values: &[(u64, f64)], resamples: u32, seed: u64) -> Option<Stat> {
    // Per scene, in order of first appearance: the sum and the count of its values.
    let mut scenes: Vec<(u64, f64, usize)> = Vec::new();
    for &(scene, v) in values {
        match scenes.iter_mut().find(|c| c.0 == scene) {
            Some(c) => {
                c.1 += v;
                c.2 += 1;
            }
            None => scenes.push((scene, v, 1)),
        }
    }
    let n = scenes.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().map(|v| v.1).sum::<f64>() / values.len() as f64;
    let mut state = splitmix(seed ^ 0x5eed);
    let mut means: Vec<f64> = (0..resamples.max(1))
        .map(|_| {
            let (mut sum, mut count) = (0.0, 0usize);
            for _ in 0..n {
                state = splitmix(state);
                let c = &scenes[(state % n as u64) as usize];
                sum += c.1;
                count += c.2;
            }
            sum / count as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    Some(Stat { mean, lo: at(0.025), hi: at(0.975), n })
}

fn score_of(r: &RunResult) -> Option<f64> {
    if r.task == Task::Text { r.text_recall } else { r.iou }
}

/// Means over scenes with their intervals, and the paired differences with the naive
/// baselines.
pub fn aggregate(results: &[RunResult], resamples: u32) -> Vec<Cell> {
    let mut groups: BTreeMap<(Task, Method, u64), Vec<&RunResult>> = BTreeMap::new();
    for r in results {
        groups.entry((r.task, r.method, key(r.budget))).or_default().push(r);
    }
    // Paired by scene and target (footage has several targets per scene).
    let by_seed = |task: Task, method: Method, b: u64| -> BTreeMap<(u64, Option<u32>), f64> {
        groups
            .get(&(task, method, b))
            .map(|rs| {
                rs.iter().filter_map(|r| score_of(r).map(|v| ((r.seed, r.target), v))).collect()
            })
            .unwrap_or_default()
    };
    groups
        .iter()
        .map(|(&(task, method, b), rs)| {
            let seed = splitmix(task as u64 * 131 + method as u64 * 7 + b);
            // Every interval is over scenes: the runs of one scene are drawn together.
            let values = |f: &dyn Fn(&RunResult) -> Option<f64>| -> Vec<(u64, f64)> {
                rs.iter().filter_map(|r| f(r).map(|v| (r.seed, v))).collect()
            };
            let mine = by_seed(task, method, b);
            let paired = |base: Method| -> Option<Stat> {
                if base == method {
                    return None;
                }
                let other = by_seed(task, base, b);
                let d: Vec<(u64, f64)> =
                    mine.iter().filter_map(|(s, v)| other.get(s).map(|o| (s.0, v - o))).collect();
                bootstrap_by_scene(&d, resamples, seed ^ base as u64)
            };
            let mut scenes: Vec<u64> = rs.iter().map(|r| r.seed).collect();
            scenes.sort_unstable();
            scenes.dedup();
            Cell {
                task,
                method,
                budget: rs[0].budget,
                score: bootstrap_by_scene(&values(&score_of), resamples, seed),
                char_accuracy: bootstrap_by_scene(
                    &values(&|r: &RunResult| r.char_accuracy),
                    resamples,
                    seed ^ 1,
                ),
                target_in_roi: bootstrap_by_scene(
                    &values(&|r: &RunResult| Some(r.target_in_roi)),
                    resamples,
                    seed ^ 2,
                ),
                minus_spatial: paired(Method::Spatial),
                minus_temporal: paired(Method::Temporal),
                pixels_read: rs.iter().map(|r| r.pixels_read).sum::<f64>() / rs.len() as f64,
                scenes: scenes.len(),
            }
        })
        .collect()
}

fn find(cells: &[Cell], task: Task, method: Method, budget: f64) -> Option<&Cell> {
    cells.iter().find(|c| c.task == task && c.method == method && key(c.budget) == key(budget))
}

/// `mean [lo, hi]`, or a dash.
fn fmt_stat(v: Option<Stat>) -> String {
    v.map_or("–".into(), |v| format!("{:.3} [{:.3}, {:.3}]", v.mean, v.lo, v.hi))
}

/// A signed difference with its interval, marked when the interval excludes 0.
fn fmt_diff(v: Option<Stat>) -> String {
    v.map_or("–".into(), |v| {
        let sure = if v.lo > 0.0 || v.hi < 0.0 { "*" } else { "" };
        format!("{:+.3} [{:+.3}, {:+.3}]{sure}", v.mean, v.lo, v.hi)
    })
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

fn metric(t: Task) -> &'static str {
    if t == Task::Text { "word recall" } else { "tracking IoU" }
}

/// Markdown: the paper-style tables (subjects at 1/8 like Table 3, tasks × budgets like
/// Table 4), every number with its 95 % bootstrap interval over scenes; the paired
/// differences with spatial and temporal downsampling; character accuracy; target-in-ROI.
pub fn markdown(cells: &[Cell], budgets: &[f64], methods: &[Method], tasks: &[Task]) -> String {
    let mut s = String::new();
    let mid = budgets
        .iter()
        .copied()
        .find(|b| key(*b) == key(0.125))
        .or_else(|| budgets.first().copied())
        .unwrap_or(0.125);
    let _ = writeln!(
        s,
        "Every number: mean over scenes [95 % bootstrap interval over scenes].\n\n### Tracking subjects at pixel budget {} (IoU ↑; like Table 3)\n",
        budget_name(mid)
    );
    table_head(&mut s, &["subject"], methods);
    for t in tasks.iter().filter(|t| t.is_tracking()) {
        let _ = write!(s, "| {} |", t.name());
        for m in methods {
            let _ = write!(s, " {} |", fmt_stat(find(cells, *t, *m, mid).and_then(|c| c.score)));
        }
        s.push('\n');
    }
    let _ = writeln!(s, "\n### Pixel-budget sensitivity (like Table 4)\n");
    table_head(&mut s, &["task", "budget"], methods);
    for t in tasks {
        for b in budgets {
            let _ = write!(s, "| {} ({}) | {} |", t.name(), metric(*t), budget_name(*b));
            for m in methods {
                let _ = write!(s, " {} |", fmt_stat(find(cells, *t, *m, *b).and_then(|c| c.score)));
            }
            s.push('\n');
        }
    }
    for (title, pick) in [
        ("minus spatial downsampling", (|c: &Cell| c.minus_spatial) as fn(&Cell) -> Option<Stat>),
        ("minus temporal downsampling", |c: &Cell| c.minus_temporal),
    ] {
        let _ = writeln!(
            s,
            "\n### Paired differences: method {title}, scene by scene (* the interval excludes 0)\n"
        );
        table_head(&mut s, &["task", "budget"], methods);
        for t in tasks {
            for b in budgets {
                let _ = write!(s, "| {} ({}) | {} |", t.name(), metric(*t), budget_name(*b));
                for m in methods {
                    let _ = write!(s, " {} |", fmt_diff(find(cells, *t, *m, *b).and_then(pick)));
                }
                s.push('\n');
            }
        }
    }
    if tasks.contains(&Task::Text) {
        let _ = writeln!(
            s,
            "\n### Text: character accuracy (1 - edit distance / length, best reading)\n"
        );
        table_head(&mut s, &["budget"], methods);
        for b in budgets {
            let _ = write!(s, "| {} |", budget_name(*b));
            for m in methods {
                let _ = write!(
                    s,
                    " {} |",
                    fmt_stat(find(cells, Task::Text, *m, *b).and_then(|c| c.char_accuracy))
                );
            }
            s.push('\n');
        }
    }
    let _ = writeln!(
        s,
        "\n### Target-in-ROI rate (fraction of frames with the target, or a scored word, wholly in full-resolution pixels)\n"
    );
    table_head(&mut s, &["task", "budget"], methods);
    for t in tasks {
        for b in budgets {
            let _ = write!(s, "| {} | {} |", t.name(), budget_name(*b));
            for m in methods {
                let _ = write!(
                    s,
                    " {} |",
                    fmt_stat(find(cells, *t, *m, *b).and_then(|c| c.target_in_roi))
                );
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
            if *t == Task::Text { "word recall" } else { "IoU" }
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
                    find(cells, *t, *m, *bv).and_then(|c| c.score).map(|v| v.mean).map(|v| {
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
            target: None,
            iou: (task != Task::Text).then_some(v),
            target_in_roi: v,
            text_recall: (task == Task::Text).then_some(v),
            char_accuracy: (task == Task::Text).then_some(v),
            text_read: 0,
            text_total: 0,
            reads: 0,
            pixels_read: budget,
            frames: 10,
        }
    }

    #[test]
    fn bootstrap_intervals_hold_the_mean_and_shrink_with_agreement() {
        let spread = bootstrap(&[0.1, 0.9, 0.2, 0.8, 0.5], 2000, 1).unwrap();
        assert!((spread.mean - 0.5).abs() < 1e-12);
        assert!(spread.lo < 0.5 && spread.hi > 0.5 && spread.hi - spread.lo > 0.2, "{spread:?}");
        let tight = bootstrap(&[0.5, 0.51, 0.49, 0.5, 0.5], 2000, 1).unwrap();
        assert!(tight.hi - tight.lo < 0.02, "{tight:?}");
        assert_eq!(bootstrap(&[0.1, 0.9, 0.2, 0.8, 0.5], 2000, 1), Some(spread), "seeded");
        assert_eq!(bootstrap(&[], 100, 1), None);
    }

    #[test]
    fn targets_of_one_scene_are_drawn_together() {
        // One value per scene: the same draws as `bootstrap`.
        let one: Vec<(u64, f64)> =
            [0.1, 0.9, 0.2, 0.8, 0.5].iter().enumerate().map(|(i, &v)| (i as u64 * 7, v)).collect();
        assert_eq!(
            bootstrap_by_scene(&one, 2000, 3),
            bootstrap(&[0.1, 0.9, 0.2, 0.8, 0.5], 2000, 3)
        );
        // Two scenes of five equal targets each: as uncertain as two values, not ten.
        let clustered: Vec<(u64, f64)> =
            (0..10).map(|i| (u64::from(i >= 5), if i < 5 { 0.2 } else { 0.8 })).collect();
        let by_scene = bootstrap_by_scene(&clustered, 2000, 3).unwrap();
        let by_run =
            bootstrap(&clustered.iter().map(|c| c.1).collect::<Vec<_>>(), 2000, 3).unwrap();
        assert_eq!(by_scene.n, 2);
        assert!((by_scene.mean - 0.5).abs() < 1e-12);
        assert!(by_scene.hi - by_scene.lo > 0.5, "{by_scene:?}");
        assert!(by_run.hi - by_run.lo < by_scene.hi - by_scene.lo, "{by_run:?}");
    }

    #[test]
    fn means_paired_differences_and_tables() {
        let rs = vec![
            r(Method::Fixed, Task::Ball, 0.125, 1, 0.2),
            r(Method::Fixed, Task::Ball, 0.125, 2, 0.4),
            r(Method::Spatial, Task::Ball, 0.125, 1, 0.1),
            r(Method::Spatial, Task::Ball, 0.125, 2, 0.1),
            r(Method::Spatial, Task::Text, 0.125, 1, 0.5),
        ];
        let cells = aggregate(&rs, 500);
        let c = find(&cells, Task::Ball, Method::Fixed, 0.125).unwrap();
        assert!((c.score.unwrap().mean - 0.3).abs() < 1e-12);
        assert_eq!(c.scenes, 2);
        let d = c.minus_spatial.unwrap();
        assert!(
            (d.mean - 0.2).abs() < 1e-12 && d.lo >= 0.1 - 1e-12 && d.hi <= 0.3 + 1e-12,
            "{d:?}"
        );
        assert!(c.minus_temporal.is_none());
        let md = markdown(
            &cells,
            &[0.125],
            &[Method::Fixed, Method::Spatial],
            &[Task::Ball, Task::Text],
        );
        assert!(md.contains("| ball | 0.300 ["), "{md}");
        assert!(md.contains("| text (word recall) | 1/8 | – | 0.500 [0.500, 0.500] |"), "{md}");
        assert!(md.contains("+0.200 [+0.100, +0.300]*"), "{md}");
        let svg = svg(&cells, &[0.125, 0.25], &[Method::Fixed], &[Task::Ball]);
        assert!(svg.starts_with("<svg") && svg.contains("polyline"));
    }
}
