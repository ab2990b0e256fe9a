//! Fuzzes the simulation's inputs: arbitrary bytes split into a scenario (JSON) and
//! settings (JSON). Parsing and validation must give `Ok` or a clear `Err`, never panic;
//! whatever validates is run (cut to at most 20 frames and 3 characters, to keep the
//! fuzzer fast) on a small database baked once from the bundled synthetic walk, and
//! measured. The run must not panic; its summary must be writable as JSON.

#![no_main]

use std::sync::{Arc, OnceLock};

use footfall::db::Database;
use footfall::offline::bake::{BakeConfig, bake_to_bytes};
use footfall::runtime::locomotion::Settings;
use footfall::search::Budget;
use footfall::sim::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

/// The database, baked once (the same for every input: the inputs are the scenario and
/// the settings).
fn database() -> &'static Arc<Database> {
    static DB: OnceLock<Arc<Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let walk =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/synth/walk.bvh");
        let bytes = bake_to_bytes(&[walk], &BakeConfig::default(), &|| {})
            .unwrap()
            .0;
        Arc::new(Database::from_bytes(&bytes).unwrap())
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&split, rest)) = data.split_first() else {
        return;
    };
    let at = (split as usize * rest.len()) / 255;
    let (scenario, settings) = rest.split_at(at.min(rest.len()));
    let Ok(mut scenario) = serde_json::from_slice::<Scenario>(scenario) else {
        return;
    };
    if scenario.validate().is_err() || scenario.goals().is_err() {
        return;
    }
    let settings: Settings = if settings.is_empty() {
        Settings::default()
    } else {
        match serde_json::from_slice(settings) {
            Ok(s) => s,
            Err(_) => return,
        }
    };
    if settings.validate().is_err() {
        return;
    }
    scenario.duration = scenario.duration.min(20.0 * scenario.dt);
    scenario.characters.truncate(3);
    let db = database();
    let Ok((rec, _ground)) = footfall::sim::run(
        db,
        &scenario,
        &settings,
        1,
        &footfall::sim::Output::default(),
        Budget::Unlimited,
    ) else {
        return;
    };
    if let Ok(summary) = footfall::sim::measure(&rec, &scenario, &settings) {
        let _ = footfall::error::to_json_pretty(&summary);
    }
});
