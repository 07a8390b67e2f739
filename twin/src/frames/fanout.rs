//! Several sinks as one.

use crate::align::AlignmentReport;
use crate::diagnosis::Diagnosis;
use crate::engine::{OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};

/// Forwards everything to several sinks, in order: over a `Vec` of sinks or an array (which
/// allocates nothing, for a fan-out made per frame).
pub struct Fanout<S>(pub S);

impl<'a, S> TwinSink for Fanout<S>
where
    S: AsMut<[&'a mut dyn TwinSink]>,
{
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        self.0.as_mut().iter_mut().try_for_each(|s| s.setup(setup))
    }
    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        self.0.as_mut().iter_mut().try_for_each(|s| s.frame(frame))
    }
    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        self.0.as_mut().iter_mut().try_for_each(|s| s.event(event))
    }
    fn finish(&mut self) -> crate::error::Result<()> {
        self.0.as_mut().iter_mut().try_for_each(|s| s.finish())
    }
    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
        self.0
            .as_mut()
            .iter_mut()
            .try_for_each(|s| s.onboard(sample))
    }
    fn aligned(&mut self, alignment: &AlignmentReport) -> crate::error::Result<()> {
        self.0
            .as_mut()
            .iter_mut()
            .try_for_each(|s| s.aligned(alignment))
    }
    fn diagnosis(&mut self, event: &TwinEvent, diagnosis: &Diagnosis) -> crate::error::Result<()> {
        self.0
            .as_mut()
            .iter_mut()
            .try_for_each(|s| s.diagnosis(event, diagnosis))
    }
    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> crate::error::Result<()> {
        self.0
            .as_mut()
            .iter_mut()
            .try_for_each(|s| s.monitor_note(time_s, text, warning))
    }
}
