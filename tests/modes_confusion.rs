//! The shipped mode library explains each CEI type better than the others: the right intent
//! is the most likely one after 3 s of observation in most episodes (100 per type).

use beliefsteer::belief::ModeLibrary;
use beliefsteer::experiment::confusion::confusion_matrix;
use beliefsteer::scenario::ScenarioKind;

#[test]
fn the_right_intent_wins_in_most_episodes() {
    let lib = ModeLibrary::builtin();
    let matrices: Vec<_> = ScenarioKind::PAPER
        .iter()
        .map(|&kind| (kind, confusion_matrix(kind, &lib, 100, 3.0, 0, 0.95)))
        .collect();
    for (_, m) in &matrices {
        println!("{}", m.to_markdown());
    }
    for (kind, m) in &matrices {
        for (i, row) in m.counts.iter().enumerate() {
            let best = (0..3).max_by_key(|&j| row[j]).unwrap();
            assert_eq!(
                best, i,
                "{kind}: type {i} is mostly read as {best}: {row:?}"
            );
        }
    }
}
