//! The twin's side of the frame pipeline: the engine set up once, the sinks' set-up at the
//! first frame, and the deviations diagnosed in front of the sinks.

use nalgebra::Vector2;
use quadtwin_ingest::Nanos;

use crate::check::formation_report;
use crate::diagnosis::sink::{Diagnoser, DiagnosisState};
use crate::engine::{Engine, MeasuredPose, TwinSink};
use crate::twin_config::TwinConfig;

/// The lockstep twin of a config, fed frame by frame; see the [module docs](self).
pub struct FramePipeline {
    engine: Engine,
    /// The frames kept for diagnosing deviations as they end (`None`: not diagnosed).
    diagnosis: Option<DiagnosisState>,
    config_toml: String,
    /// Made at construction (an eigen-decomposition of G: milliseconds for 100 drones, which
    /// a live first frame would otherwise wait for); handed to the sinks at the first frame.
    formation_report: String,
    /// Flight time 0 on the frames' clock, when not the first frame's time.
    time_origin: Option<Nanos>,
    set_up: bool,
    frames: u64,
}

impl FramePipeline {
    /// The twin of `config`; `recorded_reference_window_s`: r(t) comes from samples
    /// ([`Self::push_reference`]) fitted over this window; `diagnose`: deviations are
    /// diagnosed as they end ([`crate::diagnosis`]).
    pub fn new(
        config: &TwinConfig,
        recorded_reference_window_s: Option<f64>,
        diagnose: bool,
    ) -> crate::error::Result<Self> {
        let mut engine = Engine::new(config.scenario.clone(), config.params.clone())?;
        if let Some(window_s) = recorded_reference_window_s {
            engine.use_recorded_reference(window_s);
        }
        if config.auto_start {
            // Frames are held until the leader has moved; then the twin re-initializes.
            engine.align_start_automatically();
        }
        Ok(Self {
            engine,
            diagnosis: diagnose.then(|| DiagnosisState::new(&config.scenario, &config.params)),
            config_toml: config.toml.clone(),
            formation_report: formation_report(&config.scenario),
            time_origin: None,
            set_up: false,
            frames: 0,
        })
    }

    /// The engine (its alerts, last frame time, alignment).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Puts flight time 0 at `origin` on the frames' clock instead of at the first frame; to
    /// be called before the first frame.
    pub fn set_time_origin(&mut self, origin: Nanos) {
        if !self.set_up {
            self.time_origin = Some(origin);
        }
    }

    /// One sample of the recorded reference ([`Engine::push_reference`]).
    pub fn push_reference(&mut self, time: Nanos, position_m: Vector2<f64>) {
        self.engine.push_reference(time, position_m);
    }

    /// Whether the sinks have been set up (a frame has come).
    pub fn is_set_up(&self) -> bool {
        self.set_up
    }

    /// Whether frames are held for `reference.start = "auto"`.
    pub fn is_aligning(&self) -> bool {
        self.engine.is_aligning()
    }

    /// Frames the twin processed.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Runs the frame at `time` with `poses` (per drone, config order) into `sink`, setting
    /// the sinks up first at the first frame. `Ok(false)`: the frame did not advance time and
    /// was ignored.
    pub fn process(
        &mut self,
        time: Nanos,
        poses: &[Option<MeasuredPose>],
        sink: &mut dyn TwinSink,
    ) -> crate::error::Result<bool> {
        if !self.set_up {
            let epoch = self.time_origin.unwrap_or(time);
            self.engine.set_time_origin(epoch);
            let report = std::mem::take(&mut self.formation_report);
            let config_toml = std::mem::take(&mut self.config_toml);
            sink.setup(&self.engine.setup(config_toml, report, epoch.0))?;
            self.set_up = true;
        }
        let processed = match self.diagnosis.as_mut() {
            Some(state) => {
                let mut diagnoser = Diagnoser { inner: sink, state };
                self.engine.process_frame(time, poses, &mut diagnoser)?
            }
            None => self.engine.process_frame(time, poses, sink)?,
        };
        if processed {
            self.frames += 1;
        }
        Ok(processed)
    }

    /// Ends the flight: the engine's open events, then the sinks' `finish` (only that when no
    /// frame came).
    pub fn finish(&mut self, sink: &mut dyn TwinSink) -> crate::error::Result<()> {
        if !self.set_up {
            return sink.finish();
        }
        match self.diagnosis.as_mut() {
            Some(state) => self.engine.finish(&mut Diagnoser { inner: sink, state }),
            None => self.engine.finish(sink),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use nalgebra::UnitQuaternion;

    use super::*;
    use crate::engine::{TwinEvent, TwinFrame, TwinSetup};

    /// Counts what reaches it.
    #[derive(Default)]
    struct Count {
        epochs_ns: Vec<u64>,
        frames: Vec<f64>,
        finished: u32,
    }

    impl TwinSink for Count {
        fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
            self.epochs_ns.push(setup.epoch_ns);
            Ok(())
        }
        fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
            self.frames.push(frame.time_s);
            Ok(())
        }
        fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
            Ok(())
        }
        fn finish(&mut self) -> crate::error::Result<()> {
            self.finished += 1;
            Ok(())
        }
    }

    /// Every drone of `config` hovering at its start.
    fn hover(config: &TwinConfig) -> Vec<Option<MeasuredPose>> {
        config
            .scenario
            .drones
            .iter()
            .map(|d| {
                Some(MeasuredPose::new(
                    d.initial_position_m.into(),
                    UnitQuaternion::identity(),
                ))
            })
            .collect()
    }

    #[test]
    fn the_sinks_are_set_up_once_at_the_first_frame_on_the_time_origin() {
        let config = crate::twin_config::load(None).unwrap();
        let poses = hover(&config);
        let mut pipeline = FramePipeline::new(&config, None, true).unwrap();
        let mut sink = Count::default();
        pipeline.set_time_origin(Nanos(1_000_000_000));
        assert!(!pipeline.is_set_up());
        let mut process = |ns| pipeline.process(Nanos(ns), &poses, &mut sink).unwrap();
        assert!(process(1_500_000_000));
        assert!(process(1_504_166_667));
        // A frame that does not advance time is ignored, and not counted.
        assert!(!process(1_504_166_667));
        pipeline.set_time_origin(Nanos(0)); // too late: ignored
        pipeline.finish(&mut sink).unwrap();
        assert_eq!(sink.epochs_ns, [1_000_000_000]);
        assert_eq!(pipeline.frames(), 2);
        assert_eq!(sink.frames.len(), 2);
        assert!((sink.frames[0] - 0.5).abs() < 1e-9, "{:?}", sink.frames);
        assert_eq!(sink.finished, 1);
    }

    #[test]
    fn without_a_frame_the_sinks_are_only_finished() {
        let config = crate::twin_config::load(None).unwrap();
        let mut pipeline = FramePipeline::new(&config, None, false).unwrap();
        let mut sink = Count::default();
        pipeline.finish(&mut sink).unwrap();
        assert!(sink.epochs_ns.is_empty());
        assert_eq!(sink.finished, 1);
    }
}
