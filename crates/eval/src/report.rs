//! Reports: JSON objects with the keys of `slam eval` (architecture.md §7) and Markdown tables,
//! among them the paper's Table 3 (RMSE, SSE, SD, running time).

use serde_json::{Value, json};

use crate::align::AlignOptions;
use crate::ape::{PoseErrorResult, PoseRelation};
use crate::kitti::KittiResult;
use crate::relations::RelationsResult;
use crate::stats::Statistics;

/// The statistics as JSON: `rmse, mean, median, std, min, max, sse, n`.
pub fn statistics_json(stats: &Statistics) -> Value {
    json!({
        "rmse": stats.rmse, "mean": stats.mean, "median": stats.median, "std": stats.std,
        "min": stats.min, "max": stats.max, "sse": stats.sse, "n": stats.n,
    })
}

/// An APE or RPE result as JSON: the statistics' keys plus `relation`, `unit`, `align`,
/// `n_to_align`, `scale`, `alignment` (the 4×4 `[[c R, t], [0, 1]]` as rows),
/// `reference_poses`, `estimate_poses` and `n_pairs` (RPE).
pub fn pose_error_json(
    result: &PoseErrorResult,
    relation: PoseRelation,
    align: &AlignOptions,
) -> Value {
    let mut v = statistics_json(&result.stats);
    let m = result.alignment.to_matrix();
    let rows: Vec<Vec<f64>> = (0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect()).collect();
    let extra = json!({
        "relation": relation.evo_name(),
        "unit": relation.unit(),
        "align": align.kind.name(),
        "n_to_align": align.n_to_align,
        "scale": result.alignment.scale,
        "alignment": rows,
        "reference_poses": result.n_reference_poses,
        "estimate_poses": result.n_estimate_poses,
        "associated": result.reference.len(),
    });
    if let (Value::Object(a), Value::Object(b)) = (&mut v, extra) {
        a.extend(b);
        if !result.pairs.is_empty() {
            a.insert("n_pairs".into(), json!(result.pairs.len()));
        }
    }
    v
}

/// A relations result as JSON: `trans_mean, trans_std, rot_mean_deg, rot_std_deg, n` and the
/// squared variants and matching counts.
pub fn relations_json(r: &RelationsResult) -> Value {
    json!({
        "trans_mean": r.trans_mean, "trans_std": r.trans_std,
        "rot_mean_deg": r.rot_mean_deg, "rot_std_deg": r.rot_std_deg,
        "trans2_mean": r.trans2_mean, "trans2_std": r.trans2_std,
        "rot2_mean_deg2": r.rot2_mean_deg2, "rot2_std_deg2": r.rot2_std_deg2,
        "n": r.n, "n_relations": r.n_relations, "n_exact": r.n_exact,
        "n_interpolated": r.n_interpolated, "n_unmatched": r.n_unmatched,
    })
}

/// The KITTI result as JSON.
pub fn kitti_json(r: &KittiResult) -> Value {
    json!({
        "t_err_percent": r.t_err_percent,
        "r_err_deg_per_m": r.r_err_deg_per_m,
        "segments": r.segments.len(),
        "per_length": r.per_length.iter().map(|(l, t, rr, n)| json!({"length_m": l, "t_err_percent": t, "r_err_deg_per_m": rr, "segments": n})).collect::<Vec<_>>(),
    })
}

fn num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) { format!("{v:.4}") } else { format!("{v:.4e}") }
}

/// A Markdown table of statistics, one row per named result; `unit` goes into the header.
pub fn statistics_markdown(rows: &[(&str, &Statistics)], unit: &str) -> String {
    let u = if unit.is_empty() { String::new() } else { format!(" ({unit})") };
    let mut out = format!(
        "| | rmse{u} | mean{u} | median{u} | std{u} | min{u} | max{u} | sse | n |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for (name, s) in rows {
        out.push_str(&format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            num(s.rmse),
            num(s.mean),
            num(s.median),
            num(s.std),
            num(s.min),
            num(s.max),
            num(s.sse),
            s.n
        ));
    }
    out
}

/// One row of the paper's Table 3.
#[derive(Clone, Debug, PartialEq)]
pub struct Table3Row {
    /// Method (model variant) name.
    pub method: String,
    /// Its APE statistics.
    pub stats: Statistics,
    /// Its running time, s (if measured).
    pub running_time_s: Option<f64>,
}

/// The paper's Table 3: method, RMSE, SSE, SD (population standard deviation) and running time.
pub fn table3_markdown(rows: &[Table3Row], unit: &str) -> String {
    let mut out = format!(
        "| method | RMSE ({unit}) | SSE ({unit}²) | SD ({unit}) | running time (s) |\n|---|---:|---:|---:|---:|\n"
    );
    for r in rows {
        let t = r.running_time_s.map_or_else(|| "–".to_owned(), |t| format!("{t:.2}"));
        out.push_str(&format!(
            "| {} | {} | {} | {} | {t} |\n",
            r.method,
            num(r.stats.rmse),
            num(r.stats.sse),
            num(r.stats.std)
        ));
    }
    out
}

/// A Markdown table of relations results (mean ± std, as Kümmerle et al. and Cartographer
/// report them).
pub fn relations_markdown(rows: &[(&str, &RelationsResult)]) -> String {
    let mut out = String::from(
        "| | translation (m) | rotation (deg) | translation² (m²) | rotation² (deg²) | relations (exact + interpolated / all) |\n|---|---|---|---|---|---|\n",
    );
    for (name, r) in rows {
        out.push_str(&format!(
            "| {name} | {:.4} ± {:.4} | {:.3} ± {:.3} | {:.5} ± {:.5} | {:.3} ± {:.3} | {} + {} / {} |\n",
            r.trans_mean, r.trans_std, r.rot_mean_deg, r.rot_std_deg, r.trans2_mean, r.trans2_std,
            r.rot2_mean_deg2, r.rot2_std_deg2, r.n_exact, r.n_interpolated, r.n_relations
        ));
    }
    out
}

/// The KITTI result as a Markdown table (per length and overall).
pub fn kitti_markdown(r: &KittiResult) -> String {
    let mut out = String::from(
        "| segment (m) | translation (%) | rotation (deg/m) | segments |\n|---:|---:|---:|---:|\n",
    );
    for (l, t, rr, n) in &r.per_length {
        out.push_str(&format!("| {l} | {t:.4} | {rr:.6} | {n} |\n"));
    }
    out.push_str(&format!(
        "| all | {:.4} | {:.6} | {} |\n",
        r.t_err_percent,
        r.r_err_deg_per_m,
        r.segments.len()
    ));
    out
}
