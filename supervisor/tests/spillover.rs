//! The N-mode beam under the paper's one-mode designs: what it must equal,
//! and the README's table as the study prints it.

use nbeam_shared::config::BeamOutput;
use nbeam_shared::Scenario;
use nbeam_supervisor::inproc;
use nbeam_supervisor::spillover::{self, Placement, CASES, MODES};

fn case(i: usize) -> Scenario {
    load(CASES[i])
}

fn load((name, text): (&str, &str)) -> Scenario {
    Scenario::from_toml_str(text, name).expect("an embedded case loads")
}

#[test]
fn one_mode_through_the_modal_plant_has_todays_digest() {
    // `output = "mode1"` is not the paper's default section, so the plant
    // takes the N-mode path; with one mode it must be (47) bit for bit.
    for (name, text) in CASES {
        let paper = load((name, text));
        let mut modal = paper.clone();
        modal.plant.beam.output = BeamOutput::Mode1;
        assert!(!modal.plant.beam.is_paper());
        let a = inproc::run(&paper).expect("runs");
        let b = inproc::run(&modal).expect("runs");
        assert_eq!(a.digest, b.digest, "{name}");
    }
}

#[test]
fn a_second_mode_driven_and_seen_at_its_node_changes_nothing() {
    // Mid-span is a node of mode 2: the force does not drive it and the
    // sensor does not see it, so two modes run the one-mode loop exactly.
    for (name, text) in CASES {
        let base = load((name, text));
        let one = inproc::run(&spillover::with_modes(&base, 1)).expect("runs");
        let two = inproc::run(&spillover::with_modes(&base, 2)).expect("runs");
        assert_eq!(one.digest, two.digest, "{name}");
    }
}

#[test]
fn the_readme_table_is_the_study_as_it_runs() {
    let rows: Vec<_> = spillover::study(&MODES, Placement::default(), 10)
        .expect("the study runs")
        .into_iter()
        .map(|(row, _)| row)
        .collect();
    assert_eq!(rows.len(), CASES.len() * MODES.len());
    for r in &rows {
        assert!(r.u_inf.is_finite() && r.ey_inf.is_finite(), "{r:?}");
    }
    let table = spillover::markdown(&rows);
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
        .expect("README.md");
    assert!(
        readme.contains(&table),
        "README.md lacks the table `supervisor spillover` prints:\n{table}"
    );
}

#[test]
fn a_placement_off_the_span_is_refused_by_key() {
    let bad = Placement {
        actuator_at: Some(1.0),
        ..Placement::default()
    };
    let err = spillover::study(&[3], bad, 10).expect_err("x = 1 is a support");
    let text = err.to_string();
    assert!(text.contains("plant.beam.actuator_at"), "{text}");
    let err = spillover::study(&[9], Placement::default(), 10).expect_err("9 modes");
    assert!(err.to_string().contains("plant.beam.modes"), "{err}");
}

#[test]
fn the_spillover_chapter_s_tables_are_the_study_as_it_runs() {
    use nbeam_shared::config::BeamOutput;
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/spillover.md"))
        .expect("docs/spillover.md");
    let placements = [
        Placement {
            output: Some(BeamOutput::Mode1),
            ..Placement::default()
        },
        Placement {
            actuator_at: Some(0.4),
            ..Placement::default()
        },
    ];
    for placement in placements {
        let rows: Vec<_> = spillover::study(&MODES, placement, 10)
            .expect("the study runs")
            .into_iter()
            .map(|(row, _)| row)
            .collect();
        let table = spillover::markdown(&rows);
        assert!(
            doc.contains(&table),
            "docs/spillover.md lacks {placement:?}'s table:\n{table}"
        );
    }
}

#[test]
fn a_multi_mode_beam_does_not_share_lanes() {
    let three = spillover::with_modes(&case(0), 3);
    assert!(
        !inproc::lanes::compatible(std::slice::from_ref(&three)),
        "not even alone"
    );
    assert!(!inproc::lanes::compatible(&[three.clone(), three]));
    assert!(
        inproc::lanes::compatible(&[case(0), case(0)]),
        "one mode shares lanes"
    );
}
