//! Command-line values for the engine's closed sets of choices (scenarios, planners, evaluator
//! backends): the engine names them ([`Choice`]), the command parses them, so the engine needs
//! no command-line parser.

use beliefsteer::config::Choice;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

/// A clap parser for `T`: its names as the possible values (listed in `--help` with their
/// one-line descriptions; anything else is a usage error naming them).
pub fn choice<T: Choice + Send + Sync>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(
        T::CHOICES
            .iter()
            .map(|c| PossibleValue::new(c.name()).help(c.about())),
    )
    .map(|name: String| T::from_name(&name).expect("clap admits only the possible values"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use beliefsteer::planner::PlannerKind;
    use beliefsteer::scenario::ScenarioKind;

    #[test]
    fn every_name_parses_back_to_its_choice() {
        for &k in PlannerKind::CHOICES {
            assert_eq!(PlannerKind::from_name(k.name()), Some(k));
        }
        for &k in ScenarioKind::CHOICES {
            assert_eq!(ScenarioKind::from_name(k.name()), Some(k));
        }
        assert_eq!(PlannerKind::from_name("ourz"), None);
        assert_eq!(
            ScenarioKind::names(),
            "\"merge\", \"intersection\", \"cei-merge\""
        );
    }
}
