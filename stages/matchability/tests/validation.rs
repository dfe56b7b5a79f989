//! CI-sized validation (the heavy version is `examples/validate_matchability.rs`): simulated
//! window pairs of four terrain types registered with `seachange-slam` from random initial
//! offsets; the predicted σ must match the empirical spread within a factor 1.5 along both
//! axes where registration works, order the terrain types, and flag the ripples ambiguous.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use seachange_matchability::MatchabilityParams;
use seachange_matchability::synthetic::TerrainKind;
use seachange_matchability::validation::{ExperimentConfig, run_experiment};
use seachange_matchability::validation_table::{
    KindSummary, format_calibration, format_outcomes, summarise,
};

fn row(rows: &[KindSummary], kind: TerrainKind) -> &KindSummary {
    rows.iter().find(|r| r.kind == kind).unwrap()
}

#[test]
fn predicted_sigma_matches_registration_and_orders_the_terrain() {
    let cfg = ExperimentConfig {
        pairs_per_kind: 20,
        sounding_sigma_m: 0.01,
        ..ExperimentConfig::default()
    };
    let e = run_experiment(&cfg, &MatchabilityParams::default());
    let rows = summarise(&e);
    println!("{}\n{}", format_outcomes(&rows), format_calibration(&rows));
    for kind in [TerrainKind::Textured, TerrainKind::Wreck] {
        let r = row(&rows, kind);
        for a in [&r.strong, &r.weak] {
            assert!(a.pairs >= 5, "{kind:?}: {a:?}");
            assert!(
                a.ratio > 1.0 / 1.5 && a.ratio < 1.5,
                "{kind:?}: predicted / empirical {a:?}"
            );
        }
    }
    // Weak σ (the strong σ breaking the tie of unconstrained directions) orders the types.
    let key = |k| {
        let r = row(&rows, k);
        (r.median_sigma_weak_m, r.median_sigma_strong_m)
    };
    let order = [
        TerrainKind::Sediment,
        TerrainKind::Ripples,
        TerrainKind::Textured,
        TerrainKind::Wreck,
    ];
    for w in order.windows(2) {
        assert!(key(w[0]) > key(w[1]), "{:?} {:?}", key(w[0]), key(w[1]));
    }
    let sediment = row(&rows, TerrainKind::Sediment);
    assert_eq!(sediment.predicted_observed[0], sediment.pairs);
    assert_eq!(sediment.accepted, 0);
    let ripples = row(&rows, TerrainKind::Ripples);
    assert_eq!(ripples.predicted_ambiguous, ripples.pairs);
    assert_eq!(ripples.predicted_observed[1], ripples.pairs);
    assert_eq!(ripples.accepted, 0);
}
