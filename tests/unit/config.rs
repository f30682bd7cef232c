//! Tests of `beliefsteer::config`.

use beliefsteer::config::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    a: f64,
    #[serde(default)]
    inner: Inner,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Inner {
    #[serde(default)]
    b: u32,
}

#[derive(Debug)]
struct Positive(f64, u32);

impl ConfigFile for Positive {
    type Raw = Raw;
    fn validate(raw: Raw, _source: &Source) -> Result<Self, FieldError> {
        if raw.a > 0.0 {
            Ok(Self(raw.a, raw.inner.b))
        } else {
            Err(FieldError::new("a", raw.a, "must be > 0"))
        }
    }
}

fn err(text: &str) -> String {
    parse_named::<Positive>(text, "f.toml")
        .unwrap_err()
        .to_string()
}

#[test]
fn every_stage_names_the_file_and_the_field() {
    let ok = parse_named::<Positive>("a = 2.0\n[inner]\nb = 3\n", "f.toml").unwrap();
    assert_eq!((ok.0, ok.1), (2.0, 3));
    assert_eq!(
        err("a = 1.0\nb = = 2\n"),
        "f.toml: not valid TOML (line 2): extra `=`, expected nothing"
    );
    assert!(err("a = 1.0\nc = 2\n").starts_with("f.toml: field `c`: unknown field `c`"));
    assert!(err("[inner]\nb = 1\n").starts_with("f.toml: field `(top level)`: missing field `a`"));
    assert!(err("a = 1.0\n[inner]\nb = -1\n").starts_with("f.toml: field `inner.b`: "));
    assert_eq!(err("a = -1.0\n"), "f.toml: field `a` = -1: must be > 0");
    assert_eq!(
        FieldError::new("alpha", 2, "must be in (0, 1)")
            .within("ours")
            .in_file("")
            .to_string(),
        "field `ours.alpha` = 2: must be in (0, 1)"
    );
    let missing = read::<Positive>(Path::new("/nonexistent/dir/p.toml")).unwrap_err();
    assert!(
        missing
            .to_string()
            .starts_with("/nonexistent/dir/p.toml: cannot read: ")
    );
}

#[test]
fn sources_resolve_relative_paths_from_their_folder() {
    let s = Source::file(Path::new("experiments/sweeps/alpha_lambda.toml"));
    assert_eq!(s.dir, PathBuf::from("experiments/sweeps"));
    assert_eq!(s.stem(), "alpha_lambda");
    assert_eq!(Source::file(Path::new("p.toml")).dir, PathBuf::from("."));
}
