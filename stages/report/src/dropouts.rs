//! DVL dropouts in a session's section: each bottom-lock loss the SLAM stage found (start,
//! duration, pings), the dead-reckoning σ growth across it and the corrected navigation's σ at
//! its end (from `summary.json` → `sessions.<s>.dvl_dropouts`, written by `slam`).

use crate::html::{Page, Table};
use crate::subtle::num;
use seachange_core::stage::Manifest;

/// The dropout table of one session (nothing when the slam stage reported none).
pub(crate) fn dropout_table(page: &mut Page, manifests: &[(String, Manifest)]) {
    let Some(list) = manifests
        .iter()
        .find(|(st, _)| st == "slam")
        .and_then(|(_, m)| m.record.summary.get("dvl_dropouts"))
        .and_then(|v| v.as_array())
        .filter(|a| !a.is_empty())
    else {
        return;
    };
    let mut t = Table::new(
        "DVL bottom-lock dropouts: submaps end at each, the dropout's pings are never registered and their navigation is bridged between the corrected states on both sides (docs/slam.md). σ after = horizontal 1-σ of the SLAM navigation at the first ping after the dropout (absolute; relative = less the part common to the whole session).",
        &[
            "start (s)",
            "duration (s)",
            "pings",
            "DR σ growth (cm)",
            "σ after (cm)",
            "relative σ after (cm)",
        ],
    );
    for d in list {
        t.row(vec![
            num(&d["start_s"], 1.0, 1),
            num(&d["duration_s"], 1.0, 1),
            num(&d["pings"], 1.0, 0),
            num(&d["dr_sigma_growth_m"], 100.0, 1),
            num(&d["sigma_after_m"], 100.0, 1),
            num(&d["relative_sigma_after_m"], 100.0, 1),
        ]);
    }
    page.table(&t);
}
