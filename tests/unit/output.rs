//! Tests of `beliefsteer::output`.

use beliefsteer::output::*;

#[test]
fn atomic_write_replaces_whole_and_failed_write_leaves_old() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.json");
    write_atomic(&p, b"one").unwrap();
    write_atomic(&p, b"two").unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), b"two");
    let r = commit_with(&p, |tmp| -> Result<(), String> {
        std::fs::write(tmp, b"half").unwrap();
        Err("interrupted".into())
    });
    assert!(r.is_err());
    assert_eq!(std::fs::read(&p).unwrap(), b"two");
    // No temporary file is left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}
