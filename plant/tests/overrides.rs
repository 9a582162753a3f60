//! `--set` by dotted path (`overrides.rs`) on the model file: it reaches
//! the optional fields a default file leaves out, and what it sets prints
//! and reads back unchanged. Through the public API only, so the model's
//! types and the path editing stay one-directional inside the crate.

use fmscope_plant::model::{DEFAULT_STRIBECK_EXPONENT, Effect, Model, StictionForm};

fn file_with(effects: &[&str]) -> String {
    Model::default_with("pressure_rate", effects)
        .unwrap()
        .to_toml()
}

/// The new optional fields are left out of a default file, so existing
/// files print exactly as before, and `--set` still reaches them.
#[test]
fn set_reaches_the_optional_form_and_stribeck_exponent() {
    let text = file_with(&["valve_stiction", "load_friction"]);
    assert!(!text.contains("form") && !text.contains("stribeck_exponent"));
    let sets = [
        ("effects.valve_stiction.form".into(), "two_parameter".into()),
        ("effects.load_friction.stribeck_exponent".into(), "1".into()),
    ];
    let m = Model::from_toml_with(&text, &sets, &[]).unwrap();
    assert!(matches!(
        m.effect("valve_stiction"),
        Some(Effect::ValveStiction {
            form: StictionForm::TwoParameter,
            static_frac: 0.014,
            coulomb_frac: 0.007,
        })
    ));
    assert!(matches!(
        m.effect("load_friction"),
        Some(Effect::LoadFriction { stribeck_exponent, .. }) if *stribeck_exponent == 1.0
    ));
    // It prints the non-default values and reads them back unchanged.
    let printed = m.to_toml();
    assert!(printed.contains("form = \"two_parameter\""), "{printed}");
    assert!(printed.contains("stribeck_exponent = 1.0"), "{printed}");
    assert_eq!(Model::from_toml(&printed).unwrap(), m);
    // `--effect` then `--set` on the effect just added.
    let m2 = Model::from_toml_with(
        &file_with(&[]),
        &sets,
        &["valve_stiction".into(), "load_friction".into()],
    )
    .unwrap();
    assert_eq!(m2.effects, m.effects);
}

#[test]
fn param_reads_the_default_exponent_and_refuses_the_form() {
    let m = Model::default_with("pressure_rate", &["valve_stiction", "load_friction"]).unwrap();
    assert_eq!(
        m.param("effects.load_friction.stribeck_exponent").unwrap(),
        DEFAULT_STRIBECK_EXPONENT
    );
    let e = m.param("effects.valve_stiction.form").unwrap_err();
    assert!(e.to_string().contains("not a number"), "{e}");
    let m3 = m
        .with_param("effects.load_friction.stribeck_exponent", 3.0)
        .unwrap();
    assert_eq!(
        m3.param("effects.load_friction.stribeck_exponent").unwrap(),
        3.0
    );
    // An optional key of one effect is not one of another.
    assert!(m.param("effects.valve_stiction.stribeck_exponent").is_err());
}

/// `load.offset_n_m` is left out of a default file, reads as 0, and
/// `--set` and `with_param` reach it; a non-finite value is refused.
#[test]
fn set_reaches_the_optional_load_offset() {
    let text = file_with(&[]);
    assert!(!text.contains("offset_n_m"), "{text}");
    let m = Model::from_toml(&text).unwrap();
    assert_eq!(m.param("load.offset_n_m").unwrap(), 0.0);
    let m2 =
        Model::from_toml_with(&text, &[("load.offset_n_m".into(), "-3.5".into())], &[]).unwrap();
    assert_eq!(m2.load.offset_n_m, -3.5);
    assert!(m2.to_toml().contains("offset_n_m = -3.5"));
    assert_eq!(
        m.with_param("load.offset_n_m", 2.0)
            .unwrap()
            .load
            .offset_n_m,
        2.0
    );
    let e = Model::from_toml_with(&text, &[("load.offset_n_m".into(), "inf".into())], &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("load.offset_n_m") && e.contains("finite"), "{e}");
    // An unknown key of the same table is still refused.
    assert!(m.param("load.offset").is_err());
}

/// The leakage's flow exponent: left out of a default file, read as 1
/// (laminar), reached by `--set`, printed when not 1, and refused outside
/// [0.5, 1] by name.
#[test]
fn set_reaches_the_leakage_flow_exponent_and_refuses_its_range() {
    let text = file_with(&["internal_leakage"]);
    assert!(!text.contains("flow_exponent"), "{text}");
    let m = Model::from_toml(&text).unwrap();
    assert_eq!(
        m.param("effects.internal_leakage.flow_exponent").unwrap(),
        1.0
    );
    assert_eq!(
        m.effect("internal_leakage").unwrap().form_name(),
        Some("laminar")
    );
    let set = |raw: &str| {
        Model::from_toml_with(
            &text,
            &[("effects.internal_leakage.flow_exponent".into(), raw.into())],
            &[],
        )
    };
    let half = set("0.5").unwrap();
    assert_eq!(
        half.effect("internal_leakage").unwrap().form_name(),
        Some("power_law")
    );
    let printed = half.to_toml();
    assert!(printed.contains("flow_exponent = 0.5"), "{printed}");
    assert_eq!(Model::from_toml(&printed).unwrap(), half);
    for bad in ["0.45", "1.2"] {
        let e = set(bad).unwrap_err().to_string();
        assert!(e.contains("flow_exponent") && e.contains("[0.5, 1]"), "{e}");
    }
}

/// Out of range: δ outside [0.5, 4], fd > fs in either form, an unknown form.
#[test]
fn bad_forms_and_exponents_are_refused_with_the_range() {
    let text = file_with(&["valve_stiction", "load_friction"]);
    let set = |path: &str, raw: &str| {
        Model::from_toml_with(&text, &[(path.into(), raw.into())], &[])
            .unwrap_err()
            .to_string()
    };
    let e = set("effects.load_friction.stribeck_exponent", "0.4");
    assert!(
        e.contains("stribeck_exponent") && e.contains("[0.5, 4]"),
        "{e}"
    );
    let e = set("effects.load_friction.stribeck_exponent", "4.5");
    assert!(e.contains("[0.5, 4]"), "{e}");
    let e = set("effects.valve_stiction.form", "lugre");
    assert!(
        ["karnopp", "two_parameter", "kano", "choudhury"]
            .iter()
            .all(|f| e.contains(f)),
        "the refusal lists every form: {e}"
    );
    // Each form named in the refusal is taken, and printed back.
    for form in ["kano", "choudhury"] {
        let m = Model::from_toml_with(
            &text,
            &[("effects.valve_stiction.form".into(), form.into())],
            &[],
        )
        .unwrap();
        assert_eq!(
            m.effect("valve_stiction").and_then(|e| e.form_name()),
            Some(form)
        );
        assert!(m.to_toml().contains(&format!("form = \"{form}\"")));
    }
    let e = Model::from_toml_with(
        &text,
        &[
            ("effects.valve_stiction.form".into(), "two_parameter".into()),
            ("effects.valve_stiction.coulomb_frac".into(), "0.02".into()),
        ],
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("coulomb_frac"), "{e}");
}
