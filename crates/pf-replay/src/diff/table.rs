//! The readable report on stdout: one row per run, as `evo_res` shows them.

use std::fmt::Write as _;

use pf_eval::stats::Stats;

use super::report::{Report, RunReport};

/// Left-aligned first column, right-aligned numbers, two spaces between columns.
fn grid(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut width: Vec<usize> = header.iter().map(|h| h.len()).collect();
    for row in rows {
        for (w, cell) in width.iter_mut().zip(row) {
            *w = (*w).max(cell.len());
        }
    }
    let line = |cells: &mut dyn Iterator<Item = &str>| {
        let mut s = String::new();
        for (i, (cell, w)) in cells.zip(&width).enumerate() {
            if i == 0 {
                let _ = write!(s, "{cell:<w$}");
            } else {
                let _ = write!(s, "  {cell:>w$}");
            }
        }
        s.trim_end().to_owned() + "\n"
    };
    let mut out = line(&mut header.iter().copied());
    for row in rows {
        out += &line(&mut row.iter().map(String::as_str));
    }
    out
}

const STAT_COLUMNS: [&str; 8] = ["rmse", "mean", "median", "std", "min", "max", "sse", "p95"];

fn stat_cells(s: &Stats) -> Vec<String> {
    [s.rmse, s.mean, s.median, s.std, s.min, s.max, s.sse, s.p95]
        .iter()
        .map(|v| format!("{v:.6}"))
        .collect()
}

/// One row of statistics per run, after a count column (`count_header`).
fn stats_table(
    title: &str,
    report: &Report,
    count_header: &str,
    stats: impl Fn(&RunReport) -> Option<(usize, Stats)>,
) -> String {
    let mut header = vec!["run", count_header];
    header.extend(STAT_COLUMNS);
    let rows: Vec<Vec<String>> = report
        .runs
        .iter()
        .map(|r| {
            let mut row = vec![r.name.clone()];
            match stats(r) {
                Some((n, s)) => {
                    row.push(n.to_string());
                    row.extend(stat_cells(&s));
                }
                None => row.extend(["0".into(), "(the run travels less than one delta)".into()]),
            }
            row
        })
        .collect();
    format!("{title}\n{}", grid(&header, &rows))
}

/// The whole report as text.
pub fn render(report: &Report) -> String {
    let s = &report.settings;
    let mut out = String::new();
    let r = &report.reference;
    let _ = writeln!(out, "reference: {} {} ({} poses)", r.path, r.topic, r.poses);
    let _ = writeln!(
        out,
        "matching: log time, nearest within {} s (as evo_ape --t_max_diff {}); {}",
        s.max_dt_s,
        s.max_dt_s,
        if s.align {
            "run aligned to the reference (rigid 2-D Umeyama, as evo -a)"
        } else {
            "no alignment"
        }
    );
    out.push('\n');
    let header = [
        "run",
        "topic",
        "poses",
        "matched",
        "ref unmatched",
        "run unmatched",
        "repeated",
        "max |dt| s",
    ];
    let rows: Vec<Vec<String>> = report
        .runs
        .iter()
        .map(|run| {
            let a = &run.association;
            vec![
                run.name.clone(),
                run.source.topic.clone(),
                run.source.poses.to_string(),
                a.matched.to_string(),
                a.ref_unmatched.to_string(),
                a.run_unmatched.to_string(),
                a.repeated_partners.to_string(),
                format!("{:.6}", a.max_abs_dt_s),
            ]
        })
        .collect();
    out += &grid(&header, &rows);
    if s.align {
        out.push('\n');
        let rows: Vec<Vec<String>> = report
            .runs
            .iter()
            .filter_map(|run| {
                let a = run.alignment.as_ref()?;
                Some(vec![
                    run.name.clone(),
                    format!("{:.6}", a.rotation_deg),
                    format!("{:.6}", a.translation_m[0]),
                    format!("{:.6}", a.translation_m[1]),
                ])
            })
            .collect();
        out += "alignment applied to the run\n";
        out += &grid(&["run", "rotation deg", "tx m", "ty m"], &rows);
    }
    out.push('\n');
    out += &stats_table("APE translation (m)", report, "pairs", |r| {
        Some((r.association.matched, r.ape_translation_m))
    });
    out.push('\n');
    out += &stats_table("APE heading (deg)", report, "pairs", |r| {
        Some((r.association.matched, r.ape_heading_deg))
    });
    out.push('\n');
    out += &stats_table(
        &format!("RPE translation (m) per {} m travelled", s.rpe_delta_m),
        report,
        "pairs",
        |r| r.rpe.as_ref().map(|p| (p.pairs, p.translation_m)),
    );
    out.push('\n');
    out += &stats_table(
        &format!("RPE rotation (deg) per {} m travelled", s.rpe_delta_m),
        report,
        "pairs",
        |r| r.rpe.as_ref().map(|p| (p.pairs, p.rotation_deg)),
    );
    out.push('\n');
    out += "what differs from the reference (pf.params)\n";
    for run in &report.runs {
        let _ = writeln!(out, "  {}: {}", run.name, provenance_line(run));
    }
    if let Some(tol) = s.tolerance_m {
        out.push('\n');
        let _ = writeln!(out, "tolerance: APE translation rmse <= {tol} m");
        for run in &report.runs {
            let verdict = if run.within_tolerance == Some(true) {
                "within"
            } else {
                "BEYOND"
            };
            let _ = writeln!(
                out,
                "  {}: {verdict} ({:.6} m)",
                run.name, run.ape_translation_m.rmse
            );
        }
    }
    out
}

fn provenance_line(run: &RunReport) -> String {
    let p = &run.provenance;
    match (p.reference_has_params, p.run_has_params) {
        (false, false) => return "neither file has a pf.params record".into(),
        (true, false) => return "the run has no pf.params record".into(),
        (false, true) => {
            return format!(
                "the reference has no pf.params record (run seed {})",
                p.run_seed.as_deref().unwrap_or("?")
            );
        }
        (true, true) => {}
    }
    let mut parts = Vec::new();
    let seed = |s: &Option<String>| s.clone().unwrap_or_else(|| "?".into());
    if p.seed_differs {
        parts.push(format!(
            "seed {} -> {}",
            seed(&p.reference_seed),
            seed(&p.run_seed)
        ));
    } else {
        parts.push(format!("same seed {}", seed(&p.run_seed)));
    }
    if p.changed.is_empty() {
        parts.push("same parameters".into());
    }
    for c in &p.changed {
        let side = |v: &Option<String>| v.clone().unwrap_or_else(|| "(absent)".into());
        parts.push(format!(
            "{} {} -> {}",
            c.key,
            side(&c.reference),
            side(&c.run)
        ));
    }
    if p.input_differs {
        parts.push("DIFFERENT input recording (input_sha256)".into());
    }
    if p.tool_differs {
        parts.push("different tool version".into());
    }
    parts.join("; ")
}
