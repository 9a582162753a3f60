//! The web page at `/`: server-rendered HTML, no build step. The runs of a
//! table and axis with each run's measures, what fails, the stiction trend
//! as an inline SVG plot, links to the rerun web viewer, and an upload form
//! (a few lines of inline script send the file with the token).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Arc;

use axum::extract::{Query, State};
use axum::response::Html;

use crate::App;
use crate::api::ApiError;
use crate::catalog::{Job, Run, RunFilter};

/// Text made safe for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

/// Every `*_pass: false` in a report, by its JSON path: the measures that
/// fail the seed's limits.
pub fn failing_measures(v: &serde_json::Value) -> Vec<String> {
    fn walk(v: &serde_json::Value, path: &str, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    if k.ends_with("_pass") && x == &serde_json::Value::Bool(false) {
                        out.push(p);
                    } else {
                        walk(x, &p, out);
                    }
                }
            }
            serde_json::Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(x, &format!("{path}[{i}]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(v, "", &mut out);
    out
}

/// The stiction index of a metrics entry [%], when the run measured one.
pub fn stiction_pct(metrics: &serde_json::Value) -> Option<f64> {
    metrics["report"]["stiction"]["stiction_index_pct"].as_f64()
}

/// The subsystems a diagnosis found failing: the counting effect's that
/// the verdict names (the first counting one of the ranking), and those no
/// effect of the catalogue explains.
pub fn failing_subsystems(diagnosis: &serde_json::Value) -> Vec<String> {
    let mut out = Vec::new();
    if diagnosis["verdict"] == "missing_effect"
        && let Some(best) = diagnosis["ranking"]
            .as_array()
            .and_then(|r| r.iter().find(|e| e["significant"] == true))
        && let Some(s) = best["subsystem"].as_str()
    {
        out.push(format!(
            "{s} (missing {})",
            best["effect"].as_str().unwrap_or("?")
        ));
    }
    if diagnosis["verdict"] == "unsupported_effect" {
        // The verdict names the removal that cuts the held-out error most.
        let cut = |q: &serde_json::Value| {
            let (w, wo) = (q["error_with"].as_f64(), q["error_without"].as_f64());
            match (w, wo) {
                (Some(w), Some(wo)) if w > 0.0 => (w - wo) / w,
                _ => f64::NEG_INFINITY,
            }
        };
        if let Some(q) = diagnosis["questioned"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|q| q["removal_counts"] == true)
            .max_by(|a, b| cut(a).total_cmp(&cut(b)))
            && let Some(s) = q["subsystem"].as_str()
        {
            out.push(format!(
                "{s} ({} not supported by the data)",
                q["effect"].as_str().unwrap_or("?")
            ));
        }
    }
    for u in diagnosis["unexplained"].as_array().into_iter().flatten() {
        if let Some(s) = u["subsystem"].as_str() {
            out.push(format!("{s} (beyond the catalogue)"));
        }
    }
    out
}

/// An inline SVG plot of (label, value) points in order, with a dashed
/// line at `limit` when given.
pub fn svg_plot(points: &[(String, f64)], y_label: &str, limit: Option<f64>) -> String {
    let (w, h, l, r, t, b) = (720.0, 240.0, 56.0, 16.0, 16.0, 40.0);
    let mut s = format!(
        r#"<svg id="trend" xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" role="img" aria-label="{}">"#,
        esc(y_label)
    );
    s += r##"<rect width="100%" height="100%" fill="#fff"/>"##;
    if points.is_empty() {
        s += r##"<text x="360" y="120" text-anchor="middle" fill="#666">no run with a stiction index yet</text></svg>"##;
        return s;
    }
    let ymax = points
        .iter()
        .map(|p| p.1)
        .chain(limit)
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 1.15;
    let n = points.len();
    let x = |i: usize| {
        l + (w - l - r)
            * if n == 1 {
                0.5
            } else {
                i as f64 / (n - 1) as f64
            }
    };
    let y = |v: f64| t + (h - t - b) * (1.0 - v / ymax);
    let _ = write!(
        s,
        r##"<line x1="{l}" y1="{0}" x2="{1}" y2="{0}" stroke="#444"/><line x1="{l}" y1="{t}" x2="{l}" y2="{0}" stroke="#444"/>"##,
        h - b,
        w - r
    );
    for k in 0..=4 {
        let v = ymax * k as f64 / 4.0;
        let _ = write!(
            s,
            r##"<text x="{}" y="{}" font-size="11" text-anchor="end" fill="#333">{v:.2}</text>"##,
            l - 4.0,
            y(v) + 4.0
        );
    }
    let _ = write!(
        s,
        r##"<text x="14" y="{}" font-size="12" transform="rotate(-90 14 {0})" text-anchor="middle">{}</text>"##,
        (h - b + t) / 2.0,
        esc(y_label)
    );
    if let Some(lim) = limit {
        let _ = write!(
            s,
            r##"<line x1="{l}" y1="{0}" x2="{1}" y2="{0}" stroke="#c00" stroke-dasharray="6 4"/><text x="{1}" y="{2}" font-size="11" text-anchor="end" fill="#c00">alert {lim:.2}</text>"##,
            y(lim),
            w - r,
            y(lim) - 4.0
        );
    }
    let path: Vec<String> = points
        .iter()
        .enumerate()
        .map(|(i, p)| format!("{:.1},{:.1}", x(i), y(p.1)))
        .collect();
    let _ = write!(
        s,
        r##"<polyline fill="none" stroke="#1f77b4" stroke-width="2" points="{}"/>"##,
        path.join(" ")
    );
    for (i, p) in points.iter().enumerate() {
        let _ = write!(
            s,
            r##"<circle class="pt" cx="{:.1}" cy="{:.1}" r="4" fill="#1f77b4"><title>{}: {:.3}</title></circle><text x="{0:.1}" y="{}" font-size="10" text-anchor="middle">{}</text>"##,
            x(i),
            y(p.1),
            esc(&p.0),
            p.1,
            h - b + 14.0,
            esc(&p.0)
        );
    }
    s += "</svg>";
    s
}

/// The latest finished diagnosis of each run.
fn diagnoses_by_run(jobs: &[Job]) -> BTreeMap<i64, (i64, serde_json::Value)> {
    let mut m = BTreeMap::new();
    for j in jobs {
        if j.kind == "diagnose"
            && j.status == "done"
            && let Some(r) = &j.result
        {
            for &run in &j.runs {
                m.insert(run, (j.id, r.clone()));
            }
        }
    }
    m
}

/// `GET /?table=&axis=`: the page.
pub async fn index(
    State(app): State<Arc<App>>,
    Query(f): Query<RunFilter>,
) -> Result<Html<String>, ApiError> {
    let cat = app.catalog.clone();
    let f2 = f.clone();
    let app2 = app.clone();
    let (all, runs, metrics, jobs, trend) = tokio::task::spawn_blocking(move || {
        let all = cat.list_runs(&RunFilter::default())?;
        let runs = cat.list_runs(&f2)?;
        let metrics: Vec<serde_json::Value> = runs
            .iter()
            .map(|r| cat.run_metrics(r.id).map(Option::unwrap_or_default))
            .collect::<anyhow::Result<_>>()?;
        let jobs = cat.jobs()?;
        let trend = match (&f2.table, &f2.axis) {
            (Some(t), Some(a)) => Some(crate::trend::compute(&app2, t, a, None)?),
            _ => None,
        };
        anyhow::Ok((all, runs, metrics, jobs, trend))
    })
    .await
    .map_err(|e| ApiError(axum::http::StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    Ok(Html(render(
        &app,
        &f,
        &all,
        &runs,
        &metrics,
        &jobs,
        trend.as_ref(),
    )))
}

/// The page's head, its style and its heading.
const HEAD: &str = r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>fmscope</title>
<style>body{font-family:sans-serif;margin:1.5em;color:#222}table{border-collapse:collapse;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}th{background:#eee}
.fail{color:#b00}.ok{color:#070}nav a{margin-right:.8em}form{margin:1em 0}</style></head><body>
<h1>fmscope: test runs</h1>"#;

/// The upload form, the few lines of script that send the file with the
/// token, and the links to the API.
const UPLOAD: &str = r#"<h3>Upload a log</h3>
<form id="upload"><input type="file" id="file" required> <input type="password" id="token" placeholder="write token" required size="40">
<button type="submit">Upload</button> <span id="status"></span></form>
<script>
document.getElementById('upload').addEventListener('submit', async (e) => {
  e.preventDefault();
  const f = document.getElementById('file').files[0];
  const s = document.getElementById('status');
  s.textContent = 'uploading ' + f.name + ' ...';
  const r = await fetch('/api/v1/runs?name=' + encodeURIComponent(f.name), {method: 'POST',
    headers: {'Authorization': 'Bearer ' + document.getElementById('token').value}, body: f});
  const j = await r.json();
  s.textContent = r.ok ? ('stored as run ' + j.id) : ('refused (' + r.status + '): ' + j.error);
  if (r.ok) setTimeout(() => location.reload(), 500);
});
</script>
<p><a href="/openapi.json">OpenAPI document</a> · <a href="/api/v1/jobs">jobs</a> · <a href="/api/v1/models">models</a></p>
</body></html>"#;

fn render(
    app: &App,
    f: &RunFilter,
    all: &[Run],
    runs: &[Run],
    metrics: &[serde_json::Value],
    jobs: &[Job],
    trend: Option<&fmscope_analysis::trend::Trend>,
) -> String {
    let mut h = String::new();
    h += HEAD;
    nav(&mut h, all);
    title(&mut h, f, runs);
    match trend {
        // The trend: each used run's estimate, the threshold, the alert.
        Some(tr) => trend_section(&mut h, tr),
        // Across tables no trend is meaningful: the model-free index per run.
        None => index_section(&mut h, runs, metrics),
    }
    runs_table(&mut h, app, runs, metrics, jobs);
    h += UPLOAD;
    h
}

/// A link to each table and axis that has runs.
fn nav(h: &mut String, all: &[Run]) {
    let mut pairs: Vec<(String, String)> = all
        .iter()
        .map(|r| (r.table.clone().unwrap_or_default(), r.axis.clone()))
        .collect();
    pairs.sort();
    pairs.dedup();
    *h += "<nav>Table / axis: <a href=\"/\">all</a>";
    for (t, a) in &pairs {
        let _ = write!(
            h,
            r#"<a href="/?table={}&amp;axis={}">{} / {}</a>"#,
            crate::api::url_encode(t),
            crate::api::url_encode(a),
            esc(if t.is_empty() { "(no table)" } else { t }),
            esc(a)
        );
    }
    *h += "</nav>";
}

/// The heading: which runs are shown, and how many.
fn title(h: &mut String, f: &RunFilter, runs: &[Run]) {
    let title = match (&f.table, &f.axis) {
        (Some(t), Some(a)) => format!("{t} / {a}"),
        (Some(t), None) => t.clone(),
        (None, Some(a)) => format!("axis {a}"),
        (None, None) => "all tables and axes".into(),
    };
    let _ = write!(
        h,
        "<h2 id=\"title\">{} — {} run(s)</h2>",
        esc(&title),
        runs.len()
    );
}

/// The stiction trend of one table and axis: the plot, the alert, the
/// forecast and the trend's warnings.
fn trend_section(h: &mut String, tr: &fmscope_analysis::trend::Trend) {
    let points: Vec<(String, f64)> = tr
        .runs
        .iter()
        .filter(|r| r.used)
        .filter_map(|r| {
            Some((
                format!("#{}", r.run.trim_start_matches("run")),
                100.0 * r.estimate?,
            ))
        })
        .collect();
    *h += "<h3>Valve stiction trend</h3>";
    *h += &svg_plot(
        &points,
        "stiction [% of spool span]",
        Some(100.0 * tr.threshold),
    );
    let _ = write!(
        h,
        r#"<p id="alert" class="{}">{}</p>"#,
        if tr.alert.is_some() { "fail" } else { "ok" },
        esc(&match &tr.alert {
            Some(a) => format!("ALERT ({}) at {}: {}", a.kind, a.run, a.reason),
            None => format!(
                "no alert: {} of {} run(s) estimated, threshold {:.1} % of the spool span",
                points.len(),
                tr.runs.len(),
                100.0 * tr.threshold
            ),
        })
    );
    if let Some(fc) = &tr.forecast {
        let _ = write!(
            h,
            "<p>forecast: crosses the threshold on {} ({} to {})</p>",
            esc(&fc.crossing_date),
            esc(&fc.lo_date),
            esc(fc.hi_date.as_deref().unwrap_or("never"))
        );
    }
    for w in &tr.warnings {
        let _ = write!(h, "<p class=\"fail\">warning: {}</p>", esc(w));
    }
}

/// The stiction index of each run that measured one.
fn index_section(h: &mut String, runs: &[Run], metrics: &[serde_json::Value]) {
    let points: Vec<(String, f64)> = runs
        .iter()
        .zip(metrics)
        .filter_map(|(r, m)| stiction_pct(m).map(|v| (format!("#{}", r.id), v)))
        .collect();
    *h += "<h3>Stiction index by run (choose a table and axis for the trend)</h3>";
    *h += &svg_plot(&points, "stiction index [%]", None);
}

/// One row per run: its measures, what fails, and its links.
fn runs_table(
    h: &mut String,
    app: &App,
    runs: &[Run],
    metrics: &[serde_json::Value],
    jobs: &[Job],
) {
    let diag = diagnoses_by_run(jobs);
    *h += r#"<h3>Runs</h3><table id="runs"><tr><th>run</th><th>file</th><th>test</th><th>started</th><th>samples</th><th>peak rate [deg/s]</th><th>stiction index [%]</th><th>failing measures</th><th>failing subsystems</th><th>warnings</th><th>view</th></tr>"#;
    for (r, m) in runs.iter().zip(metrics) {
        run_row(h, app, r, m, diag.get(&r.id));
    }
    *h += "</table>";
}

/// A run's row; `diagnosis` is its latest finished diagnosis (job, result).
fn run_row(
    h: &mut String,
    app: &App,
    r: &Run,
    m: &serde_json::Value,
    diagnosis: Option<&(i64, serde_json::Value)>,
) {
    let fails = failing_measures(&m["report"]);
    let subs = diagnosis.map(|(j, d)| (j, failing_subsystems(d)));
    let peak = m["report"]["peak_rate_deg_s"]
        .as_f64()
        .map_or("—".into(), |v| format!("{v:.2}"));
    let stic = stiction_pct(m).map_or("—".into(), |v| format!("{v:.3}"));
    let nwarn = m["report"]["warnings"].as_array().map_or(0, Vec::len);
    let _ = write!(
        h,
        r#"<tr class="run" data-id="{id}"><td>#{id}</td><td>{name}</td><td>{test}</td><td>{started}</td><td>{samples}</td><td>{peak}</td><td>{stic}</td><td class="{fc}">{fails}</td><td class="{sc}">{subs}</td><td>{nwarn}</td>
<td><a href="/api/v1/runs/{id}/metrics">metrics</a> · <a href="/api/v1/runs/{id}/recording.rrd">.rrd</a> · <a class="viewer" href="{view}">web viewer</a>{djob}</td></tr>"#,
        id = r.id,
        name = esc(&r.name),
        test = esc(r.test.as_deref().unwrap_or("")),
        started = esc(r.started_at.as_deref().unwrap_or(&r.uploaded_at)),
        samples = r.samples,
        fc = if fails.is_empty() { "ok" } else { "fail" },
        fails = if fails.is_empty() {
            "none".to_string()
        } else {
            esc(&fails.join(", "))
        },
        sc = match &subs {
            Some((_, s)) if !s.is_empty() => "fail",
            Some(_) => "ok",
            None => "",
        },
        subs = match &subs {
            Some((_, s)) if !s.is_empty() => esc(&s.join(", ")),
            Some(_) => "none".into(),
            None => "not diagnosed".into(),
        },
        view = esc(&crate::api::viewer_link(
            app,
            &format!("/api/v1/runs/{}/recording.rrd", r.id)
        )),
        djob = match &subs {
            Some((j, _)) => format!(
                r#" · <a href="{}">diagnosis (job {j})</a>"#,
                esc(&crate::api::viewer_link(
                    app,
                    &format!("/api/v1/jobs/{j}/recording.rrd")
                ))
            ),
            None => String::new(),
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_failing_measures_are_every_false_pass_by_path() {
        let v = serde_json::json!({
            "sizing": {"rate_pass": false, "acc_pass": true},
            "steps": [{"overshoot_pass": true}, {"overshoot_pass": false}],
        });
        assert_eq!(
            failing_measures(&v),
            ["sizing.rate_pass", "steps[1].overshoot_pass"]
        );
    }

    #[test]
    fn inv_failing_subsystems_of_a_diagnosis() {
        let d = serde_json::json!({
            "verdict": "missing_effect",
            "ranking": [{"effect": "valve_stiction", "subsystem": "valve", "significant": true}],
            "unexplained": [{"subsystem": "load"}],
        });
        assert_eq!(
            failing_subsystems(&d),
            [
                "valve (missing valve_stiction)",
                "load (beyond the catalogue)"
            ]
        );
        let ok = serde_json::json!({"verdict": "adequate", "ranking": [], "unexplained": []});
        assert!(failing_subsystems(&ok).is_empty());
        // The removal the verdict names: the larger cut of the two counting.
        let wrong = serde_json::json!({
            "verdict": "unsupported_effect",
            "ranking": [],
            "questioned": [
                {"effect": "internal_leakage", "subsystem": "valve", "removal_counts": true,
                 "error_with": 0.1, "error_without": 0.07},
                {"effect": "orifice_nonlinearity", "subsystem": "valve", "removal_counts": true,
                 "error_with": 0.1, "error_without": 0.01},
                {"effect": "load_friction", "subsystem": "load", "removal_counts": false,
                 "error_with": 0.1, "error_without": 0.001},
            ],
            "unexplained": [],
        });
        assert_eq!(
            failing_subsystems(&wrong),
            ["valve (orifice_nonlinearity not supported by the data)"]
        );
    }

    #[test]
    fn inv_html_is_escaped() {
        assert_eq!(
            esc("<a href='x'>&\"</a>"),
            "&lt;a href=&#39;x&#39;&gt;&amp;&quot;&lt;/a&gt;"
        );
    }
}
