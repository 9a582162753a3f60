//! Bad input: every error names the key, argument, time or state.

use fmscope_plant::{Model, PlantError, Procedure, RunOptions, Simulation};

fn default_toml() -> String {
    Model::default_axis().to_toml()
}

#[test]
fn unknown_key_is_named() {
    let text = default_toml().replace("[load]", "[load]\nmass_kg = 3.0");
    let e = Model::from_toml(&text).unwrap_err().to_string();
    assert!(e.contains("mass_kg"), "{e}");
}

#[test]
fn wrong_type_is_named() {
    let text = default_toml().replace("inertia_kg_m2 = 1.0", "inertia_kg_m2 = \"heavy\"");
    let e = Model::from_toml(&text).unwrap_err().to_string();
    assert!(e.contains("inertia_kg_m2"), "{e}");
}

#[test]
fn non_positive_inertia_and_volume_are_refused_with_range() {
    for (from, to, key) in [
        (
            "inertia_kg_m2 = 1.0",
            "inertia_kg_m2 = 0.0",
            "load.inertia_kg_m2",
        ),
        (
            "volume_m3 = 0.00015",
            "volume_m3 = -1.0",
            "actuator.volume_m3",
        ),
    ] {
        let text = default_toml().replace(from, to);
        assert_ne!(text, default_toml(), "{from} not found in the default file");
        let e = Model::from_toml(&text).unwrap_err();
        assert!(matches!(e, PlantError::Range { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains(key) && msg.contains("> 0"), "{msg}");
    }
}

#[test]
fn unknown_effect_and_structure_list_the_valid_names() {
    let e = Model::default_with("pressure_rate", &["cavitation"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cavitation") && e.contains("valve_stiction"),
        "{e}"
    );
    let e = Model::default_with("pid", &[]).unwrap_err().to_string();
    assert!(e.contains("pid") && e.contains("pressure_rate_ff"), "{e}");
    let text = default_toml() + "\n[[effects]]\nkind = \"cavitation\"\n";
    let e = Model::from_toml(&text).unwrap_err().to_string();
    assert!(e.contains("cavitation"), "{e}");
}

#[test]
fn duplicate_effect_is_refused() {
    let e =
        Model::default_with("pressure_rate", &["valve_stiction", "valve_stiction"]).unwrap_err();
    assert!(e.to_string().contains("valve_stiction"));
}

#[test]
fn unparsable_test_argument_names_the_argument_and_grammar() {
    for bad in [
        "",
        "stepp 1",
        "step",
        "step x",
        "sine 0 1",
        "chirp 10 1 1 1",
        "sine 1 nan",
    ] {
        let e = Procedure::parse(bad).unwrap_err().to_string();
        assert!(
            e.contains("expected one of") && e.contains("sine FREQ_HZ AMP_DEG"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn set_override_checks_path_and_type() {
    let ok = Model::from_toml_with(
        &default_toml(),
        &[("load.inertia_kg_m2".into(), "2.5".into())],
        &[],
    )
    .unwrap();
    assert_eq!(ok.load.inertia_kg_m2, 2.5);
    let e = Model::from_toml_with(&default_toml(), &[("load.mass".into(), "1".into())], &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("load.mass"), "{e}");
    let e = Model::from_toml_with(
        &default_toml(),
        &[("load.inertia_kg_m2".into(), "x".into())],
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("not a number"), "{e}");
    let e = Model::from_toml_with(
        &default_toml(),
        &[("load.inertia_kg_m2".into(), "-1".into())],
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("load.inertia_kg_m2"), "{e}");
    let m = Model::from_toml_with(
        &default_toml(),
        &[("effects.valve_stiction.static_frac".into(), "0.02".into())],
        &["valve_stiction".into()],
    )
    .unwrap();
    assert!(
        matches!(m.effect("valve_stiction"), Some(fmscope_plant::Effect::ValveStiction { static_frac, .. }) if *static_frac == 0.02)
    );
}

#[test]
fn default_file_round_trips_and_effects_switch_on_exactly() {
    let m = Model::default_with(
        "displacement_pressure",
        &["valve_stiction", "transport_delay"],
    )
    .unwrap();
    let back = Model::from_toml(&m.to_toml()).unwrap();
    assert_eq!(m, back);
    let names: Vec<&str> = back.effects.iter().map(|e| e.name()).collect();
    assert_eq!(names, ["valve_stiction", "transport_delay"]);
}

/// A run that leaves the physical envelope stops with the time and the state
/// named, and no sample after it is produced. (A stiff model no longer
/// diverges: the physics step shortens itself to the fastest mode, see
/// `Model::stable_step_s`.)
#[test]
fn diverging_run_names_time_and_state() {
    let m = Model::default_axis();
    let e = Simulation::new(
        &m,
        &Procedure::parse("step 1").unwrap(),
        RunOptions {
            initial_rate_deg_s: 1e6,
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PlantError::Diverged { .. }), "{msg}");
    assert!(
        msg.contains("t = 0.000000 s") && msg.contains("state `actuator_rate`"),
        "{msg}"
    );
}

/// A stiff model (oil 10 000 times stiffer) is integrated stably: the
/// physics step shortens to the fastest mode instead of blowing up.
#[test]
fn stiff_model_is_integrated_stably() {
    let mut m = Model::default_axis();
    m.actuator.bulk_modulus_pa = 1e13;
    m.valve.natural_freq_hz = 5000.0;
    assert!(m.stable_step_s() < 125e-6);
    let tr = Simulation::new(
        &m,
        &Procedure::parse("step 1").unwrap(),
        RunOptions::default(),
    )
    .unwrap()
    .run()
    .unwrap();
    let pos = tr.column("pos").unwrap();
    assert!(
        (pos[pos.len() - 1] - 1.0).abs() < 0.01,
        "{}",
        pos[pos.len() - 1]
    );
}

/// Demands the controller cannot sample, or that are not finite, are refused
/// by name before anything runs.
#[test]
fn demand_above_nyquist_is_refused() {
    let m = Model::default_axis();
    for t in ["sine 2000 1", "chirp 1 3000 1 1", "multisine 1 2500 1 1"] {
        let e = Simulation::new(&m, &Procedure::parse(t).unwrap(), RunOptions::default())
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains("half the controller rate"), "{t}: {e}");
    }
}

#[test]
fn inner_stiction_needs_a_pressure_loop() {
    let m = Model::default_with("displacement", &[]).unwrap();
    let e = Simulation::new(
        &m,
        &Procedure::parse("inner-stiction 2 0.1").unwrap(),
        RunOptions::default(),
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(e.contains("no pressure loop"), "{e}");
}
