//! The summary table printed by `diptych compare`; its columns (headers,
//! metrics and formats) are also those of the sweep's `report.html`.

use crate::results::ComparisonResult;

/// A column: header, the summary entry it shows (mean over runs), its format.
pub(crate) type Column = (&'static str, &'static str, fn(f64) -> String);

pub(crate) const COLUMNS: &[Column] = &[
    ("ATE m", "ate_rmse_m", |v| format!("{v:.3}")),
    ("RPE m", "rpe_trans_rmse_m", |v| format!("{v:.3}")),
    ("RPE rad", "rpe_rot_rmse_rad", |v| format!("{v:.4}")),
    ("map m", "map_rmse_m", |v| format!("{v:.3}")),
    ("missed", "map_missed", |v| format!("{v:.1}")),
    ("spurious", "map_spurious", |v| format!("{v:.1}")),
    ("NEES", "nees_mean", |v| {
        if v.abs() < 1e4 {
            format!("{v:.2}")
        } else {
            format!("{v:.2e}")
        }
    }),
    ("assoc", "association_accuracy", |v| format!("{v:.3}")),
    ("ms/step", "time_mean_s", |v| format!("{:.3}", v * 1e3)),
    ("p99 ms", "time_p99_s", |v| format!("{:.3}", v * 1e3)),
    ("cost", "graph_cost", |v| format!("{v:.1}")),
];

/// A fixed-width table, one row per estimator: the mean over runs of each
/// metric (`-` where it is not available), the ATE's median over runs in
/// parentheses; with a time limit, the runs timed out; when run
/// sequentially, the mean peak memory per run; then the source, runs and
/// notes.
pub fn summary_table(result: &ComparisonResult) -> String {
    let limited = result.config.time_limit.is_some();
    let metered = result.config.sequential;
    let mut header: Vec<String> = std::iter::once("estimator".to_string())
        .chain(COLUMNS.iter().map(|(h, _, _)| h.to_string()))
        .collect();
    if limited {
        header.push("timed out".into());
    }
    if metered {
        header.push("peak MiB".into());
    }
    let mut rows: Vec<Vec<String>> = vec![header];
    for s in result.summaries() {
        let mut row = vec![s.estimator.to_string()];
        for (_, key, format) in COLUMNS {
            let mut cell = s
                .mean
                .get(*key)
                .map_or_else(|| "-".to_string(), |v| format(*v));
            if *key == "ate_rmse_m"
                && let Some(m) = s.median.get(*key)
            {
                cell.push_str(&format!(" ({})", format(*m)));
            }
            row.push(cell);
        }
        if limited {
            row.push(format!("{}/{}", s.timed_out, s.runs));
        }
        if metered {
            row.push(s.mean.get("peak_memory_bytes").map_or_else(
                || "-".to_string(),
                |b| format!("{:.1}", b / f64::from(1u32 << 20)),
            ));
        }
        rows.push(row);
    }
    let mut out = format!(
        "{}: {} steps, {} run(s), seed {}, noise scale {}, {:?} association\n",
        result.source,
        result.steps,
        result.config.runs,
        result.config.seed,
        result.config.noise_scale,
        result.config.association.rule
    );
    out.push_str(&fixed_width(&rows));
    out.push_str("ATE: mean over runs (median); other columns: mean over runs.\n");
    if metered {
        out.push_str(
            "peak MiB: rise of the resident high-water mark while the estimator ran alone \
             (a lower bound of its own peak).\n",
        );
    }
    if let Some(bytes) = result.process_peak_memory_bytes {
        out.push_str(&format!(
            "process peak resident memory: {:.1} MiB (all estimators and runs)\n",
            bytes as f64 / f64::from(1u32 << 20)
        ));
    }
    for note in &result.notes {
        out.push_str(&format!("note: {note}\n"));
    }
    out
}

/// `rows` as fixed-width text: the first row a header underlined with
/// dashes, the first column left-aligned, the others right-aligned.
pub(crate) fn fixed_width(rows: &[Vec<String>]) -> String {
    let Some(first) = rows.first() else {
        return String::new();
    };
    let widths: Vec<usize> = (0..first.len())
        .map(|c| rows.iter().map(|r| r[c].len()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for (i, row) in rows.iter().enumerate() {
        let cells: Vec<String> = row
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(c, (cell, w))| {
                if c == 0 {
                    format!("{cell:<w$}")
                } else {
                    format!("{cell:>w$}")
                }
            })
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
        if i == 0 {
            let total = widths.iter().sum::<usize>() + 2 * (widths.len() - 1);
            out.push_str(&"-".repeat(total));
            out.push('\n');
        }
    }
    out
}
