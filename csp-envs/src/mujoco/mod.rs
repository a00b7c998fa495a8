//! The four MuJoCo families: Hopper-params, Walker2d-params, InvDoublePend-params and
//! Cheetah-vel-ood, on the real MuJoCo
//! 3.17 C library through `mujoco-rs`.
//!
//! Layout:
//! - [`sim`]: the safe layer over `mujoco-rs` (load, set dynamics, reset to a state, step), each
//!   operation in the order Gymnasium's `MujocoEnv` performs it.
//! - [`randomize`]: the per-element dynamics multipliers of the "params" families.
//! - [`env`](mod@env): one generic environment [`MujocoEnv`] and family [`MujocoFamily`] over a
//!   [`Robot`], the per-robot facts (model file, frame skip, observation, reward, termination,
//!   reset noise, task kind).
//! - [`hopper`], [`walker2d`], [`inverted_double_pendulum`], [`half_cheetah`]: the robots.
//! - [`draw`]: a state as 2-D shapes (geoms projected on the x-z plane).
//!
//! The model files (`csp-envs/models/*.xml`) are compiled into the crate with `include_str!`,
//! so a binary needs the MuJoCo library but no data files. They carry Gymnasium's numbers;
//! `tools/gym_reference_mujoco.py` checks them against Gymnasium's own assets and records the
//! trajectories that `tests/mujoco_parity.rs` replays bit for bit.
//!
//! Bit-for-bit parity also needs the arithmetic *around* MuJoCo done in Gymnasium's order: see
//! [`sum_of_squares`] and [`pow2`].

pub mod draw;
pub mod env;
pub mod half_cheetah;
pub mod hopper;
pub mod inverted_double_pendulum;
pub mod randomize;
pub mod sim;
pub mod walker2d;

pub use env::{MujocoEnv, MujocoFamily, Robot, TaskKind};
pub use randomize::{Dynamics, DynamicsShape, DynamicsTask};
pub use sim::Sim;

/// `sum(a_i^2)` as Gymnasium's `np.sum(np.square(action))` computes it for a short float64
/// array: squares, then a left-to-right sum.
pub fn sum_of_squares(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |s, x| s + x * x)
}

/// `x ** 2` as numpy computes it for a float64 scalar (Gymnasium's InvertedDoublePendulum
/// reward): the C library's `pow(x, 2.0)`, which glibc does not always round like `x * x`
/// (for some arguments the two differ in the last bit; a unit test below pins one). The
/// exponent goes through `black_box` so the compiler cannot turn the call into a
/// multiplication.
pub fn pow2(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// Stops MuJoCo's default log handler from appending to `MUJOCO_LOG.TXT` in the working
/// directory (it would litter every directory a test or a training run starts in); its
/// warnings, such as an unstable simulation, still go to the console. Runs once, before the
/// first model is compiled.
fn no_mujoco_log_file() {
    use mujoco_rs::prelude::{log_config, set_log_config};
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let config = log_config().with_logto_file(false);
        // SAFETY: every use of MuJoCo in this crate starts with `Sim::from_xml`, which calls
        // this first; `Once` makes concurrent callers wait until the configuration is set, so
        // no MuJoCo call of ours runs meanwhile. (A program that drives MuJoCo on other
        // threads by itself before building a csp-envs environment is outside this promise.)
        unsafe { set_log_config(config) };
    });
}

/// Builds one observation/LaTeX name list from `(name, latex)` pairs.
fn names(pairs: &[(&str, &str)]) -> (Vec<String>, Vec<String>) {
    pairs
        .iter()
        .map(|(n, l)| (n.to_string(), l.to_string()))
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pow2_is_c_pow_not_a_multiplication() {
        // numpy: np.float64(-1.3275170599102342) ** 2 == 1.7623015443527124, while
        // x * x == 1.7623015443527121 (glibc's pow is not correctly rounded here).
        let x = -1.3275170599102342_f64;
        assert_eq!(pow2(x), 1.7623015443527124);
        assert_eq!(x * x, 1.7623015443527121);
    }

    #[test]
    fn sum_of_squares_adds_left_to_right() {
        let a = [0.1, 0.7, -0.3];
        assert_eq!(sum_of_squares(&a), ((0.1 * 0.1) + 0.7 * 0.7) + 0.3 * 0.3);
    }
}
