//! What each kind of job does: the stored runs and model read back, then
//! a fit, a validation or a diagnosis, its report, recording and fitted
//! model stored.

use super::*;

/// The name a stored run has in fits and reports: `run<ID>`.
pub fn run_label(id: i64) -> String {
    format!("run{id}")
}

/// Reads stored run `id` as the analysis sees it.
pub fn load_run(catalog: &dyn Catalog, store: &Store, id: i64) -> anyhow::Result<RunData> {
    let r = catalog
        .run(id)?
        .ok_or_else(|| anyhow::anyhow!("run {id} does not exist"))?;
    let bytes = store.read(&r.run.sha256)?;
    let format = fmscope_ingest::Format::named(&r.run.format)
        .ok_or_else(|| anyhow::anyhow!("unknown stored format `{}`", r.run.format))?;
    let log =
        fmscope_ingest::read_bytes(format, Path::new(&r.run.name), &bytes, Some(&r.run.axis))?;
    Ok(glue::run_data_of(&log, &run_label(id)))
}

/// Reads stored model `id`: its TOML text and the checked model.
pub fn load_model(
    catalog: &dyn Catalog,
    store: &Store,
    id: i64,
) -> anyhow::Result<(String, Model)> {
    let m = catalog
        .model(id)?
        .ok_or_else(|| anyhow::anyhow!("model {id} does not exist"))?;
    let text = String::from_utf8(store.read(&m.sha256)?)?;
    let model = Model::from_toml_with(&text, &[], &[])?;
    Ok((m.name, model))
}

pub(super) fn run_job(ctx: &Ctx, job: &Job, rep: &Reporter) -> anyhow::Result<Outcome> {
    rep.report(0.0, "reading the runs");
    let (name, model) = load_model(&*ctx.catalog, &ctx.store, job.model)?;
    let runs = job
        .runs
        .iter()
        .map(|&id| {
            rep.stop.check();
            load_run(&*ctx.catalog, &ctx.store, id)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    match job.kind.as_str() {
        "fit" => fit_job(ctx, job, rep, &name, &model, &runs),
        "validate" => validate_job(ctx, rep, &model, &runs),
        "diagnose" => diagnose_job(ctx, job, rep, &model, runs),
        k => anyhow::bail!("unknown job kind `{k}`: expected fit, validate or diagnose"),
    }
}

/// Saves a scene as an .rrd in the store.
fn store_scene(ctx: &Ctx, scene: &fmscope_viewer::Scene) -> anyhow::Result<String> {
    let tmp = ctx.store.tmp_path("rrd");
    glue::save_scene(&tmp, scene)?;
    Ok(ctx.store.put_file(&tmp)?)
}

fn fit_job(
    ctx: &Ctx,
    job: &Job,
    rep: &Reporter,
    name: &str,
    model: &Model,
    runs: &[RunData],
) -> anyhow::Result<Outcome> {
    let subs = glue::DEFAULT_FIT_SUBSYSTEMS;
    let opts = FitOptions {
        max_iterations: 30,
        ..FitOptions::default()
    };
    let fitted = glue::fit_model(model, runs, &subs, &[], &opts, &mut |k, p| {
        let f =
            (k as f64 + p.iteration as f64 / p.max_iterations.max(1) as f64) / subs.len() as f64;
        rep.report(
            f,
            &format!(
                "{}: iteration {}/{}, cost {:.4e}",
                p.subsystem.name(),
                p.iteration,
                p.max_iterations,
                p.cost
            ),
        );
    })?;
    let text = format!(
        "# fitted by fmscope serve (job {}) from {}\n{}",
        job.id,
        runs.iter()
            .map(|r| r.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        fitted.model.to_toml()
    );
    let sha = ctx.store.put(text.as_bytes())?;
    let fitted_on: Vec<i64> = job
        .runs
        .iter()
        .copied()
        .filter(|&id| fitted.model.fit.fitted_on.contains(&run_label(id)))
        .collect();
    // A rerun of a job killed after it stored its model keeps that version
    // (the same bytes: the fit is deterministic) instead of adding another.
    let info = match ctx.catalog.model_of_job(job.id)? {
        Some(m) => m,
        None => ctx
            .catalog
            .insert_model(name, &sha, &fitted_on, Some(job.id))?,
    };
    rep.report(0.95, "recording");
    let models = [
        fmscope_viewer::ModelInput::new("before", model.clone()),
        fmscope_viewer::ModelInput::new("fitted", fitted.model.clone()),
    ];
    let scene = fmscope_viewer::Scene::compute(runs, &models, &Default::default()).with_documents(
        fmscope_viewer::Documents {
            fit: Some(fmscope_viewer::docs::fit_table(&fitted.results)),
            diagnosis: None,
        },
    );
    let rrd = store_scene(ctx, &scene)?;
    Ok((
        serde_json::to_value(&fitted.results)?,
        Some(rrd),
        Some(info.id),
    ))
}

fn validate_job(
    ctx: &Ctx,
    rep: &Reporter,
    model: &Model,
    runs: &[RunData],
) -> anyhow::Result<Outcome> {
    rep.report(0.1, "checking each subsystem");
    let report = glue::validate_runs(model, runs, &[], &ValidateOptions::default())?;
    rep.report(0.8, "recording");
    let models = [fmscope_viewer::ModelInput::new("model", model.clone())];
    let scene = fmscope_viewer::Scene::compute(runs, &models, &Default::default());
    let rrd = store_scene(ctx, &scene)?;
    Ok((serde_json::to_value(&report)?, Some(rrd), None))
}

fn diagnose_job(
    ctx: &Ctx,
    job: &Job,
    rep: &Reporter,
    model: &Model,
    runs: Vec<RunData>,
) -> anyhow::Result<Outcome> {
    let (fit_runs, held, how) = glue::split_runs(runs, &model.fit.fitted_on);
    // As `fmscope diagnose` with the job's flags (checked when queued).
    let opts = glue::diagnose_options(&job.options.clone().unwrap_or_default().thresholds())?;
    let total = fmscope_plant::EFFECT_NAMES
        .iter()
        .filter(|e| model.effect(e).is_none())
        .count()
        .max(1);
    let done = AtomicUsize::new(0);
    rep.report(0.0, &how);
    let d = diagnose(model, &fit_runs, &held, &[], &opts, &|e| {
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        rep.report(
            0.9 * n as f64 / total as f64,
            &format!("candidate {n}/{total}: {e}"),
        );
    })?;
    rep.report(0.9, "recording");
    let scene = glue::diagnosis_scene(model, &fit_runs, &held, &d, &opts.fit)?;
    let rrd = store_scene(ctx, &scene)?;
    Ok((serde_json::to_value(&d)?, Some(rrd), None))
}
