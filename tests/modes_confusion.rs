//! How well the shipped (identified) mode library reads the CEI driver's types behind a passive
//! ego: the intent most likely after 3 s of observation, 100 episodes per type of the fit's
//! held-out seed 12 (`beliefsteer confusion`).
//!
//! Measured when the library was identified (recall, aggressive / neutral / cooperative): merge
//! 52 / 21 / 98%, intersection 95 / 22 / 35%; the hand-written library on the same episodes:
//! merge 51 / 65 / 38%, intersection 78 / 24 / 79%. The identified library reads the merge's
//! cooperative driver and the intersection's aggressive one better and the merge's neutral and
//! the intersection's cooperative driver worse; both fall short of the 80% in every row.
//! The test holds the identified library's recalls to within 5 points below what was measured.

use beliefsteer::belief::ModeLibrary;
use beliefsteer::experiment::confusion::confusion_matrix;
use beliefsteer::scenario::ScenarioKind;

#[test]
fn the_identified_library_reads_the_types_as_measured() {
    let lib = ModeLibrary::builtin();
    let measured = [
        (ScenarioKind::MERGE, [0.52, 0.21, 0.98]),
        (ScenarioKind::INTERSECTION, [0.95, 0.22, 0.35]),
    ];
    for (kind, want) in measured {
        let m = confusion_matrix(kind, &lib, 100, 3.0, 12, 0.95);
        println!("{}", m.to_markdown());
        for (i, (got, want)) in m.recall().iter().zip(want).enumerate() {
            assert!(
                *got >= want - 0.05,
                "{kind}: type {i}: recall {got} (measured {want})"
            );
        }
    }
}
