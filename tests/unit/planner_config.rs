//! Tests of `beliefsteer::planner::config`.

use beliefsteer::backend::BackendChoice;
use beliefsteer::belief::ModeLibrary;
use beliefsteer::config::Source;
use beliefsteer::planner::config::*;
use beliefsteer::planner::ours::OursParams;
use beliefsteer::steering::qp::QpSolver;

#[test]
fn the_shipped_planner_file_holds_the_defaults() {
    let c = PlannerConfig::from_toml_str(PLANNER_TOML, "experiments/planner.toml").unwrap();
    assert_eq!(c.ours, OursParams::default());
    assert_eq!(c.backend, BackendChoice::Auto);
    assert_eq!(OursParams::default().samples, 100);
    assert_eq!(OursParams::default().alpha, 0.05);
    assert_eq!(OursParams::default().beta, 5.0);
    assert_eq!(OursParams::default().lambda_h, 0.5);
    assert_eq!(OursParams::default().gamma, 0.95);
    assert_eq!(OursParams::default().epsilon, 1e-5);
    assert_eq!(OursParams::default().horizon, 30);
    // Partial files keep the defaults for what they do not set.
    let c = PlannerConfig::from_toml_str("[ours]\nalpha = 0.2\n", "p.toml").unwrap();
    assert_eq!(
        c.ours,
        OursParams {
            alpha: 0.2,
            ..OursParams::default()
        }
    );
}

#[test]
fn the_backend_key_is_read() {
    for (text, want) in [
        ("", BackendChoice::Auto),
        ("backend = \"cpu\"\n", BackendChoice::Cpu),
        (
            "backend = \"wgpu\"\n[ours]\nalpha = 0.2\n",
            BackendChoice::Wgpu,
        ),
    ] {
        let c = PlannerConfig::from_toml_str(text, "p.toml").unwrap();
        assert_eq!(c.backend, want, "{text:?}");
    }
}

#[test]
fn bad_planner_files_are_rejected_naming_the_field() {
    for (text, needle) in [
        ("[ours]\nalpha = 1.5\n", "ours.alpha"),
        ("[ours]\ngamma = -0.1\n", "ours.gamma"),
        ("[ours]\nsamples = 0\n", "ours.samples"),
        ("[ours]\nblock = 40\n", "ours.block"),
        ("[ours]\nalphaa = 0.1\n", "alphaa"),
        ("[ours]\nalpha = \"high\"\n", "ours.alpha"),
        ("[ours.cost]\nscale = 0.0\n", "ours.cost.scale"),
        ("backend = \"gpu\"\n", "backend"),
        ("[ours]\nqp_solver = \"osqp\"\n", "ours.qp_solver"),
        ("[cc-mpc]\nqp_solver = 1\n", "cc-mpc.qp_solver"),
    ] {
        let e = PlannerConfig::from_toml_str(text, "p.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.starts_with("p.toml"),
            "{text:?}: {e}"
        );
    }
}

#[test]
fn the_qp_solver_key_is_read_per_planner() {
    let c = PlannerConfig::from_toml_str("", "p.toml").unwrap();
    assert_eq!(c.ours.qp_solver, QpSolver::Dense);
    let c = PlannerConfig::from_toml_str(
        "[ours]\nqp_solver = \"clarabel\"\n[ap-mp]\nqp_solver = \"clarabel\"\n",
        "p.toml",
    )
    .unwrap();
    assert_eq!(
        (
            c.ours.qp_solver,
            c.ap_ih.qp_solver,
            c.cc_mpc.qp_solver,
            c.ap_mp.qp_solver
        ),
        (
            QpSolver::Clarabel,
            QpSolver::Dense,
            QpSolver::Dense,
            QpSolver::Clarabel
        )
    );
    let all = c.with_qp_solver(QpSolver::Clarabel);
    assert_eq!(all.cc_mpc.qp_solver, QpSolver::Clarabel);
    assert_eq!(all.ap_ih.qp_solver, QpSolver::Clarabel);
}

#[test]
fn the_modes_key_names_the_library() {
    let c = PlannerConfig::from_toml_str("", "p.toml").unwrap();
    assert_eq!(c.modes, FITTED_MODES);
    assert_eq!(c.library, ModeLibrary::builtin());
    let c = PlannerConfig::from_toml_str("modes = \"expert\"\n", "p.toml").unwrap();
    assert_eq!(c.library, ModeLibrary::expert());
    assert_ne!(ModeLibrary::expert(), ModeLibrary::builtin());
    // A path, relative to the planner file's folder.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    let path = dir.join("p.toml");
    let c = beliefsteer::config::parse::<PlannerConfig>(
        "modes = \"modes.toml\"\n",
        &Source::file(&path),
    )
    .unwrap();
    assert_eq!(c.library, ModeLibrary::builtin());
    assert_eq!(c.modes, "modes.toml");
    let e = PlannerConfig::from_toml_str("modes = \"no/such/library.toml\"\n", "p.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(
            "p.toml: field `modes` = \"no/such/library.toml\": must be \"fitted\", \"expert\" or"
        ) && e.contains("cannot read"),
        "{e}"
    );
}

#[test]
fn the_intents_key_names_the_policy_library_and_refuses_a_mismatch() {
    use beliefsteer::belief::policy::PolicyLibrary;
    use beliefsteer::planner::PlannerKind;
    let c = PlannerConfig::from_toml_str("", "p.toml").unwrap();
    assert_eq!(c.intents, POLICY_INTENTS);
    assert_eq!(c.policy, Some(PolicyLibrary::builtin()));
    assert_eq!(c, PlannerConfig::default());
    let c = PlannerConfig::from_toml_str("intents = \"modes\"\n", "p.toml").unwrap();
    assert_eq!(c.policy, None);
    // The shipped library, by path relative to the planner file's folder.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    let c = beliefsteer::config::parse::<PlannerConfig>(
        "intents = \"policy.toml\"\n",
        &Source::file(&dir.join("p.toml")),
    )
    .unwrap();
    assert_eq!(c.policy, Some(PolicyLibrary::builtin()));
    let e = PlannerConfig::from_toml_str("intents = \"no/such/policy.toml\"\n", "p.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(
            "p.toml: field `intents` = \"no/such/policy.toml\": must be \"policy\", \"modes\" or"
        ) && e.contains("cannot read"),
        "{e}"
    );
    // A mode library whose intents are not the policy library's types, in order.
    let mut text = beliefsteer::belief::modes::MODES_TOML.to_string();
    let at = text
        .find("name = \"aggressive\"")
        .expect("an aggressive intent");
    text.replace_range(at..at + "name = \"aggressive\"".len(), "name = \"bold\"");
    let tmp = std::env::temp_dir().join(format!("beliefsteer-intents-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    std::fs::write(tmp.join("bold.toml"), &text).unwrap();
    let source = Source::file(&tmp.join("p.toml"));
    let e = beliefsteer::config::parse::<PlannerConfig>("modes = \"bold.toml\"\n", &source)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("field `intents` = \"policy\"")
            && e.contains("(bold, neutral, cooperative)")
            && e.contains("has aggressive, neutral, cooperative"),
        "{e}"
    );
    // With the mode library's own intents, any intents' names go.
    let c = beliefsteer::config::parse::<PlannerConfig>(
        "modes = \"bold.toml\"\nintents = \"modes\"\n",
        &source,
    )
    .unwrap();
    assert_eq!(c.library.intents[0].name, "bold");
    std::fs::remove_dir_all(&tmp).ok();
    // A scenario the library has no types for, for a planner that carries a belief: a note
    // (it runs on the mode library's own intents there).
    let d = PlannerConfig::default();
    for kind in [
        PlannerKind::Ours,
        PlannerKind::ApIh,
        PlannerKind::CcMpc,
        PlannerKind::ApMp,
    ] {
        assert_eq!(d.intents_note(kind, "merge"), None);
        assert_eq!(d.intents_note(kind, "intersection"), None);
        let n = d.intents_note(kind, "cei-merge").expect("a note");
        assert!(
            n.starts_with("the policy library (intents = \"policy\") has no types for scenario \"cei-merge\" (it has merge, intersection)")
                && n.contains(&format!("{kind} weights its intents there by the mode library's own update")),
            "{n}"
        );
    }
    assert_eq!(d.intents_note(PlannerKind::Cei, "cei-merge"), None);
    assert_eq!(d.intents_note(PlannerKind::Idm, "cei-merge"), None);
    let m = PlannerConfig::from_toml_str("intents = \"modes\"\n", "p.toml").unwrap();
    assert_eq!(m.intents_note(PlannerKind::Ours, "cei-merge"), None);
}
