//! The controller: sensor checks, the generated policy, command checks.
//!
//! This is what would run on a board every control period: it never panics and never passes a
//! non-finite value on. A NaN or infinite observation (a broken sensor) gives zero force and
//! counts a fault; so would a non-finite command (impossible for a `tanh` output of finite
//! inputs, checked anyway, since the motor must never see one).

use crate::policy;

/// The stateless policy plus a fault counter.
#[derive(Debug, Default)]
pub struct Controller {
    faults: u32,
}

impl Controller {
    pub fn new() -> Self {
        Self::default()
    }

    /// The command in `[-1, 1]` (the plant scales it by its force magnitude) for observation
    /// `[x, x_dot, theta, theta_dot]`.
    pub fn action(&mut self, obs: &[f32; policy::OBS_DIM]) -> f32 {
        if obs.iter().any(|v| !v.is_finite()) {
            self.faults += 1;
            return 0.0;
        }
        let [a] = policy::policy_f32(obs);
        if !a.is_finite() {
            self.faults += 1;
            return 0.0;
        }
        a.clamp(-1.0, 1.0)
    }

    /// Refused sensor values or commands so far.
    pub fn faults(&self) -> u32 {
        self.faults
    }
}
