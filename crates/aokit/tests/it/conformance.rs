//! The conformance matrix on the quick corpus: every registered method, on every receiver kind
//! it declares, within its declared tolerance of the reference or a known limit it lists.

use aokit::eval::conformance::{self, Size, Verdict};
use aokit::method::ReceiverKind;
use aokit::registry;

#[test]
#[ignore = "slow suite (about 1.5 minutes on 2 cores): `cargo test --workspace --release -- --ignored` runs it, and .ci/run does"]
fn every_cell_passes_or_is_a_known_limit() {
    let classes = conformance::corpus().unwrap();
    assert!(classes.len() >= 7);
    let cells = conformance::run(&classes, &[], Size::Quick, 0, &|c| {
        eprintln!(
            "{} {} {}: {:.4} (raw {:.4}, se {:.4}) {:?}",
            c.method,
            c.class,
            conformance::kind_name(c.receivers),
            c.rmse,
            c.raw_rmse,
            c.reference_se,
            c.verdict
        )
    })
    .unwrap();
    println!("{}", conformance::to_markdown(&cells));
    // Every method and every kind it declares has cells (inter-object ones on the classes of
    // several objects), so nothing registered goes unjudged.
    for info in registry::methods() {
        for &kind in info.receivers {
            let n = cells
                .iter()
                .filter(|c| c.method == info.name && c.receivers == kind)
                .count();
            let want = if info.inter_object {
                let several = classes.iter().filter(|c| c.scene.instances().len() > 1);
                several.count()
            } else {
                classes.len()
            };
            assert_eq!(n, want, "{} on {kind:?}", info.name);
        }
    }
    let bad: Vec<String> = cells
        .iter()
        .filter(|c| matches!(c.verdict, Verdict::Fail | Verdict::Undeclared))
        .map(|c| {
            format!(
                "{} on {} ({}): RMSE {:.4}, tolerance {:?}",
                c.method,
                c.class,
                conformance::kind_name(c.receivers),
                c.rmse,
                c.tolerance
            )
        })
        .collect();
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// A method that declares no tolerance for a receiver kind it takes fails its cells, and one
/// over its tolerance fails unless a known limit covers the class.
#[test]
fn undeclared_tolerances_and_unlisted_errors_fail() {
    let mut info = registry::info("hemiraster").unwrap().clone();
    info.conformance.points = None;
    assert_eq!(
        conformance::verdict(&info, "z-up", ReceiverKind::Points, 0.0),
        Verdict::Undeclared
    );
    let tol = info.conformance.vertices.unwrap() as f64;
    assert_eq!(
        conformance::verdict(&info, "z-up", ReceiverKind::Vertices, tol * 0.5),
        Verdict::Pass
    );
    assert_eq!(
        conformance::verdict(&info, "z-up", ReceiverKind::Vertices, tol + 0.1),
        Verdict::Fail
    );
    let limit: &'static [aokit::method::KnownLimit] =
        Box::leak(Box::new([aokit::method::KnownLimit {
            class: "z-up",
            receivers: ReceiverKind::Vertices,
            rmse: (tol + 0.1) as f32,
            why: "test",
        }]));
    info.conformance.limits = limit;
    assert_eq!(
        conformance::verdict(&info, "z-up", ReceiverKind::Vertices, tol + 0.1),
        Verdict::KnownLimit("test")
    );
    // On another class, or far beyond the error recorded for the limit: a failure.
    assert_eq!(
        conformance::verdict(&info, "cad-part", ReceiverKind::Vertices, tol + 0.1),
        Verdict::Fail
    );
    assert_eq!(
        conformance::verdict(&info, "z-up", ReceiverKind::Vertices, 2.0 * tol + 0.3),
        Verdict::Fail
    );
}

/// Each class of `eval::classes` has a tuning and a reporting member, different scenes under
/// one class name; the matrix's corpus holds the reporting members and none of the tuning ones,
/// which `tuning_corpus` holds.
#[test]
fn classes_keep_their_tuning_and_reporting_members_apart() {
    use aokit::eval::classes::{fingerprint, reporting, tuning};
    let (tune, report) = (tuning().unwrap(), reporting().unwrap());
    let names = |m: &[aokit::eval::classes::Member]| m.iter().map(|m| m.class).collect::<Vec<_>>();
    assert_eq!(names(&tune), names(&report));
    assert_eq!(
        names(&report),
        [
            "touching-parts",
            "deep-cavity",
            "enclosed-parts",
            "open-shells"
        ]
    );
    let tuned: Vec<u64> = tune.iter().map(|m| fingerprint(&m.scene)).collect();
    for (t, r) in tune.iter().zip(&report) {
        assert_ne!(fingerprint(&t.scene), fingerprint(&r.scene), "{}", t.class);
    }
    let corpus = conformance::corpus().unwrap();
    for r in &report {
        let judged = corpus
            .iter()
            .find(|c| c.name == r.class)
            .unwrap_or_else(|| panic!("{} is not judged", r.class));
        assert_eq!(fingerprint(&judged.scene), fingerprint(&r.scene));
    }
    assert!(corpus
        .iter()
        .all(|c| !tuned.contains(&fingerprint(&c.scene))));
    let tuning_corpus = conformance::tuning_corpus().unwrap();
    assert_eq!(
        tuning_corpus
            .iter()
            .map(|c| fingerprint(&c.scene))
            .collect::<Vec<_>>(),
        tuned
    );
    // The touching-parts members are several objects (inter-object methods judge them too),
    // and their contacts hold only to within rounding: a transform moved them off the grid.
    for m in [&tune[0], &report[0]] {
        assert!(m.scene.instances().len() >= 6, "{}", m.class);
        let world = m.scene.world_mesh();
        assert!(
            world
                .positions
                .iter()
                .any(|p| p.x.fract() != 0.0 && (p.x * 8.0).fract() != 0.0),
            "moved off the grid"
        );
    }
}
