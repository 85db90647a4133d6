//! PNG figures of the tracking experiment: Fig. 2 of the paper (d(t) per
//! policy) and a picture of the scene. Text uses the DejaVu Sans font shipped
//! in `assets/fonts` (no system fonts needed).

use crate::error::{Error, Result};
use crate::model::arm::joint_points;
use crate::scenario::Scenario;
use crate::tracking::simulate::{Policy, Run, RunTrace};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

fn fonts() {
    static REGISTER: Once = Once::new();
    REGISTER.call_once(|| {
        // The font is valid: it ships with the crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draws the legend of `chart` at `position`.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    size: u32,
    path: &Path,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .label_font(("sans-serif", size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(|e| out_err(path, e))
}

fn out_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output { path: path.to_path_buf(), message: e.to_string() }
}

/// A titled 1000×600 chart with labelled axes over `x` × `y`.
struct Axes<'t> {
    title: &'t str,
    x: &'t str,
    y: &'t str,
}

type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

impl Axes<'_> {
    /// Clears `root` and draws the caption, mesh and axis labels.
    fn draw<'a>(
        &self,
        root: &DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>,
        path: &Path,
        x: std::ops::Range<f64>,
        y: std::ops::Range<f64>,
    ) -> Result<Chart<'a>> {
        root.fill(&WHITE).map_err(|e| out_err(path, e))?;
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 24))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(70)
            .build_cartesian_2d(x, y)
            .map_err(|e| out_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc(self.x)
            .y_desc(self.y)
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(|e| out_err(path, e))?;
        Ok(chart)
    }
}

fn color(p: Policy) -> RGBColor {
    match p {
        Policy::Fixed => RGBColor(200, 50, 50),
        Policy::Random => RGBColor(150, 150, 150),
        Policy::Greedy => RGBColor(40, 110, 200),
        Policy::Exhaustive => RGBColor(30, 160, 80),
        Policy::Exact => RGBColor(140, 60, 170),
        Policy::Truth => RGBColor(230, 140, 20),
    }
}

/// `d(t)` of eq. 35 per policy over time: the mean over runs, with the band
/// between the 25th and 75th percentile when there are several runs.
pub fn fig2(path: &Path, runs: &[RunTrace], title: &str) -> Result<()> {
    fonts();
    let steps = runs.iter().map(|r| r.d.len()).max().unwrap_or(1);
    let policies: Vec<Policy> = Policy::EVERY.into_iter().filter(|p| runs.iter().any(|r| r.policy == *p)).collect();
    let mut curves = Vec::new();
    let mut y_max: f64 = 0.0;
    for &p in &policies {
        let mine: Vec<&RunTrace> = runs.iter().filter(|r| r.policy == p).collect();
        let mut mean = Vec::with_capacity(steps);
        let mut band = Vec::with_capacity(steps);
        for t in 0..steps {
            let mut v: Vec<f64> = mine.iter().filter_map(|r| r.d.get(t).copied()).collect();
            v.sort_by(f64::total_cmp);
            let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
            let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            mean.push((t as f64, m));
            band.push((t as f64, q(0.25), q(0.75)));
            y_max = y_max.max(if mine.len() > 1 { q(0.75) } else { m });
        }
        curves.push((p, mine.len(), mean, band));
    }
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    let axes = Axes { title, x: "time step t", y: "d(t) = Σ_i position error (eq. 35)" };
    let mut chart = axes.draw(&root, path, 0f64..(steps - 1).max(1) as f64, 0f64..(y_max * 1.05).max(1e-6))?;
    for (p, count, mean, band) in &curves {
        let c = color(*p);
        if *count > 1 {
            let mut poly: Vec<(f64, f64)> = band.iter().map(|&(t, lo, _)| (t, lo)).collect();
            poly.extend(band.iter().rev().map(|&(t, _, hi)| (t, hi)));
            chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18)))).map_err(|e| out_err(path, e))?;
        }
        let label = if *count > 1 {
            format!("{} (mean of {count} runs, band 25–75%)", p.name())
        } else {
            p.name().to_string()
        };
        chart
            .draw_series(LineSeries::new(mean.iter().copied(), c.stroke_width(2)))
            .map_err(|e| out_err(path, e))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight, 16, path)?;
    root.present().map_err(|e| out_err(path, e))
}

/// Coverage over time per policy: the share of objects with some reported
/// estimate within the coverage radius, the mean over runs, smoothed over a
/// window of 1/50 of the run (at least one step).
pub fn coverage(path: &Path, runs: &[RunTrace], objects: usize, title: &str) -> Result<()> {
    fonts();
    let steps = runs.iter().map(|r| r.any_covered.len()).max().unwrap_or(1);
    let window = (steps / 50).max(1);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    let axes = Axes { title, x: "time step t", y: "objects covered (some estimate within r)" };
    let mut chart = axes.draw(&root, path, 0f64..(steps - 1).max(1) as f64, 0f64..1.05)?;
    for p in Policy::EVERY {
        let mine: Vec<&RunTrace> = runs.iter().filter(|r| r.policy == p).collect();
        if mine.is_empty() {
            continue;
        }
        let share: Vec<f64> = (0..steps)
            .map(|t| {
                let v: Vec<f64> = mine
                    .iter()
                    .filter_map(|r| r.any_covered.get(t))
                    .map(|&c| c as f64 / objects.max(1) as f64)
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            })
            .collect();
        let smooth: Vec<(f64, f64)> = (0..steps)
            .map(|t| {
                let lo = t.saturating_sub(window / 2);
                let hi = (t + window / 2 + 1).min(steps);
                (t as f64, share[lo..hi].iter().sum::<f64>() / (hi - lo) as f64)
            })
            .collect();
        let c = color(p);
        chart
            .draw_series(LineSeries::new(smooth, c.stroke_width(2)))
            .map_err(|e| out_err(path, e))?
            .label(format!("{} ({} run{})", p.name(), mine.len(), if mine.len() == 1 { "" } else { "s" }))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight, 16, path)?;
    root.present().map_err(|e| out_err(path, e))
}

/// The scene of one run: the walls, the arm bases, the arms at a few
/// instants, and the true (solid) and estimated (dotted) object paths.
pub fn scene(path: &Path, scenario: &Scenario, run: &Run) -> Result<()> {
    fonts();
    let [xmin, ymin, xmax, ymax] = scenario.walls;
    let mut lo = [xmin, ymin];
    let mut hi = [xmax, ymax];
    for s in &scenario.sensors {
        let reach: f64 = s.links.iter().sum();
        lo = [lo[0].min(s.base[0] - reach), lo[1].min(s.base[1] - reach)];
        hi = [hi[0].max(s.base[0] + reach), hi[1].max(s.base[1] + reach)];
    }
    let pad = 0.05 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let (w, h) = (hi[0] - lo[0] + 2.0 * pad, hi[1] - lo[1] + 2.0 * pad);
    let px = 800.0;
    let size = ((px * (w / h).min(2.0)) as u32, px as u32);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| out_err(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("scene: {} policy, run {}", run.policy.name(), run.run), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d((lo[0] - pad)..(hi[0] + pad), (lo[1] - pad)..(hi[1] + pad))
        .map_err(|e| out_err(path, e))?;
    chart.configure_mesh().disable_mesh().label_style(("sans-serif", 14)).draw().map_err(|e| out_err(path, e))?;
    let walls = vec![(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax), (xmin, ymin)];
    chart.draw_series(std::iter::once(PathElement::new(walls, BLACK.stroke_width(2)))).map_err(|e| out_err(path, e))?;
    let palette = [RGBColor(200, 50, 50), RGBColor(40, 110, 200), RGBColor(30, 160, 80), RGBColor(180, 120, 20)];
    let n = run.steps.first().map_or(0, |s| s.truth.len());
    for i in 0..n {
        let c = palette[i % palette.len()];
        let truth: Vec<(f64, f64)> = run.steps.iter().map(|s| (s.truth[i][0], s.truth[i][1])).collect();
        let est: Vec<(f64, f64)> = run.steps.iter().map(|s| (s.estimate[i][0], s.estimate[i][1])).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(truth, c.stroke_width(2))))
            .map_err(|e| out_err(path, e))?
            .label(format!("object {i}: true (line), estimated (dots)"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
        chart
            .draw_series(est.iter().step_by(2).map(|&p| Circle::new(p, 2, c.mix(0.6).filled())))
            .map_err(|e| out_err(path, e))?;
    }
    // Arms at five instants, darker later.
    let k = run.steps.len();
    let instants: Vec<usize> = (0..5).map(|q| q * (k - 1) / 4).collect();
    for (q, &t) in instants.iter().enumerate() {
        let shade = 200 - (q as u8) * 40;
        let c = RGBColor(shade, shade, shade);
        for (j, s) in scenario.sensors.iter().enumerate() {
            let (points, heading) = joint_points(s.base, s.base_heading, s.links, run.steps[t].joints[j]);
            let pts: Vec<(f64, f64)> = points.iter().map(|p| (p[0], p[1])).collect();
            let tip = points[3];
            let view = vec![(tip[0], tip[1]), (tip[0] + 0.08 * heading.cos(), tip[1] + 0.08 * heading.sin())];
            chart
                .draw_series(std::iter::once(PathElement::new(pts, c.stroke_width(3))))
                .map_err(|e| out_err(path, e))?;
            chart
                .draw_series(std::iter::once(PathElement::new(view, RGBColor(230, 150, 0).stroke_width(2))))
                .map_err(|e| out_err(path, e))?;
        }
    }
    chart
        .draw_series(scenario.sensors.iter().map(|s| {
            Rectangle::new([(s.base[0] - 0.02, s.base[1] - 0.02), (s.base[0] + 0.02, s.base[1] + 0.02)], BLACK.filled())
        }))
        .map_err(|e| out_err(path, e))?
        .label("arm bases; arms at 5 instants (darker = later), camera axis in orange")
        .legend(|(x, y)| Rectangle::new([(x, y - 4), (x + 8, y + 4)], BLACK.filled()));
    legend(&mut chart, SeriesLabelPosition::LowerRight, 14, path)?;
    root.present().map_err(|e| out_err(path, e))
}

/// Overlaid histograms of several named samples on shared bins (step
/// outlines, so overlaps stay readable): the greedy-gap study and the
/// tactile trials' error distributions.
pub fn histograms(path: &Path, title: &str, x_label: &str, series: &[(&str, Vec<f64>)], bins: usize) -> Result<()> {
    fonts();
    let finite = || series.iter().flat_map(|(_, v)| v.iter().copied().filter(|x| x.is_finite()));
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (lo.min(0.0) - 0.5, lo.max(0.0) + 0.5) };
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let counts: Vec<Vec<f64>> = series
        .iter()
        .map(|(_, v)| {
            let mut c = vec![0.0; bins];
            let n = v.iter().filter(|x| x.is_finite()).count().max(1) as f64;
            for &x in v.iter().filter(|x| x.is_finite()) {
                c[(((x - lo) / width) as usize).min(bins - 1)] += 1.0 / n;
            }
            c
        })
        .collect();
    let y_max = counts.iter().flatten().fold(0.0f64, |m, &v| m.max(v));
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    let axes = Axes { title, x: x_label, y: "fraction of samples" };
    let mut chart = axes.draw(&root, path, lo..hi, 0f64..(y_max * 1.1).max(1e-6))?;
    let palette = [RGBColor(40, 110, 200), RGBColor(30, 160, 80), RGBColor(200, 50, 50), RGBColor(150, 150, 150)];
    for (k, ((name, v), c)) in series.iter().zip(&counts).enumerate() {
        let color = palette[k % palette.len()];
        let mut outline = vec![(lo, 0.0)];
        for (b, &h) in c.iter().enumerate() {
            outline.push((lo + b as f64 * width, h));
            outline.push((lo + (b + 1) as f64 * width, h));
        }
        outline.push((hi, 0.0));
        chart
            .draw_series(std::iter::once(Polygon::new(outline.clone(), color.mix(0.15))))
            .map_err(|e| out_err(path, e))?;
        chart
            .draw_series(std::iter::once(PathElement::new(outline, color.stroke_width(2))))
            .map_err(|e| out_err(path, e))?
            .label(format!("{name} ({} samples)", v.len()))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft, 16, path)?;
    root.present().map_err(|e| out_err(path, e))
}
