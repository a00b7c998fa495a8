//! The simulated plant: the continuous cart-pole of csp-envs (`csp-envs/src/cartpole.rs`), in
//! `f32` with `libm`, the same equations and constants (gravity 9.8, cart 1.0 kg, pole 0.1 kg,
//! time step 0.02 s, explicit Euler; done when `|x| > 2.4` or `|theta| > 12 degrees`).
//!
//! It stands for the physical system; on a board, [`CartPole::observe`] is the sensor read and
//! [`CartPole::step`] the motor command plus one control period.

const GRAVITY: f32 = 9.8;
const MASS_CART: f32 = 1.0;
const MASS_POLE: f32 = 0.1;
const TOTAL_MASS: f32 = MASS_CART + MASS_POLE;
const TAU: f32 = 0.02;
const X_THRESHOLD: f32 = 2.4;
const THETA_THRESHOLD: f32 = 12.0 * 2.0 * core::f32::consts::PI / 360.0;

/// Cart position and velocity, pole angle and angular velocity, and the task's parameters.
#[derive(Clone, Debug)]
pub struct CartPole {
    state: [f32; 4],
    force_mag: f32,
    length: f32,
}

impl CartPole {
    /// A cart-pole with force magnitude `force_mag` (N per unit command), pole half-length
    /// `length` (m), starting at `state = [x, x_dot, theta, theta_dot]`.
    pub fn new(force_mag: f32, length: f32, state: [f32; 4]) -> Self {
        Self {
            state,
            force_mag,
            length,
        }
    }

    /// The observation `[x, x_dot, theta, theta_dot]`.
    pub fn observe(&self) -> [f32; 4] {
        self.state
    }

    /// Applies `command` (clipped to `[-1, 1]`) for one time step; false once the pole has
    /// fallen or the cart has left the track.
    pub fn step(&mut self, command: f32) -> bool {
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = self.force_mag * command.clamp(-1.0, 1.0);
        let (sin, cos) = (libm::sinf(theta), libm::cosf(theta));
        let pole_mass_length = MASS_POLE * self.length;
        let temp = (force + pole_mass_length * theta_dot * theta_dot * sin) / TOTAL_MASS;
        let theta_acc = (GRAVITY * sin - cos * temp)
            / (self.length * (4.0 / 3.0 - MASS_POLE * cos * cos / TOTAL_MASS));
        let x_acc = temp - pole_mass_length * theta_acc * cos / TOTAL_MASS;
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        self.state[0].abs() <= X_THRESHOLD && self.state[2].abs() <= THETA_THRESHOLD
    }
}
