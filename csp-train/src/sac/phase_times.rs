//! Wall-clock time per phase of a gradient step: the learner carries an optional timer
//! ([`crate::sac::learner::Learner`]'s `timer`), [`crate::sac::step`]'s step records its phases into it, and the
//! step bench reads them.

use std::time::Instant;

/// Wall-clock seconds per phase of the step, accumulated over steps (the bench's profile).
#[derive(Clone, Debug, Default)]
pub struct PhaseTimes {
    pub phases: Vec<(&'static str, f64)>,
    last: Option<Instant>,
}

impl PhaseTimes {
    pub(crate) fn start(&mut self) {
        self.last = Some(Instant::now());
    }

    pub(crate) fn lap(&mut self, name: &'static str) {
        let now = Instant::now();
        let dt = self.last.map_or(0.0, |t| (now - t).as_secs_f64());
        self.last = Some(now);
        match self.phases.iter_mut().find(|(n, _)| *n == name) {
            Some((_, s)) => *s += dt,
            None => self.phases.push((name, dt)),
        }
    }
}
