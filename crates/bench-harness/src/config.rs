//! Controller settings and scenario files.
//!
//! A scenario file is the system's tables plus the experiment's: the top-level `system` key
//! (`"walker"`, the default: robot-walker's scenario format; `"unicycle"`:
//! [`crate::systems::unicycle`]'s; `"light-dark"`: [`crate::systems::light_dark`]'s), the optional `[controllers]` table, which reads straight
//! into [`MethodSettings`] (the paper's values as defaults), and the optional `[expect]` table
//! ([`crate::expect`]). Every key can be set from the command line with `--set KEY=VALUE`
//! ([`crate::overrides`]), through the same reading and checks as the file. The keys are
//! documented once, in the project's `docs/scenarios.md` ("Scenario file reference").

use std::path::{Path, PathBuf};

pub use crate::planners::{Method, MethodSettings};

use crate::error::{HarnessError, Result};

/// Checks that every setting is usable; `origin` names the source in errors.
///
/// # Errors
/// [`HarnessError::InvalidInput`] naming the field (`controllers.pds.schedule`, ...).
pub fn validate_settings(settings: &MethodSettings, origin: &Path) -> Result<()> {
    settings.validate().map_err(|e| match e {
        nmpc_tree::Error::InvalidParameter { name, reason } => {
            HarnessError::input(origin, format!("controllers.{name}: {reason}"))
        }
        other => HarnessError::input(origin, format!("controllers: {other}")),
    })
}

/// The settings that affect `method`, as JSON: what its run fingerprint covers. Its shape is
/// fixed (fingerprints of earlier outputs must stay valid, so `--resume` and `merge` keep
/// working across versions).
pub fn method_json(settings: &MethodSettings, method: Method, particles: usize) -> serde_json::Value {
    let mut json = method_json_without_reducer(settings, method, particles);
    // The reducer settings count for the mixture methods only, and only when they differ from
    // the converged single start the controllers used before these settings existed, so that
    // fingerprints of such runs still match (and runs with today's capped default do not).
    if matches!(method, Method::Pds | Method::ConstantDm)
        && settings.reducer != CONVERGED_REDUCER
        && let Some(map) = json.as_object_mut()
    {
        let r = &settings.reducer;
        map.insert(
            "reducer".into(),
            serde_json::json!({ "thorough": r.thorough, "max_step": r.max_step, "iterations": r.iterations }),
        );
    }
    json
}

/// The reducer settings of every pds/dm run before `iterations` existed: one start, no step
/// limit, reductions run to convergence (dm-reduce's library default of 100 iterations).
const CONVERGED_REDUCER: dm_reduce::ReducerSettings =
    dm_reduce::ReducerSettings { thorough: false, max_step: None, iterations: 100 };

fn method_json_without_reducer(
    settings: &MethodSettings,
    method: Method,
    particles: usize,
) -> serde_json::Value {
    let s = settings;
    let mut json = open_loop_json(settings, method, particles);
    // Branching counts only where it is on, so the fingerprints of open-loop runs stay as
    // they were.
    if let (Some(b), Some(map)) = (s.branching(method), json.as_object_mut()) {
        map.insert(
            "branching".into(),
            serde_json::json!({ "depths": b.depths(), "measurements": b.measurements() }),
        );
    }
    // The Gaussian tail counts only where it is on (more than one point).
    if method == Method::Pds
        && s.pds.tail_points != 1
        && let Some(map) = json.as_object_mut()
    {
        map.insert("tail_points".into(), serde_json::json!(s.pds.tail_points));
    }
    // The leaf counts only where it is not the terminal value, so the fingerprints of earlier
    // runs stay as they were.
    if s.leaf(method) != nmpc_tree::Leaf::Terminal
        && let Some(map) = json.as_object_mut()
    {
        map.insert("leaf".into(), serde_json::json!(s.leaf(method).name()));
    }
    // The POMCPOW discount counts only where it is not 1, as the fingerprints were before it.
    if matches!(method, Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x)
        && !crate::planners::is_one(&s.pomcpow.discount)
        && let Some(map) = json.as_object_mut()
    {
        map.insert("discount".into(), serde_json::json!(s.pomcpow.discount));
    }
    // The particle filter's options count only where they differ from the paper's SIR, so the
    // fingerprints of earlier runs stay as they were; the EKF planner has no particle filter.
    if method != Method::Ekf
        && s.particle_filter != estimators::ParticleFilterOptions::default()
        && let Some(map) = json.as_object_mut()
    {
        map.insert("particle_filter".into(), serde_json::to_value(s.particle_filter).unwrap_or_default());
    }
    json
}

fn open_loop_json(settings: &MethodSettings, method: Method, particles: usize) -> serde_json::Value {
    let s = settings;
    match method {
        Method::Pds => serde_json::json!({
            "schedule": s.pds.schedule.counts(), "noise_components": s.noise_components, "particles": particles
        }),
        Method::Det => serde_json::json!({ "horizon": s.det.horizon, "particles": particles }),
        Method::Ekf => {
            serde_json::json!({ "horizon": s.ekf.horizon, "mc_samples": s.ekf.mc_samples })
        }
        Method::ConstantDm => serde_json::json!({
            "horizon": s.dm.horizon, "components": s.dm.components,
            "noise_components": s.noise_components, "particles": particles
        }),
        Method::Pomcpow | Method::Pomcpow2x | Method::Pomcpow4x => {
            let p = &s.pomcpow;
            let iterations = p.iterations.saturating_mul(method.budget_multiple().unwrap_or(1));
            serde_json::json!({
                "horizon": p.horizon, "exploration": p.exploration, "k_observation": p.k_observation,
                "alpha_observation": p.alpha_observation, "iterations": iterations,
                "rollout": p.rollout, "particles": particles,
                // Existing observations drawn uniformly (POMCPOW.jl's), not by how often they
                // were chosen as before: runs of the earlier search are not resumed with it.
                "observation_choice": "uniform"
            })
        }
    }
}

/// The top-level keys of a scenario file that belong to the experiment, not to the system:
/// read by [`ScenarioFile::load`] into [`ExperimentTables`], while the system reads the rest.
pub const EXPERIMENT_KEYS: &[&str] = &["system", "controllers", "expect"];

/// The built-in systems a scenario file can name (`system = "..."`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SystemName {
    /// The paper's walking robot (robot-walker's scenario format).
    #[default]
    Walker,
    /// A unicycle on a circular lane with bearing-only beacons ([`crate::systems::unicycle`]).
    Unicycle,
    /// The Light Dark POMDP ([`crate::systems::light_dark`]).
    #[serde(rename = "light-dark")]
    LightDark,
}

impl SystemName {
    /// Its name in files.
    pub fn name(self) -> &'static str {
        match self {
            SystemName::Walker => "walker",
            SystemName::Unicycle => "unicycle",
            SystemName::LightDark => "light-dark",
        }
    }
}

/// The experiment's tables of a scenario file (every one optional).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentTables {
    /// Which built-in system the rest of the file describes.
    #[serde(default)]
    pub system: SystemName,
    /// The planners' settings (`[controllers]`; the paper's where absent).
    #[serde(default)]
    pub controllers: MethodSettings,
    /// What the comparison is expected to show (`[expect]`), checked by `report`.
    #[serde(default)]
    pub expect: Option<crate::expect::Expectations>,
}

impl ExperimentTables {
    /// Reads the experiment's tables of `text` (`source` names it in errors), the limits and
    /// validity of `[controllers]` checked for an input set of `inputs` inputs.
    ///
    /// # Errors
    /// [`HarnessError::Scenario`] naming the key.
    pub fn read(text: &str, source: &Path) -> Result<ExperimentTables> {
        robot_walker::scenario::read_tables(text, source, EXPERIMENT_KEYS).map_err(HarnessError::Scenario)
    }

    /// Checks `[controllers]` for an input set of `inputs` inputs.
    ///
    /// # Errors
    /// [`HarnessError::Scenario`] naming the field (`controllers.pds.schedule`, ...).
    pub fn check(&self, inputs: usize, source: &Path) -> Result<()> {
        check_controllers(&self.controllers, inputs, source)
    }
}

/// The fingerprint of a scenario text: FNV-1a of the text without its `[expect]` tables (and
/// the blank and comment lines right before them), so that expectations, which change no run,
/// do not orphan the runs made before they were written.
pub fn scenario_hash(text: &str) -> String {
    let is_header = |l: &str| l.trim_start().starts_with('[');
    let is_expect = |l: &str| {
        let name = l.trim().trim_start_matches('[').trim_end_matches(']').trim();
        name == "expect" || name.starts_with("expect.")
    };
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let mut keep = vec![true; lines.len()];
    let mut in_expect = false;
    for (i, l) in lines.iter().enumerate() {
        if is_header(l) {
            in_expect = is_expect(l);
            if in_expect {
                let mut j = i;
                while j > 0 && (lines[j - 1].trim().is_empty() || lines[j - 1].trim_start().starts_with('#'))
                {
                    j -= 1;
                    keep[j] = false;
                }
            }
        }
        if in_expect {
            keep[i] = false;
        }
    }
    let kept: String = lines.iter().zip(&keep).filter(|(_, k)| **k).map(|(l, _)| *l).collect();
    format!("{:016x}", crate::seeds::fnv1a64(kept.as_bytes()))
}

/// A loaded scenario file: the validated scenario, the experiment's tables and the text's
/// fingerprint.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    /// Where it came from.
    pub path: PathBuf,
    /// The validated scenario.
    pub scenario: robot_walker::Scenario,
    /// The experiment's tables, validated.
    pub tables: ExperimentTables,
    /// The text's fingerprint ([`scenario_hash`]: FNV-1a without the `[expect]` tables), hex.
    pub text_hash: String,
}

impl ScenarioFile {
    /// Reads and validates a scenario file.
    ///
    /// # Errors
    /// [`HarnessError::Io`] if unreadable; [`HarnessError::InvalidInput`] with `robot-walker`'s
    /// message (file, field, line/column), the `[controllers]` table included.
    pub fn load(path: &Path) -> Result<ScenarioFile> {
        let text = crate::limits::read_text(path, robot_walker::limits::MAX_FILE_BYTES)?;
        Self::from_text(&text, path)
    }

    /// [`load`](Self::load) of a text; `path` names it in errors.
    ///
    /// # Errors
    /// As [`load`](Self::load).
    pub fn from_text(text: &str, path: &Path) -> Result<ScenarioFile> {
        let tables = ExperimentTables::read(text, path)?;
        if tables.system != SystemName::Walker {
            return Err(HarnessError::input(
                path,
                format!("describes the {} system, not the walking robot", tables.system.name()),
            ));
        }
        let config = robot_walker::ScenarioConfig::from_toml_str_without(text, path, EXPERIMENT_KEYS)
            .map_err(HarnessError::Scenario)?;
        let scenario = config.validate().map_err(HarnessError::Scenario)?;
        tables.check(scenario.inputs().len(), path)?;
        Ok(ScenarioFile { path: path.to_path_buf(), scenario, tables, text_hash: scenario_hash(text) })
    }

    /// The file's controller settings (the paper's where the file has none).
    pub fn controllers(&self) -> &MethodSettings {
        &self.tables.controllers
    }
}

/// A loaded scenario file of the unicycle (`system = "unicycle"`).
#[derive(Debug, Clone)]
pub struct UnicycleFile {
    /// Where it came from.
    pub path: PathBuf,
    /// The validated scenario.
    pub scenario: crate::systems::unicycle::UnicycleScenario,
    /// The experiment's tables, validated.
    pub tables: ExperimentTables,
    /// The text's fingerprint ([`scenario_hash`]).
    pub text_hash: String,
}

impl UnicycleFile {
    /// Reads and validates a unicycle scenario text; `path` names it in errors.
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] / [`HarnessError::Scenario`] naming the file and the key.
    pub fn from_text(text: &str, path: &Path) -> Result<UnicycleFile> {
        use crate::system::Problem as _;
        let tables = ExperimentTables::read(text, path)?;
        if tables.system != SystemName::Unicycle {
            return Err(HarnessError::input(
                path,
                format!("describes the {} system, not the unicycle", tables.system.name()),
            ));
        }
        let scenario =
            crate::systems::unicycle::UnicycleScenario::from_toml_str(text, path, EXPERIMENT_KEYS)?;
        let system = crate::systems::unicycle::Unicycle::new(&scenario)?;
        tables.check(system.inputs().len(), path)?;
        Ok(UnicycleFile { path: path.to_path_buf(), scenario, tables, text_hash: scenario_hash(text) })
    }

    /// The map as plots and replays draw it.
    pub fn view(&self) -> crate::view::MapView {
        use crate::system::System as _;
        crate::systems::unicycle::Unicycle::new(&self.scenario)
            .ok()
            .and_then(|u| u.view())
            .unwrap_or_default()
    }
}

/// A loaded scenario file of Light Dark (`system = "light-dark"`).
#[derive(Debug, Clone)]
pub struct LightDarkFile {
    /// Where it came from.
    pub path: PathBuf,
    /// The validated scenario.
    pub scenario: crate::systems::light_dark::LightDarkScenario,
    /// The experiment's tables, validated.
    pub tables: ExperimentTables,
    /// The text's fingerprint ([`scenario_hash`]).
    pub text_hash: String,
}

impl LightDarkFile {
    /// Reads and validates a Light Dark scenario text; `path` names it in errors.
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] / [`HarnessError::Scenario`] naming the file and the key.
    pub fn from_text(text: &str, path: &Path) -> Result<LightDarkFile> {
        use crate::system::Problem as _;
        let tables = ExperimentTables::read(text, path)?;
        if tables.system != SystemName::LightDark {
            return Err(HarnessError::input(
                path,
                format!("describes the {} system, not Light Dark", tables.system.name()),
            ));
        }
        let scenario =
            crate::systems::light_dark::LightDarkScenario::from_toml_str(text, path, EXPERIMENT_KEYS)?;
        let system = crate::systems::light_dark::LightDark::new(&scenario)?;
        tables.check(system.inputs().len(), path)?;
        Ok(LightDarkFile { path: path.to_path_buf(), scenario, tables, text_hash: scenario_hash(text) })
    }
}

/// The limits and the validity of the `[controllers]` table of `file`, for an input set of
/// `inputs` inputs, as scenario errors naming the field (`controllers.pds.schedule`, ...).
fn check_controllers(settings: &MethodSettings, inputs: usize, file: &Path) -> Result<()> {
    let invalid = |field: String, problem: robot_walker::InvalidValue| {
        HarnessError::Scenario(robot_walker::Error::Invalid { file: file.to_path_buf(), field, problem })
    };
    crate::planners::check_limits(settings, inputs)
        .map_err(|(name, problem)| invalid(format!("controllers.{name}"), problem))?;
    settings.validate().map_err(|e| match e {
        nmpc_tree::Error::InvalidParameter { name, reason } => {
            invalid(format!("controllers.{name}"), robot_walker::InvalidValue::Setting { reason })
        }
        other => {
            invalid("controllers".into(), robot_walker::InvalidValue::Setting { reason: other.to_string() })
        }
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn scenario_with(controllers: &str) -> Result<ScenarioFile> {
        let text = format!(
            "name = \"x\"\nlandmarks_mm = [[0.0, 500.0]]\n[start]\nposition_mm = [0.0, 0.0]\n\
             [path]\npoints_mm = [[0.0, 0.0], [1000.0, 0.0]]\n{controllers}"
        );
        ScenarioFile::from_text(&text, Path::new("s.toml"))
    }

    #[test]
    fn the_controllers_table_reads_into_the_settings_with_defaults_kept() {
        let s = scenario_with("[controllers]\nnoise_components = 3\n[controllers.pds]\nschedule = [3, 1]\n")
            .unwrap();
        assert_eq!(s.controllers().noise_components, 3);
        assert_eq!(s.controllers().pds.schedule.counts(), &[3, 1]);
        assert_eq!(s.controllers().det.horizon, 8); // default kept
        let typo = scenario_with("[controllers.pds]\nschedul = [3, 1]\n").unwrap_err().to_string();
        assert!(typo.contains("controllers.pds.schedul"), "{typo}");
        let bad = scenario_with("[controllers.pds]\nschedule = [5, 8]\n").unwrap_err().to_string();
        assert!(bad.contains("controllers.pds.schedule"), "{bad}");
    }

    #[test]
    fn branching_is_off_by_default_and_validated_naming_its_key() {
        let s = scenario_with("").unwrap();
        assert_eq!((s.controllers().pds.branching, s.controllers().dm.branching), (None, None));
        let on = "[controllers.pds]\nbranching = { depths = 2, measurements = 3 }\n";
        let s = scenario_with(on).unwrap();
        let b = s.controllers().pds.branching.unwrap();
        assert_eq!((b.depths(), b.measurements()), (2, 3));
        assert_eq!(s.controllers().branching(Method::Pds), Some(b));
        assert_eq!(s.controllers().branching(Method::ConstantDm), None);
        let s = scenario_with("[controllers.dm]\nbranching = { depths = 1, measurements = 4 }\n").unwrap();
        assert_eq!(s.controllers().branching(Method::ConstantDm).map(|b| b.measurements()), Some(4));
        let refused = [
            // K = H: no input follows the last measurement.
            (
                "[controllers.pds]\nbranching = { depths = 7, measurements = 3 }\n",
                "controllers.pds.branching",
            ),
            (
                "[controllers.pds]\nbranching = { depths = 0, measurements = 3 }\n",
                "controllers.pds.branching",
            ),
            (
                "[controllers.pds]\nbranching = { depths = 1, measurements = 0 }\n",
                "controllers.pds.branching",
            ),
            ("[controllers.pds]\nbranching = { depth = 1, measurements = 3 }\n", "controllers.pds.branching"),
            ("[controllers.pds]\nbranching = 3\n", "controllers.pds.branching"),
            // Over the size limits: M, and (|U| M)^K |U|^(H - K) leaves.
            (
                "[controllers.pds]\nbranching = { depths = 1, measurements = 20000 }\n",
                "controllers.pds.branching",
            ),
            (
                "[controllers.pds]\nbranching = { depths = 6, measurements = 100 }\n",
                "controllers.pds.branching",
            ),
            ("[controllers.dm]\nbranching = { depths = 4, measurements = 3 }\n", "controllers.dm.branching"),
        ];
        for (text, key) in refused {
            let e = scenario_with(text).unwrap_err().to_string();
            assert!(e.contains(key), "{text}: {e}");
        }
    }

    #[test]
    fn branching_counts_in_its_methods_fingerprint_only_when_on() {
        let off = MethodSettings::default();
        let mut on = MethodSettings::default();
        on.pds.branching = Some(nmpc_tree::branching::MeasurementBranching::new(2, 3).unwrap());
        for m in Method::ALL.into_iter().chain(Method::POMCPOW) {
            assert_eq!(method_json(&on, m, 500) == method_json(&off, m, 500), m != Method::Pds, "{m:?}");
        }
        assert_eq!(
            method_json(&on, Method::Pds, 500)["branching"],
            serde_json::json!({ "depths": 2, "measurements": 3 })
        );
        assert!(method_json(&off, Method::Pds, 500).get("branching").is_none());
        // Written back only when on, so an open-loop settings table reads as it did.
        let text = toml::to_string(&off).unwrap();
        assert!(!text.contains("branching"), "{text}");
        let text = toml::to_string(&on).unwrap();
        assert_eq!(toml::from_str::<MethodSettings>(&text).unwrap(), on);
    }

    #[test]
    fn the_leaf_is_the_terminal_value_by_default_and_counts_only_when_set() {
        use nmpc_tree::Leaf;
        let s = scenario_with("").unwrap();
        for m in Method::ALL.into_iter().chain(Method::POMCPOW) {
            assert_eq!(s.controllers().leaf(m), Leaf::Terminal, "{m:?}");
        }
        let tables =
            [("pds", Method::Pds), ("det", Method::Det), ("ekf", Method::Ekf), ("dm", Method::ConstantDm)];
        for (table, method) in tables {
            let s = scenario_with(&format!("[controllers.{table}]\nleaf = \"estimate\"\n")).unwrap();
            for m in Method::ALL.into_iter().chain(Method::POMCPOW) {
                let expected = if m == method { Leaf::Estimate } else { Leaf::Terminal };
                assert_eq!(s.controllers().leaf(m), expected, "[controllers.{table}] {m:?}");
                let off = MethodSettings::default();
                assert_eq!(
                    method_json(s.controllers(), m, 500) == method_json(&off, m, 500),
                    m != method,
                    "{m:?}"
                );
            }
            assert_eq!(method_json(s.controllers(), method, 500)["leaf"], "estimate");
            let text = toml::to_string(s.controllers()).unwrap();
            assert_eq!(toml::from_str::<MethodSettings>(&text).unwrap(), *s.controllers());
            let e = scenario_with(&format!("[controllers.{table}]\nleaf = \"rollout\"\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("controllers.{table}.leaf")) && e.contains("estimate"), "{e}");
        }
        let text = toml::to_string(&MethodSettings::default()).unwrap();
        assert!(!text.contains("leaf"), "{text}");
    }

    #[test]
    fn the_gaussian_tail_is_off_by_default_and_counts_only_when_on() {
        let s = scenario_with("").unwrap();
        assert_eq!(s.controllers().pds.tail_points, 1);
        let on = scenario_with("[controllers.pds]\ntail_points = 7\n").unwrap();
        assert_eq!(on.controllers().pds.tail_points, 7);
        let off = MethodSettings::default();
        for m in Method::ALL.into_iter().chain(Method::POMCPOW) {
            assert_eq!(
                method_json(on.controllers(), m, 500) == method_json(&off, m, 500),
                m != Method::Pds,
                "{m:?}"
            );
        }
        assert_eq!(method_json(on.controllers(), Method::Pds, 500)["tail_points"], 7);
        assert!(!toml::to_string(&off).unwrap().contains("tail_points"));
        for bad in ["tail_points = 0", "tail_points = 1001", "tail_points = -1"] {
            let e = scenario_with(&format!("[controllers.pds]\n{bad}\n")).unwrap_err().to_string();
            assert!(e.contains("controllers.pds.tail_points"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_light_dark_file_is_read_as_light_dark() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/light-dark.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let f = LightDarkFile::from_text(&text, &path).unwrap();
        assert_eq!(f.scenario.name(), "light-dark");
        assert_eq!(f.tables.system, SystemName::LightDark);
        assert!(f.tables.controllers.pds.branching.is_some());
        assert!((f.tables.controllers.pomcpow.alpha_observation - 1.0 / 15.0).abs() < 1e-15);
        let e = ScenarioFile::from_text(&text, &path).unwrap_err().to_string();
        assert!(e.contains("light-dark system"), "{e}");
        let e =
            LightDarkFile::from_text("system = \"unicycle\"\n", Path::new("u.toml")).unwrap_err().to_string();
        assert!(e.contains("not Light Dark"), "{e}");
        let e = LightDarkFile::from_text(
            "system = \"light-dark\"\n[controllers.det]\nhorizon = 20\n",
            Path::new("l.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("controllers.det.horizon"), "{e}");
    }

    #[test]
    fn validation_names_the_field() {
        let p = Path::new("s.toml");
        let mut c = MethodSettings::default();
        validate_settings(&c, p).unwrap();
        c.pds.schedule = nmpc_tree::ComponentSchedule::new(vec![5, 8]).unwrap();
        assert!(validate_settings(&c, p).unwrap_err().to_string().contains("controllers.pds.schedule"));
        let mut c = MethodSettings::default();
        c.ekf.mc_samples = 0;
        assert!(validate_settings(&c, p).unwrap_err().to_string().contains("ekf.mc_samples"));
        let mut c = MethodSettings::default();
        c.dm.components = 0;
        assert!(validate_settings(&c, p).unwrap_err().to_string().contains("dm.components"));
        for bad in [0.0, -1.0, f64::NAN] {
            let mut c = MethodSettings::default();
            c.reducer.max_step = Some(bad);
            assert!(validate_settings(&c, p).unwrap_err().to_string().contains("reducer.max_step"));
        }
    }

    #[test]
    fn reducer_settings_parse_and_count_in_mixture_fingerprints_only() {
        let s = scenario_with("[controllers.reducer]\nthorough = true\nmax_step = 0.25\n").unwrap();
        let c = s.controllers().clone();
        let o = c.reducer.options().unwrap();
        assert_eq!(o.race_starts, dm_reduce::ReducerOptions::thorough().race_starts);
        assert!((o.max_step - 0.25).abs() < 1e-15);
        assert_eq!(
            MethodSettings::default().reducer.options().unwrap(),
            dm_reduce::ReducerOptions::planning()
        );
        let d = MethodSettings::default();
        let mut converged = MethodSettings::default();
        converged.reducer.iterations = 100;
        assert_eq!(converged.reducer.options().unwrap(), dm_reduce::ReducerOptions::default());
        for m in Method::ALL {
            let mixture = matches!(m, Method::Pds | Method::ConstantDm);
            let changed = method_json(&c, m, 500) != method_json(&d, m, 500);
            assert_eq!(changed, mixture, "{m:?}");
            // Converged reductions (the behaviour before the cap) keep the fingerprint as it
            // was; the capped default is a different fingerprint for the mixture methods.
            assert_eq!(method_json(&converged, m, 500), method_json_without_reducer(&d, m, 500));
            assert_eq!(method_json(&d, m, 500) != method_json(&converged, m, 500), mixture, "{m:?}");
        }
        assert!(scenario_with("[controllers.reducer]\nstarts = 3\n").is_err());
    }

    #[test]
    fn particle_filter_and_pomcpow_discount_settings_read_and_count_where_set() {
        let s = scenario_with(
            "[controllers.particle_filter]\nresampling = \"stratified\"\npolicy = { ess_below = 0.25 }\n\
             regularisation = { gaussian_kernel = { bandwidth_factor = 0.5 } }\n\
             [controllers.pomcpow]\ndiscount = 0.9\n",
        )
        .unwrap();
        let c = s.controllers().clone();
        let pf = estimators::ParticleFilterOptions {
            resampling: estimators::Resampling::Stratified,
            policy: estimators::ResamplePolicy::EssBelow(0.25),
            regularisation: estimators::Regularisation::GaussianKernel { bandwidth_factor: 0.5 },
        };
        assert_eq!(c.particle_filter, pf);
        assert!((c.pomcpow.options(10).unwrap().discount() - 0.9).abs() < 1e-15);
        let d = MethodSettings::default();
        for m in Method::ALL {
            let json = method_json(&c, m, 500);
            assert_eq!(json.get("particle_filter").is_some(), m != Method::Ekf, "{m:?}");
            assert_eq!(json.get("discount").is_some(), m.budget_multiple().is_some(), "{m:?}");
            // Unset, neither is in the fingerprint (earlier outputs keep theirs).
            let default = method_json(&d, m, 500);
            assert!(default.get("particle_filter").is_none() && default.get("discount").is_none());
        }
        let bad = scenario_with("[controllers.particle_filter]\npolicy = { ess_below = 2.0 }\n").unwrap_err();
        assert!(bad.to_string().contains("controllers.particle_filter"), "{bad}");
        let bad = scenario_with("[controllers.particle_filter]\npolicy = { sometimes = 1 }\n").unwrap_err();
        assert!(bad.to_string().contains("`every_step`, `ess_below` or `never`"), "{bad}");
        let bad = scenario_with("[controllers.pomcpow]\ndiscount = 0.0\n").unwrap_err();
        assert!(bad.to_string().contains("controllers.pomcpow.discount"), "{bad}");
    }

    #[test]
    fn fingerprint_json_keeps_its_shape() {
        // The exact text fingerprints hash: changing it would orphan every earlier output.
        let d = MethodSettings::default();
        assert_eq!(
            method_json(&d, Method::Pds, 500).to_string(),
            r#"{"noise_components":5,"particles":500,"reducer":{"iterations":6,"max_step":null,"thorough":false},"schedule":[25,20,14,8,1,1,1]}"#
        );
        assert_eq!(method_json(&d, Method::Ekf, 500).to_string(), r#"{"horizon":4,"mc_samples":100}"#);
        assert_eq!(
            method_json(&d, Method::ConstantDm, 500).to_string(),
            r#"{"components":20,"horizon":4,"noise_components":5,"particles":500,"reducer":{"iterations":6,"max_step":null,"thorough":false}}"#
        );
        // Outputs made before the iteration cap (converged reductions) keep their fingerprints.
        let mut converged = MethodSettings::default();
        converged.reducer.iterations = 100;
        assert_eq!(
            method_json(&converged, Method::Pds, 500).to_string(),
            r#"{"noise_components":5,"particles":500,"schedule":[25,20,14,8,1,1,1]}"#
        );
        assert_eq!(
            method_json(&converged, Method::ConstantDm, 500).to_string(),
            r#"{"components":20,"horizon":4,"noise_components":5,"particles":500}"#
        );
        assert_eq!(method_json(&d, Method::Det, 500).to_string(), r#"{"horizon":8,"particles":500}"#);
        assert_eq!(
            method_json(&d, Method::Pomcpow2x, 500).to_string(),
            r#"{"alpha_observation":0.5,"exploration":1.0,"horizon":7,"iterations":2000,"k_observation":10.0,"observation_choice":"uniform","particles":500,"rollout":"terminal"}"#
        );
    }

    #[test]
    fn library_settings_types_round_trip_through_toml() {
        #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
        struct All {
            reducer: dm_reduce::ReducerOptions,
            search: nmpc_tree::SearchOptions,
            settings: MethodSettings,
            value: robot_walker::value::ValueParams,
            methods: Vec<Method>,
        }
        let all = All {
            reducer: dm_reduce::ReducerOptions::thorough(),
            search: nmpc_tree::SearchOptions {
                warm_start: true,
                max_expansions: Some(120),
                deadline: Some(std::time::Duration::from_millis(250)),
                ..nmpc_tree::SearchOptions::new(5)
            },
            settings: MethodSettings::default(),
            value: robot_walker::value::ValueParams::default(),
            methods: Method::ALL.to_vec(),
        };
        let text = toml::to_string(&all).unwrap();
        assert!(text.contains("distance_scale_mm") && text.contains("\"pds\""), "{text}");
        assert_eq!(toml::from_str::<All>(&text).unwrap(), all);
        // A schedule that is no schedule is refused while reading, with the reason.
        let bad = text.replace("schedule = [25, 20, 14, 8, 1, 1, 1]", "schedule = [3, 1, 2]");
        let err = toml::from_str::<All>(&bad).unwrap_err().to_string();
        assert!(err.contains("after entry 1 reached 1"), "{err}");
        let unknown = toml::from_str::<nmpc_tree::SearchOptions>("horizon = 3\nwarmstart = true\n");
        assert!(unknown.is_err());
    }

    #[test]
    fn the_expect_tables_do_not_count_in_the_fingerprint() {
        let base = "name = \"x\"\n[value]\nbudget = -4.0\n";
        let with = format!(
            "{base}\n# what to expect\n[expect]\nmax_wall_seconds = 1.0\n[expect.pds]\nmax_failures = 2\n"
        );
        assert_eq!(scenario_hash(&with), scenario_hash(base));
        assert_eq!(scenario_hash(base), format!("{:016x}", crate::seeds::fnv1a64(base.as_bytes())));
        let between = "[expect]\nmax_wall_seconds = 1.0\n[value]\nbudget = -4.0\n";
        assert_eq!(scenario_hash(between), scenario_hash("[value]\nbudget = -4.0\n"));
        assert_ne!(scenario_hash("[value]\nbudget = -3.0\n"), scenario_hash("[value]\nbudget = -4.0\n"));
    }

    #[test]
    fn the_expect_table_reads_and_refuses_typos() {
        let s = scenario_with("[expect]\nmax_wall_seconds = 9.0\n[expect.pds]\nmax_failures = 2\nfewer_failures_than = [\"det\"]\n")
            .unwrap();
        let e = s.tables.expect.unwrap();
        assert_eq!(e.max_wall_seconds, Some(9.0));
        assert_eq!(e.planners["pds"].fewer_failures_than, ["det"]);
        let typo = scenario_with("[expect.pds]\nmax_failure = 2\n").unwrap_err().to_string();
        assert!(typo.contains("max_failure") && typo.contains("max_failures"), "{typo}");
    }

    #[test]
    fn a_unicycle_file_is_not_a_walker_scenario() {
        assert!(scenario_with("").is_ok());
        let text = "system = \"unicycle\"\nname = \"u\"\n";
        let err = ScenarioFile::from_text(text, Path::new("u.toml")).unwrap_err().to_string();
        assert!(err.contains("unicycle"), "{err}");
        let bad =
            ScenarioFile::from_text("system = \"boat\"\n", Path::new("b.toml")).unwrap_err().to_string();
        assert!(bad.contains("walker") && bad.contains("unicycle"), "{bad}");
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = MethodSettings::default();
        assert_eq!(c.horizon(Method::Pds), 7);
        assert_eq!(c.horizon(Method::Det), 8);
        assert_eq!(c.horizon(Method::Ekf), 4);
        assert_eq!(c.horizon(Method::ConstantDm), 4);
        assert_eq!(c.ekf.mc_samples, 100);
        assert_eq!(c.dm.components, 20);
    }
}

/// The unicycle's scenario file is read by the scenario-file layer, with robot-walker's reader
/// (structured errors for syntax, unknown keys and types); the system itself
/// ([`crate::systems::unicycle`]) only validates values.
impl crate::systems::unicycle::UnicycleScenario {
    /// Parses and validates TOML text; `source` names it in errors; the top-level keys
    /// `other_keys` belong to another reader of the same text and are left alone (`pds-bench`
    /// passes `["system", "controllers", "expect"]`).
    ///
    /// # Errors
    /// [`HarnessError::Scenario`] for TOML syntax, unknown keys (with the valid ones) and wrong
    /// types, with line and column; [`HarnessError::InvalidInput`] naming the key for invalid
    /// values ([`validate`](Self::validate)).
    ///
    /// ```
    /// use bench_harness::systems::unicycle::UnicycleScenario;
    /// use std::path::Path;
    /// let text = "system = \"unicycle\"\nname = \"mine\"\n[lane]\nradius_m = 3.0\n[run]\nparticles = 100\n";
    /// let s = UnicycleScenario::from_toml_str(text, Path::new("mine.toml"), &["system"])?;
    /// assert_eq!((s.name.as_str(), s.lane.radius_m, s.run.particles), ("mine", 3.0, 100));
    /// assert_eq!(s.run.max_steps, 56); // the shipped map's where absent
    ///
    /// let typo = text.replace("radius_m", "radius");
    /// let e = UnicycleScenario::from_toml_str(&typo, Path::new("mine.toml"), &["system"]).unwrap_err();
    /// assert_eq!(e.to_string(), "mine.toml:4:1: unknown key `lane.radius`; expected `radius_m`");
    /// let bad = text.replace("3.0", "-3.0");
    /// let e = UnicycleScenario::from_toml_str(&bad, Path::new("mine.toml"), &["system"]).unwrap_err();
    /// assert_eq!(e.to_string(), "mine.toml: field `lane.radius_m`: must be positive, got -3");
    /// # Ok::<(), bench_harness::HarnessError>(())
    /// ```
    pub fn from_toml_str(
        text: &str,
        source: &Path,
        other_keys: &[&str],
    ) -> Result<crate::systems::unicycle::UnicycleScenario> {
        let mut scenario: crate::systems::unicycle::UnicycleScenario =
            read_system_tables(text, source, other_keys)?;
        scenario.source = source.to_path_buf();
        scenario.validate()?;
        Ok(scenario)
    }
}

/// Light Dark's scenario reader lives here, next to the reader it shares with the other
/// systems' (so `systems::light_dark` does not import `config`, which dispatches to it).
impl crate::systems::light_dark::LightDarkScenario {
    /// Parses and validates TOML text; `source` names it in errors; the top-level keys
    /// `other_keys` belong to another reader of the same text and are left alone (`pds-bench`
    /// passes `["system", "controllers", "expect"]`).
    ///
    /// # Errors
    /// [`HarnessError::Scenario`] for TOML syntax, unknown keys (with the valid ones) and wrong
    /// types, with line and column; [`HarnessError::InvalidInput`] naming the key for invalid
    /// values ([`validate`](Self::validate)).
    ///
    /// ```
    /// use bench_harness::systems::light_dark::LightDarkScenario;
    /// use std::path::Path;
    /// let text = "system = \"light-dark\"\ninputs = [-5, 0, 5]\n[world]\nradius = 40\n";
    /// let s = LightDarkScenario::from_toml_str(text, Path::new("ld.toml"), &["system"])?;
    /// assert_eq!((s.inputs.len(), s.world.radius, s.start.low), (3, 40, -30));
    ///
    /// let e = LightDarkScenario::from_toml_str("[world]\nradius = 0\n", Path::new("ld.toml"), &[]).unwrap_err();
    /// assert_eq!(e.to_string(), "ld.toml: field `world.radius`: must be at least 1, got 0");
    /// let e = LightDarkScenario::from_toml_str("[light]\nfloor = 1.0\n", Path::new("ld.toml"), &[]).unwrap_err();
    /// assert!(e.to_string().starts_with("ld.toml:2:1: unknown key `light.floor`"), "{e}");
    /// # Ok::<(), bench_harness::HarnessError>(())
    /// ```
    pub fn from_toml_str(
        text: &str,
        source: &Path,
        other_keys: &[&str],
    ) -> Result<crate::systems::light_dark::LightDarkScenario> {
        let mut scenario: crate::systems::light_dark::LightDarkScenario =
            read_system_tables(text, source, other_keys)?;
        scenario.source = source.to_path_buf();
        scenario.validate()?;
        Ok(scenario)
    }
}

/// Reads the system's tables of a scenario text: every top-level key but `other_keys` (which
/// belong to another reader of the same text), into `T` (whose `deny_unknown_fields` refuses
/// the unknown ones).
///
/// # Errors
/// [`HarnessError::Scenario`] for TOML syntax, unknown keys (with the valid ones) and wrong
/// types, with line and column.
pub(crate) fn read_system_tables<T: serde::de::DeserializeOwned>(
    text: &str,
    source: &Path,
    other_keys: &[&str],
) -> Result<T> {
    // robot-walker's reader gives the structured errors (file, line and column, dotted key,
    // the keys expected). It reads only the top-level keys it is given, so it is given all
    // of the text's but the others' (an unknown one is then refused by
    // `deny_unknown_fields`). They come from the document tree alone, without converting
    // any value (that is the reader's job, and its error); a text whose tree does not parse
    // has a syntax error, which the reader reports.
    let keys: Option<Vec<String>> = toml::de::DeTable::parse(text).ok().map(|doc| {
        doc.get_ref()
            .keys()
            .map(|k| k.get_ref().to_string())
            .filter(|k| !other_keys.contains(&k.as_str()))
            .collect()
    });
    let names: Vec<&str> = keys.iter().flatten().map(String::as_str).collect();
    let tables: T =
        robot_walker::scenario::read_tables(text, source, &names).map_err(HarnessError::Scenario)?;
    if keys.is_none() {
        // Not reached: the reader parses the same tree first.
        return Err(HarnessError::input(source, "is not valid TOML"));
    }
    Ok(tables)
}

#[cfg(test)]
mod unicycle_limits {
    use crate::systems::unicycle::limits as unicycle;
    use robot_walker::limits as walker;

    /// The two built-in systems accept the same sizes: the unicycle's limits are the walker's,
    /// in metres.
    #[test]
    fn the_unicycles_limits_are_the_walkers_in_metres() {
        assert!((unicycle::MAX_COORDINATE_M * 1000.0 - walker::MAX_COORDINATE_MM).abs() < 1e-6);
        assert!((unicycle::MAX_LENGTH_M * 1000.0 - walker::MAX_LENGTH_MM).abs() < 1e-6);
        assert!((unicycle::MAX_ANGLE_DEG - walker::MAX_ANGLE_DEG).abs() < 1e-12);
        assert!((unicycle::MAX_VALUE_PARAMETER - walker::MAX_VALUE_PARAMETER).abs() < 1e-6);
        assert_eq!(
            [unicycle::MAX_OBSTACLES, unicycle::MAX_LANDMARKS, unicycle::MAX_INPUTS, unicycle::MAX_STEPS],
            [walker::MAX_OBSTACLES, walker::MAX_LANDMARKS, walker::MAX_INPUTS, walker::MAX_STEPS]
        );
        assert_eq!(unicycle::MAX_PARTICLES, walker::MAX_PARTICLES);
    }
}
