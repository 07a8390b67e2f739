//! The entity paths the layout shows and the Rerun sink (`quadtwin_twin::rerun_sink`) writes,
//! spelled once here. Paths are relative (no leading `/`), as the SDK logs them; the layout's
//! query expressions add the `/`.

/// The text log of deviations and external forces (WARN).
pub const EVENTS_ALERTS: &str = "events/alerts";
/// The text log of mocap events, short dropouts aggregated per burst (INFO).
pub const EVENTS_MOCAP: &str = "events/mocap";
/// The text log of when each drone starts or stops being judged (INFO).
pub const EVENTS_JUDGING: &str = "events/judging";
/// The config TOML and the formation report (markdown).
pub const CONFIG: &str = "config";
/// The 3D scene root.
pub const WORLD: &str = "world";
/// One short status line per drone (markdown, static, re-logged when an event ends).
pub const OVERVIEW_STATUS: &str = "overview/status";
/// Parent of the per-drone deviation states ([`deviation_state`]).
pub const OVERVIEW_DEVIATION: &str = "overview/deviation";
/// The spans in which a drone was not judged, as bars on its deviation lane (one grey series).
pub const OVERVIEW_NOT_JUDGED: &str = "overview/deviation/not_judged";
/// Parent of the per-drone residual magnitudes ([`residual_max_abs`]) and the threshold.
pub const OVERVIEW_RESIDUAL: &str = "overview/residual";
/// The deviation threshold on the Overview's residual plot, °.
pub const OVERVIEW_THRESHOLD: &str = "overview/residual/threshold";
/// Parent of the per-drone formation error magnitudes ([`formation_error_norm`]).
pub const OVERVIEW_FORMATION_ERROR: &str = "overview/formation_error";

/// A drone's deviation bars: points at its lane height while it deviates (`Scalars`).
pub fn deviation_state(drone: &str) -> String {
    format!("{OVERVIEW_DEVIATION}/{drone}")
}

/// A drone's max(|pitch residual|, |roll residual|), ° (the threshold applies to each axis).
pub fn residual_max_abs(drone: &str) -> String {
    format!("{OVERVIEW_RESIDUAL}/{drone}")
}

/// A drone's formation error magnitude |e_i| (eq. 5), m.
pub fn formation_error_norm(drone: &str) -> String {
    format!("{OVERVIEW_FORMATION_ERROR}/{drone}")
}

/// A drone's trail in the 3D view (measured positions).
pub fn trail(drone: &str) -> String {
    format!("{WORLD}/trails/{drone}")
}

/// The residual a deviation's diagnosis explains (its best hypothesis), on the drone's
/// residual plot beside the measured residual.
pub fn diagnosis_explained(drone: &str) -> String {
    format!("{}/diagnosis", plot(drone, "residual"))
}

/// A drone's plots: `plots/<drone>/<leaf>` (`pitch`, `roll`, `residual`, `formation_error`, `u`,
/// `disturbance_n`).
pub fn plot(drone: &str, leaf: &str) -> String {
    format!("plots/{drone}/{leaf}")
}

/// The edge distances of the formation.
pub const FORMATION_DISTANCE: &str = "plots/formation/distance";
