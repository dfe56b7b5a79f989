//! `seachange evaluate`: every metric against simulated truth, printed and written as JSON
//! beside the run's outputs (docs/evaluation.md).

use crate::exit_for;
use seachange_pipeline::{plan, registry};
use std::path::Path;
use std::process::ExitCode;

/// `seachange evaluate`: every metric against simulated truth, printed and written as JSON.
pub(crate) fn cmd_evaluate(config: &Path) -> anyhow::Result<ExitCode> {
    let stages = registry::default_stages();
    let plan = match plan::load(config, &stages) {
        Ok(p) => p,
        Err(e) => return Ok(exit_for(&e)),
    };
    let evals = match seachange_pipeline::evaluate::evaluate(&plan) {
        Ok(v) => v,
        Err(e) => return Ok(exit_for(&e)),
    };
    print!("{}", seachange_pipeline::evaluate::format_table(&evals));
    let path = plan.site.output_dir.join("evaluation.json");
    seachange_core::atomic::write_json_atomic(&path, &evals)?;
    println!("wrote {}", path.display());
    let path = plan
        .site
        .output_dir
        .join(seachange_report::NAVIGATION_ACCURACY_FILE);
    let accuracy = seachange_pipeline::evaluate::navigation_accuracy(&evals);
    seachange_core::atomic::write_json_atomic(&path, &accuracy)?;
    println!(
        "wrote {} (`seachange run {}` shows it in report.html)",
        path.display(),
        config.display()
    );
    let out = &plan.site.output_dir;
    let mut rel = seachange_pipeline::evaluate::relative_offsets(&evals);
    seachange_pipeline::evaluate_relative::attach_relative_sigma(&mut rel, out);
    seachange_pipeline::evaluate_overlap::attach_overlap_offsets(&plan, &mut rel);
    if !rel.is_empty() {
        let table = seachange_pipeline::evaluate::format_relative(&rel);
        publish(out, "evaluation_relative.json", &table, &rel)?;
    }
    let mask_truth = seachange_pipeline::evaluate_mask::MaskTruth::load(&plan, &evals);
    if let Some(links) =
        seachange_pipeline::evaluate_links::evaluate_links(&plan, mask_truth.as_ref())
    {
        let table = seachange_pipeline::evaluate_links::format_links(&links);
        publish(out, "evaluation_links.json", &table, &links)?;
    }
    let mask = mask_truth
        .as_ref()
        .map(seachange_pipeline::evaluate_mask::evaluate_mask)
        .unwrap_or_default();
    if !mask.is_empty() {
        let table = seachange_pipeline::evaluate_mask::format_mask(&mask);
        publish(out, "evaluation_mask.json", &table, &mask)?;
    }
    evaluate_change_outputs(&plan, &evals)?;
    Ok(ExitCode::SUCCESS)
}

/// Print `table`, write `value` as `out/name` (JSON, atomically) and say so.
fn publish(
    out: &Path,
    name: &str,
    table: &str,
    value: &impl serde::Serialize,
) -> anyhow::Result<()> {
    print!("{table}");
    let path = out.join(name);
    seachange_core::atomic::write_json_atomic(&path, value)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// The change pairs against truth: each method's truth map, `evaluation_change.json` and,
/// with a series, `evaluation_series.json`.
fn evaluate_change_outputs(
    plan: &plan::Plan,
    evals: &[seachange_pipeline::evaluate::SessionEvaluation],
) -> anyhow::Result<()> {
    use seachange_pipeline::evaluate_change as ec;
    let with_truth = ec::evaluate_changes_with_truth(plan, evals);
    for (m, truth) in &with_truth {
        match ec::write_truth_map(plan, m, truth) {
            Ok(path) => println!("wrote {}", path.display()),
            Err(e) => eprintln!(
                "warning: truth map of {} {} not written: {e}",
                m.pair, m.method
            ),
        }
    }
    let changes: Vec<_> = with_truth.into_iter().map(|(m, _)| m).collect();
    if changes.is_empty() {
        return Ok(());
    }
    let out = &plan.site.output_dir;
    publish(
        out,
        "evaluation_change.json",
        &ec::format_changes(&changes),
        &changes,
    )?;
    let series = ec::evaluate_series(plan, &changes);
    if !series.is_empty() {
        publish(
            out,
            "evaluation_series.json",
            &ec::format_series(&series),
            &series,
        )?;
    }
    Ok(())
}
