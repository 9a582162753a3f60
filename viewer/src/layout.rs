//! The blueprint: how a recording opens. Tabs: one per subsystem (first
//! the one asked for), then the measured signals, the seed's measures and
//! the documents. With several runs each tab holds a tab per run.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use crate::TIMELINE;
use crate::paths;
use crate::scene::{Measured, RunScene, Scene, SubsystemScene, Tab};

/// Views of the signals tab: title and the signals it draws.
const SIGNAL_GROUPS: [(&str, &[&str]); 5] = [
    ("position [deg]", &["demand_pos", "command_pos", "pos"]),
    ("rate [deg/s]", &["demand_vel", "command_vel", "vel"]),
    ("Δp [bar]", &["dp_demand", "dp", "supply_pressure"]),
    ("drive [V]", &["drive"]),
    ("current [mA]", &["current"]),
];

fn unit_of(signal: &str) -> &'static str {
    match signal {
        "dp" | "dp_demand" => "bar",
        "drive" => "V",
        "rate" | "vel" => "deg/s",
        _ => "deg",
    }
}

/// A tab per run when there are several, the single run's content otherwise.
fn per_run(
    scene: &Scene,
    name: &str,
    f: impl Fn(&RunScene) -> Option<ContainerLike>,
) -> Option<ContainerLike> {
    let mut items: Vec<ContainerLike> = Vec::new();
    for r in &scene.runs {
        if let Some(c) = f(r) {
            items.push(c);
        }
    }
    match items.len() {
        0 => None,
        1 => {
            let only = items.pop().expect("one item");
            Some(match only {
                ContainerLike::Vertical(v) => v.with_name(name).into(),
                ContainerLike::Horizontal(h) => h.with_name(name).into(),
                other => Vertical::new([other]).with_name(name).into(),
            })
        }
        _ => Some(Tabs::new(items).with_name(name).into()),
    }
}

fn signal_views(key: &str, names: &[&str]) -> Vec<ContainerLike> {
    let mut views: Vec<ContainerLike> = Vec::new();
    let other: Vec<String> = names
        .iter()
        .filter(|n| !SIGNAL_GROUPS.iter().any(|(_, g)| g.contains(n)))
        .map(|n| q(&paths::signal(key, n)))
        .collect();
    for (title, group) in SIGNAL_GROUPS {
        let present: Vec<String> = group
            .iter()
            .filter(|s| names.contains(s))
            .map(|s| q(&paths::signal(key, s)))
            .collect();
        if !present.is_empty() {
            views.push(TimeSeriesView::new(title).with_contents(present).into());
        }
    }
    if !other.is_empty() {
        views.push(
            TimeSeriesView::new("other signals")
                .with_contents(other)
                .into(),
        );
    }
    views
}

fn signals_tab(r: &RunScene) -> Option<ContainerLike> {
    let names: Vec<&str> = r.data.signals.keys().map(String::as_str).collect();
    let mut views = signal_views(&r.key, &names);
    if !r.missing_signals.is_empty() {
        views.push(
            TextDocumentView::new("missing signals")
                .with_contents([q(&format!("{}/signals/missing", paths::run_root(&r.key)))])
                .into(),
        );
    }
    Some(Vertical::new(views).with_name(r.key.clone()).into())
}

/// The layout of a live capture: its signals, grouped as a run's.
pub(crate) fn live_blueprint(key: &str, signals: &[String]) -> Blueprint {
    let names: Vec<&str> = signals.iter().map(String::as_str).collect();
    let mut views = signal_views(key, &names);
    views.push(
        TextDocumentView::new("capture")
            .with_contents([q(&format!("{}/note", paths::run_root(key)))])
            .into(),
    );
    Blueprint::new(Vertical::new(views))
        .with_auto_views(false)
        .with_time_panel(
            TimePanel::new()
                .with_timeline(TIMELINE)
                .with_state(PanelState::Collapsed),
        )
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

/// An entity path as a view's content query (absolute).
fn q(path: &str) -> String {
    format!("/{path}")
}

fn subsystem_tab(r: &RunScene, ss: &SubsystemScene) -> ContainerLike {
    let sub = ss.sub.name();
    let root = paths::subsystem(&r.key, sub);
    let summary: ContainerLike = TextDocumentView::new(format!("{sub}: fit per model"))
        .with_contents([q(&format!("{root}/summary"))])
        .into();
    if ss.outputs.is_empty() {
        return Vertical::new([summary]).with_name(r.key.clone()).into();
    }
    let mut demand = vec![q(&paths::signal(&r.key, "demand_pos"))];
    if sub == "compensator" {
        demand.push(q(&paths::signal(&r.key, "command_pos")));
    }
    let mut plots: Vec<ContainerLike> = vec![
        TimeSeriesView::new("demand [deg]")
            .with_contents(demand)
            .into(),
    ];
    let mut shares = vec![0.7f32];
    for o in &ss.outputs {
        let base = paths::output(&r.key, sub, o.signal);
        let measured = match o.measured {
            Measured::Signal(s) => q(&paths::signal(&r.key, s)),
            Measured::Derived(_) => q(&format!("{base}/measured")),
        };
        let u = unit_of(o.signal);
        plots.push(
            TimeSeriesView::new(format!("{} [{u}]: measured and models", o.signal))
                .with_contents([measured, q(&format!("{base}/model/**"))])
                .into(),
        );
        plots.push(
            TimeSeriesView::new(format!(
                "{} residual [{u}]: measured − model, ± band",
                o.signal
            ))
            .with_contents([
                q(&format!("{base}/residual/**")),
                q(&format!("{base}/band/**")),
            ])
            .into(),
        );
        shares.extend([1.6, 1.0]);
    }
    plots.push(
        TimeSeriesView::new("where it fails: out of band, by regime")
            .with_contents([q(&format!("{root}/failing/**"))])
            .into(),
    );
    shares.push(0.8);
    let side = Vertical::new([
        summary,
        TextLogView::new("out-of-band intervals")
            .with_contents([q(&format!("{root}/events"))])
            .into(),
    ])
    .with_row_shares([1.2, 1.0]);
    Horizontal::new([
        Vertical::new(plots).with_row_shares(shares).into(),
        side.into(),
    ])
    .with_column_shares([2.6, 1.4])
    .with_name(r.key.clone())
    .into()
}

fn measures_tab(r: &RunScene) -> Option<ContainerLike> {
    r.report.as_ref()?;
    let root = paths::run_root(&r.key);
    Some(
        Horizontal::new([
            TextDocumentView::new("measures")
                .with_contents([q(&format!("{root}/measures"))])
                .into(),
            Vertical::new([
                Spatial2DView::new("gain [dB] against frequency")
                    .with_contents([q(&format!("{root}/frf/gain/**"))])
                    .into(),
                Spatial2DView::new("phase [deg] against frequency")
                    .with_contents([q(&format!("{root}/frf/phase/**"))])
                    .into(),
                TextLogView::new("steps")
                    .with_contents([q(&format!("{root}/steps"))])
                    .into(),
            ])
            .with_row_shares([1.0, 1.0, 0.5])
            .into(),
        ])
        .with_column_shares([1.0, 1.6])
        .with_name(r.key.clone())
        .into(),
    )
}

pub(crate) fn blueprint(scene: &Scene) -> Blueprint {
    let mut tabs: Vec<(Tab, ContainerLike)> = Vec::new();
    if !scene.models.is_empty() {
        for &sub in &scene.options.subsystems {
            let tab = per_run(scene, sub.name(), |r| {
                r.subsystems
                    .iter()
                    .find(|s| s.sub == sub)
                    .map(|ss| subsystem_tab(r, ss))
            });
            tabs.extend(tab.map(|t| (Tab::Subsystem(sub), t)));
        }
    }
    tabs.extend(per_run(scene, "signals", signals_tab).map(|t| (Tab::Signals, t)));
    tabs.extend(per_run(scene, "measures", measures_tab).map(|t| (Tab::Measures, t)));
    let mut docs: Vec<ContainerLike> = vec![
        TextDocumentView::new("models")
            .with_contents(["/documents/models"])
            .into(),
    ];
    if scene.documents.fit.is_some() {
        docs.push(
            TextDocumentView::new("fit")
                .with_contents(["/documents/fit"])
                .into(),
        );
    }
    if scene.documents.diagnosis.is_some() {
        docs.push(
            TextDocumentView::new("diagnosis")
                .with_contents(["/documents/diagnosis"])
                .into(),
        );
    }
    if !scene.warnings.is_empty() {
        docs.push(
            TextDocumentView::new("what is missing")
                .with_contents(["/documents/warnings"])
                .into(),
        );
    }
    tabs.push((
        Tab::Documents,
        Horizontal::new(docs).with_name("documents").into(),
    ));
    // The tab asked for first (rerun opens a tab container on its first).
    if let Some(first) = scene.options.first_tab
        && let Some(i) = tabs.iter().position(|(t, _)| *t == first)
    {
        let t = tabs.remove(i);
        tabs.insert(0, t);
    }
    let tabs: Vec<ContainerLike> = tabs.into_iter().map(|(_, c)| c).collect();
    Blueprint::new(Tabs::new(tabs))
        .with_auto_views(false)
        .with_time_panel(
            TimePanel::new()
                .with_timeline(TIMELINE)
                .with_state(PanelState::Collapsed),
        )
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}
