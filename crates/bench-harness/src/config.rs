//! Controller settings: the paper's defaults, overridable from the scenario file's optional
//! `[controllers]` section and then from the command line.
//!
//! ```toml
//! [controllers]            # optional, in the scenario file; every key optional
//! noise_components = 5     # L_w: Diracs of the process-noise DM used by the pds/dm predictions
//! [controllers.pds]
//! schedule = [25, 20, 14, 8, 1, 1, 1]   # horizon = schedule length
//! [controllers.det]
//! horizon = 8
//! [controllers.ekf]
//! horizon = 4
//! mc_samples = 100
//! [controllers.dm]
//! horizon = 4
//! components = 20
//! [controllers.reducer]    # the Dirac-mixture reducer of pds and dm (dm-reduce)
//! thorough = false         # true: ReducerOptions::thorough() (three-start race, ~3x the time)
//! max_step = 0.3           # trust-region step limit per point (whitened units); absent: none
//! ```
//!
//! The section belongs to the harness, not to the scenario format of `robot-walker`: the harness
//! blanks its lines (keeping the line count, so `robot-walker`'s error positions stay right)
//! before handing the rest of the file to [`robot_walker::Scenario`]. Only the table-header form
//! (`[controllers]`, `[controllers.pds]`, ...) is recognised.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{HarnessError, Result};

/// The four methods of the paper.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// PDS-SNMPC: Dirac-mixture prediction with a shrinking component schedule.
    Pds,
    /// Deterministic NMPC on the particle-filter mean.
    Det,
    /// EKF estimation and EKF-style prediction with Monte-Carlo expected values.
    Ekf,
    /// Dirac-mixture NMPC with a constant number of components.
    Dm,
}

impl Method {
    /// All four, in the paper's table order.
    pub const ALL: [Method; 4] = [Method::Pds, Method::Det, Method::Ekf, Method::Dm];

    /// Short name used on the command line and in records.
    pub fn name(self) -> &'static str {
        match self {
            Method::Pds => "pds",
            Method::Det => "det",
            Method::Ekf => "ekf",
            Method::Dm => "dm",
        }
    }

    /// Parses a short name.
    pub fn from_name(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// PDS-SNMPC settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdsConfig {
    /// Diracs at each prediction depth; the horizon is its length.
    pub schedule: Vec<usize>,
}

/// Deterministic NMPC settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetConfig {
    /// Horizon.
    pub horizon: usize,
}

/// EKF-NMPC settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfConfig {
    /// Horizon.
    pub horizon: usize,
    /// Monte-Carlo samples per expected value.
    pub mc_samples: usize,
}

/// Constant-DM NMPC settings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmConfig {
    /// Horizon.
    pub horizon: usize,
    /// Diracs at every depth.
    pub components: usize,
}

/// Settings of the Dirac-mixture reducer used by the pds and dm predictions (`dm-reduce`);
/// the defaults are `dm_reduce::ReducerOptions::default()`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReducerConfig {
    /// Use `ReducerOptions::thorough()` (a race of three starts) instead of the single start.
    pub thorough: bool,
    /// `ReducerOptions::max_step`: the farthest one point may move per trust-region iteration,
    /// in whitened coordinates; `None`: no limit (the default).
    pub max_step: Option<f64>,
}

impl ReducerConfig {
    /// The reducer options these settings describe.
    pub fn options(&self) -> dm_reduce::ReducerOptions {
        let mut options =
            if self.thorough { dm_reduce::ReducerOptions::thorough() } else { Default::default() };
        if let Some(step) = self.max_step {
            options.max_step = step;
        }
        options
    }
}

/// Settings of all controllers, with the paper's values as defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllersConfig {
    /// L_w, the size of the process-noise Dirac mixture in the pds/dm predictions.
    pub noise_components: usize,
    /// PDS-SNMPC.
    pub pds: PdsConfig,
    /// Deterministic NMPC.
    pub det: DetConfig,
    /// EKF-NMPC.
    pub ekf: EkfConfig,
    /// Constant-DM NMPC.
    pub dm: DmConfig,
    /// The reducer of the pds and dm predictions.
    pub reducer: ReducerConfig,
}

/// Default L_w when neither the file nor the command line sets it.
pub const DEFAULT_NOISE_COMPONENTS: usize = nmpc_tree::DEFAULT_NOISE_COMPONENTS;

impl Default for ControllersConfig {
    fn default() -> Self {
        ControllersConfig {
            noise_components: DEFAULT_NOISE_COMPONENTS,
            pds: PdsConfig { schedule: vec![25, 20, 14, 8, 1, 1, 1] },
            det: DetConfig { horizon: 8 },
            ekf: EkfConfig { horizon: 4, mc_samples: 100 },
            dm: DmConfig { horizon: 4, components: 20 },
            reducer: ReducerConfig::default(),
        }
    }
}

impl ControllersConfig {
    /// Checks that every setting is usable; `origin` names the source in errors.
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] naming the field.
    pub fn validate(&self, origin: &Path) -> Result<()> {
        let bad =
            |field: &str, why: &str| Err(HarnessError::input(origin, format!("controllers.{field}: {why}")));
        if self.noise_components == 0 {
            return bad("noise_components", "must be at least 1");
        }
        if self.pds.schedule.is_empty() {
            return bad("pds.schedule", "must have at least one entry (its length is the horizon)");
        }
        if self.pds.schedule.contains(&0) {
            return bad("pds.schedule", "entries must be at least 1");
        }
        if self.pds.schedule.windows(2).any(|w| w[1] > w[0]) {
            return bad("pds.schedule", "must not increase (a reduction cannot add components)");
        }
        if self.det.horizon == 0 {
            return bad("det.horizon", "must be at least 1");
        }
        if self.ekf.horizon == 0 {
            return bad("ekf.horizon", "must be at least 1");
        }
        if self.ekf.mc_samples == 0 {
            return bad("ekf.mc_samples", "must be at least 1");
        }
        if self.dm.horizon == 0 {
            return bad("dm.horizon", "must be at least 1");
        }
        if self.dm.components == 0 {
            return bad("dm.components", "must be at least 1");
        }
        if let Some(step) = self.reducer.max_step
            && (step.is_nan() || step <= 0.0)
        {
            return bad("reducer.max_step", &format!("must be > 0, got {step}"));
        }
        Ok(())
    }

    /// The horizon of `method`.
    pub fn horizon(&self, method: Method) -> usize {
        match method {
            Method::Pds => self.pds.schedule.len(),
            Method::Det => self.det.horizon,
            Method::Ekf => self.ekf.horizon,
            Method::Dm => self.dm.horizon,
        }
    }

    /// The settings that affect `method`, as JSON (what its fingerprint covers).
    pub fn method_json(&self, method: Method, particles: usize) -> serde_json::Value {
        let mut json = self.method_json_without_reducer(method, particles);
        // The reducer settings count for the mixture methods only, and only when not the
        // defaults, so that fingerprints of runs made before the setting existed still match.
        if matches!(method, Method::Pds | Method::Dm)
            && self.reducer != ReducerConfig::default()
            && let Some(map) = json.as_object_mut()
        {
            map.insert(
                "reducer".into(),
                serde_json::json!({ "thorough": self.reducer.thorough, "max_step": self.reducer.max_step }),
            );
        }
        json
    }

    fn method_json_without_reducer(&self, method: Method, particles: usize) -> serde_json::Value {
        match method {
            Method::Pds => serde_json::json!({
                "schedule": self.pds.schedule, "noise_components": self.noise_components, "particles": particles
            }),
            Method::Det => serde_json::json!({ "horizon": self.det.horizon, "particles": particles }),
            Method::Ekf => {
                serde_json::json!({ "horizon": self.ekf.horizon, "mc_samples": self.ekf.mc_samples })
            }
            Method::Dm => serde_json::json!({
                "horizon": self.dm.horizon, "components": self.dm.components,
                "noise_components": self.noise_components, "particles": particles
            }),
        }
    }
}

/// Whether a trimmed line is a TOML table header (`[a.b]` or `[[a]]`), and its key.
fn table_header(line: &str) -> Option<&str> {
    let t = line.trim();
    let t = t.split_once('#').map_or(t, |(a, _)| a).trim();
    let inner = t
        .strip_prefix("[[")
        .and_then(|s| s.strip_suffix("]]"))
        .or_else(|| t.strip_prefix('[')?.strip_suffix(']'))?;
    let inner = inner.trim();
    let first = inner.chars().next()?;
    (first.is_ascii_alphabetic() || first == '_' || first == '"').then_some(inner)
}

/// Splits a scenario file's text into (text without the `[controllers]` tables, with their lines
/// blanked; the controllers tables' own text).
pub fn split_controllers(text: &str) -> (String, String) {
    let mut rest = String::with_capacity(text.len());
    let mut own = String::new();
    let mut inside = false;
    for line in text.split_inclusive('\n') {
        if let Some(key) = table_header(line) {
            let k = key.trim_matches('"');
            inside = k == "controllers" || k.starts_with("controllers.");
        }
        if inside {
            own.push_str(line);
            rest.push_str(if line.ends_with('\n') { "\n" } else { "" });
        } else {
            rest.push_str(line);
        }
    }
    (rest, own)
}

/// A loaded scenario file: the validated scenario, the controllers section, and the text's
/// fingerprint.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    /// Where it came from.
    pub path: PathBuf,
    /// The validated scenario.
    pub scenario: robot_walker::Scenario,
    /// Controller settings from the file (defaults where absent).
    pub controllers: ControllersConfig,
    /// FNV-1a of the whole file text, hex.
    pub text_hash: String,
}

impl ScenarioFile {
    /// Reads, splits and validates a scenario file.
    ///
    /// # Errors
    /// [`HarnessError::Io`] if unreadable; [`HarnessError::InvalidInput`] with `robot-walker`'s
    /// message (file, field, line/column) or for a bad `[controllers]` section.
    pub fn load(path: &Path) -> Result<ScenarioFile> {
        let text = std::fs::read_to_string(path).map_err(|e| HarnessError::io(path, e))?;
        let (rest, own) = split_controllers(&text);
        let scenario = robot_walker::Scenario::from_toml_str(&rest, path)
            .map_err(|e| HarnessError::input(path, e.to_string()))?;
        #[derive(Deserialize, Default)]
        #[serde(deny_unknown_fields)]
        struct Wrapper {
            #[serde(default)]
            controllers: Option<ControllersConfig>,
        }
        // `own` holds the section's lines only; parse errors are rare here, so rather than
        // re-map positions we name the section.
        let wrapper: Wrapper = toml::from_str(&own)
            .map_err(|e| HarnessError::input(path, format!("[controllers] section: {}", e.message())))?;
        let controllers = wrapper.controllers.unwrap_or_default();
        controllers.validate(path)?;
        Ok(ScenarioFile {
            path: path.to_path_buf(),
            scenario,
            controllers,
            text_hash: format!("{:016x}", crate::seeds::fnv1a64(text.as_bytes())),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn split_keeps_line_count_and_takes_only_controllers() {
        let text = "name = \"x\"\n[start]\nposition_mm = [\n  [0.0, 0.0],\n]\n[controllers]\nnoise_components = 3\n\
                    [controllers.pds]\nschedule = [3, 1]\n[[obstacles]]\nvertices_mm = []\n";
        let (rest, own) = split_controllers(text);
        assert_eq!(rest.lines().count(), text.lines().count());
        assert!(rest.contains("[[obstacles]]") && rest.contains("[0.0, 0.0],"));
        assert!(!rest.contains("noise_components"));
        assert!(own.contains("schedule = [3, 1]") && !own.contains("obstacles"));
        #[derive(Deserialize)]
        struct W {
            controllers: ControllersConfig,
        }
        let w: W = toml::from_str(&own).unwrap();
        assert_eq!(w.controllers.noise_components, 3);
        assert_eq!(w.controllers.pds.schedule, vec![3, 1]);
        assert_eq!(w.controllers.det.horizon, 8); // default kept
    }

    #[test]
    fn validation_names_the_field() {
        let p = Path::new("s.toml");
        let mut c = ControllersConfig::default();
        c.validate(p).unwrap();
        c.pds.schedule = vec![5, 8];
        assert!(c.validate(p).unwrap_err().to_string().contains("pds.schedule"));
        let mut c = ControllersConfig::default();
        c.ekf.mc_samples = 0;
        assert!(c.validate(p).unwrap_err().to_string().contains("ekf.mc_samples"));
        let mut c = ControllersConfig::default();
        c.dm.components = 0;
        assert!(c.validate(p).unwrap_err().to_string().contains("dm.components"));
        for bad in [0.0, -1.0, f64::NAN] {
            let mut c = ControllersConfig::default();
            c.reducer.max_step = Some(bad);
            assert!(c.validate(p).unwrap_err().to_string().contains("reducer.max_step"));
        }
    }

    #[test]
    fn reducer_settings_parse_and_count_in_mixture_fingerprints_only() {
        #[derive(Deserialize)]
        struct W {
            controllers: ControllersConfig,
        }
        let w: W = toml::from_str("[controllers.reducer]\nthorough = true\nmax_step = 0.25\n").unwrap();
        let c = w.controllers;
        c.validate(Path::new("s.toml")).unwrap();
        let o = c.reducer.options();
        assert_eq!(o.race_starts, dm_reduce::ReducerOptions::thorough().race_starts);
        assert!((o.max_step - 0.25).abs() < 1e-15);
        assert_eq!(ControllersConfig::default().reducer.options(), dm_reduce::ReducerOptions::default());
        let d = ControllersConfig::default();
        for m in Method::ALL {
            let changed = c.method_json(m, 500) != d.method_json(m, 500);
            assert_eq!(changed, matches!(m, Method::Pds | Method::Dm), "{m:?}");
            // The default settings leave the fingerprint as it was before the setting existed.
            assert_eq!(d.method_json(m, 500), d.method_json_without_reducer(m, 500));
        }
        let bad: std::result::Result<W, _> = toml::from_str("[controllers.reducer]\nstarts = 3\n");
        assert!(bad.is_err());
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = ControllersConfig::default();
        assert_eq!(c.horizon(Method::Pds), 7);
        assert_eq!(c.horizon(Method::Det), 8);
        assert_eq!(c.horizon(Method::Ekf), 4);
        assert_eq!(c.horizon(Method::Dm), 4);
        assert_eq!(c.ekf.mc_samples, 100);
        assert_eq!(c.dm.components, 20);
    }
}
