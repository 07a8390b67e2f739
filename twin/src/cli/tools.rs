//! The small commands: `check`, `paper` and `blueprint`.

use std::path::PathBuf;

use anyhow::Context as _;
use quadtwin_twin::{TwinError, check, scenario_file};

use super::{Failure, create_parent, runtime};

/// The arguments of `quadtwin blueprint`.
#[derive(clap::Args)]
pub(crate) struct BlueprintArgs {
    /// Output .rbl file.
    #[arg(long)]
    out: PathBuf,
    /// Drone names, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "uav1,uav2,uav3,uav4")]
    drones: Vec<String>,
}

/// `quadtwin check`: validates a scenario and prints its formation analysis.
pub(crate) fn check(scenario: &std::path::Path) -> Result<(), Failure> {
    let loaded = scenario_file::load(scenario).map_err(TwinError::from)?;
    say!("{}", check::formation_report(&loaded.scenario));
    Ok(())
}

/// `quadtwin paper`: the paper's Section IV-A comparison.
pub(crate) fn paper() -> Result<(), Failure> {
    let rows = quadtwin_model::paper::reproduce_table_i().map_err(runtime)?;
    say!("{}", quadtwin_model::paper::format_table(&rows));
    Ok(())
}

/// `quadtwin blueprint`: the viewer layout as a `.rbl` file.
pub(crate) fn blueprint(args: &BlueprintArgs) -> Result<(), Failure> {
    let BlueprintArgs { out, drones } = args;
    create_parent(out).map_err(runtime)?;
    quadtwin_blueprints::write_rbl(out, drones)
        .with_context(|| format!("writing {}", out.display()))
        .map_err(runtime)?;
    sayln!(
        "wrote {} (open it in the viewer next to a quadtwin .rrd)",
        out.display()
    );
    Ok(())
}
