//! The temperature and sparsity schedules (docs/method.md, "Schedules"; Algorithm 1, lines 3 and 18).

/// The schedules' values at one iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// Temperature tau of the binary-concrete masks.
    pub temperature: f64,
    /// Target L0 norm l_target, as a ratio of all weights.
    pub l0_target: f64,
}

/// `tau = (1 - tau_t)(1 - min(t, t_e)/t_e) + tau_t` and
/// `l_target = l_e + (1 - l_e)(1 - min(t, t_e)/t_e)^2`.
pub fn at(iteration: usize, t_e: usize, tau_t: f64, l_e: f64) -> Schedule {
    let progress = 1.0 - iteration.min(t_e) as f64 / t_e.max(1) as f64;
    Schedule {
        temperature: (1.0 - tau_t) * progress + tau_t,
        l0_target: l_e + (1.0 - l_e) * progress * progress,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_start_at_one_and_end_at_their_targets() {
        let s0 = at(0, 25, 0.2, 0.002);
        assert_eq!((s0.temperature, s0.l0_target), (1.0, 1.0));
        let mid = at(5, 10, 0.2, 0.01);
        assert!((mid.temperature - 0.6).abs() < 1e-12);
        assert!((mid.l0_target - (0.01 + 0.99 * 0.25)).abs() < 1e-12);
        let end = at(40, 25, 0.2, 0.002);
        assert_eq!((end.temperature, end.l0_target), (0.2, 0.002));
    }
}
