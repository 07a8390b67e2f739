//! Rerun viewer layouts for quadtwin (3D view, per-drone pitch/roll, residuals, events,
//! formation metrics), built in code and exportable as `.rbl` files.
//!
//! The crate is part of the workspace layout from the start so that the dependency direction
//! (model ← ingest ← twin, blueprints used by twin) is fixed; the layouts arrive with the
//! Rerun output of the replay command, which is what they lay out.
