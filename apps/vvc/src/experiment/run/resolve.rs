//! A run's configuration resolved once into the value every later step takes: its name,
//! its key (in its provenance), the first stage it boosts, the model-based table it reads,
//! the loaded network, devices and profile, and the configuration with every default
//! filled in.

use super::*;

/// The first stage of a boost: the RDRL run whose trained stage it learns on.
pub(super) struct Stage {
    /// The stage's run name (its folder beside the boost's).
    pub(super) name: String,
    /// The stage's configuration (as the user would write it: resolved when it is run).
    pub(super) cfg: RunConfig,
}

/// One run, resolved: what the store, the executors and the recorder read.
pub(super) struct ResolvedRun {
    /// The run name (`<case>-<method>-s<seed>-d<days>`), its folder and lock.
    pub(super) name: String,
    /// The configuration as it runs: every default filled in, derived fields set.
    pub(super) cfg: RunConfig,
    /// The inputs' hashes and the run key.
    pub(super) provenance: Provenance,
    /// The first stage of a boost.
    pub(super) first_stage: Option<Stage>,
    /// The cached model-based table the run reads: its own steps (MBO, AMBO) or its
    /// base's (a residual on AMBO).
    pub(super) table: Option<PolicyModel>,
    pub(super) net: Network,
    pub(super) devices: DeviceSet,
    pub(super) profile: Arc<Profile>,
}

impl ResolvedRun {
    /// The run key.
    pub(super) fn key(&self) -> &str {
        &self.provenance.run_key
    }
}

/// Validates `cfg`, loads what it runs on and resolves it.
pub(super) fn resolve(cfg: &RunConfig) -> Result<ResolvedRun, RunError> {
    let name = cfg.name();
    if name.len() > MAX_NAME_BYTES {
        return Err(RunError::Config {
            run: format!("{}…", runs::hash::short(&name, 40)),
            message: format!(
                "the run name is {} bytes, more than the {MAX_NAME_BYTES} a folder and lock file name may hold: write λ with fewer digits",
                name.len()
            ),
        });
    }
    cfg.validate().map_err(|message| RunError::Config {
        run: name.clone(),
        message,
    })?;
    let loaded = load(cfg, &name).map_err(|message| RunError::Setup {
        run: name.clone(),
        message,
    })?;
    let table = if cfg.method == Method::Mbo {
        Some(PolicyModel::Accurate)
    } else if key::reads_rx_scale(cfg) {
        Some(PolicyModel::Approximate {
            rx_scale: loaded.cfg.opf.rx_scale.ok_or_else(|| RunError::Config {
                run: name.clone(),
                message: "AMBO needs opf.rx_scale (the embedded feeders have the paper's; give it for any other case)".into(),
            })?,
        })
    } else {
        None
    };
    let first_stage = cfg.first_stage().map(|cfg| Stage {
        name: cfg.name(),
        cfg,
    });
    Ok(ResolvedRun {
        first_stage,
        table,
        ..loaded
    })
}

/// Loads the case, devices and profile and resolves every default of `cfg` from them:
/// the paper's devices, IB-ER scale and AMBO `rx_scale` only for a network whose numbers
/// are one of the embedded feeders'.
fn load(cfg: &RunConfig, name: &str) -> Result<ResolvedRun, String> {
    let case = load_case(&cfg.case).map_err(|e| e.to_string())?;
    let net = Network::from_case(&case).map_err(|e| e.to_string())?;
    let paper = net.embedded_match();
    let specs = match (&cfg.devices, paper) {
        (Some(d), _) => d.clone(),
        (None, Some(name)) => paper_default_devices(name)
            .ok_or_else(|| format!("no default devices for {name}"))?,
        (None, None) => {
            return Err(format!(
                "`{}` is not one of the embedded feeders, so it has no default devices: give them with --devices FILE (TOML or JSON) or `devices` in the run configuration",
                cfg.case
            ))
        }
    };
    let devices = DeviceSet::for_network(&net, &specs).map_err(|e| e.to_string())?;
    let profile = match &cfg.profile {
        Some(p) => Profile::from_path(Path::new(p)),
        None => Profile::embedded(),
    }
    .map_err(|e| e.to_string())?;
    let mut resolved = cfg.clone();
    resolved.provenance = None;
    let days = cfg.env.days;
    let in_profile = cfg
        .env
        .first_day
        .checked_add(days)
        .is_some_and(|end| end <= profile.n_days());
    if !in_profile {
        return Err(format!(
            "days {}..{}+{days} are outside the profile's {} days",
            cfg.env.first_day,
            cfg.env.first_day,
            profile.n_days()
        ));
    }
    resolved.train.total_steps = (days * STEPS_PER_DAY) as u64;
    resolved.train.seed = cfg.seed;
    resolved.sac.seed = cfg.seed;
    resolved.env.scenario = Some(cfg.env.scenario.unwrap_or_else(|| match paper {
        Some(name) => ScenarioConfig::paper(name),
        None => ScenarioConfig::default(),
    }));
    if resolved.opf.rx_scale.is_none() {
        resolved.opf.rx_scale = paper.and_then(paper_rx_scale);
    }
    resolved.devices = Some(specs.clone());
    if cfg.uses_droop() {
        resolved.droop = Some(cfg.droop.unwrap_or_default());
    }
    let provenance = key::provenance(&resolved, &net, &specs, &profile)?;
    resolved.provenance = Some(provenance.clone());
    Ok(ResolvedRun {
        name: name.to_string(),
        cfg: resolved,
        provenance,
        first_stage: None,
        table: None,
        net,
        devices,
        profile: Arc::new(profile),
    })
}
