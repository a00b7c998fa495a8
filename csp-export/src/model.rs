//! What export needs from a trained model, as a trait.
//!
//! [`SymbolicModel`] is the slice of `csp_train::CspModel`'s API the pipeline uses once z is
//! known: the architecture, the generated parameters for z, and the network's own forward pass
//! (candle) to verify against. `CspModel` implements it by delegation; [`FixedNetwork`]
//! implements it from given parameters with `SymbolicArch::forward` as the reference, so the
//! pipeline is testable on hand-made sparse networks without training anything.

use csp_runtime::SymbolicArch;
use csp_runtime::arch::is_selected;
pub use csp_train::ActionParams;
use csp_train::CspModel;

/// A trained symbolic policy network, as export sees it.
pub trait SymbolicModel {
    /// Registry name of the task family.
    fn family(&self) -> &str;
    /// The architecture of every action dimension's network.
    fn arch(&self) -> &SymbolicArch;
    fn obs_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    /// Size of z (0 in single-task mode, where z is ignored).
    fn latent_dim(&self) -> usize;
    /// Phi(z), Psi(z): the parameters of each action dimension's network for z.
    fn symbolic_params(&self, z: &[f32]) -> anyhow::Result<Vec<ActionParams>>;
    /// The network's deterministic pre-tanh outputs (mask p > 0.5) for `n_states` states
    /// (row-major `obs`), row-major `[state][action]`, computed in f64.
    fn deterministic_forward_f64(
        &self,
        z: &[f32],
        obs: &[f64],
        n_states: usize,
    ) -> anyhow::Result<Vec<f64>>;
}

/// A network with fixed parameters (z is ignored), evaluated by `SymbolicArch::forward`.
#[derive(Clone, Debug)]
pub struct FixedNetwork {
    pub family: String,
    pub arch: SymbolicArch,
    pub action_dim: usize,
    pub latent_dim: usize,
    pub params: Vec<ActionParams>,
}

impl SymbolicModel for FixedNetwork {
    fn family(&self) -> &str {
        &self.family
    }
    fn arch(&self) -> &SymbolicArch {
        &self.arch
    }
    fn obs_dim(&self) -> usize {
        self.arch.n_inputs()
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn latent_dim(&self) -> usize {
        self.latent_dim
    }
    fn symbolic_params(&self, _z: &[f32]) -> anyhow::Result<Vec<ActionParams>> {
        Ok(self.params.clone())
    }
    fn deterministic_forward_f64(
        &self,
        _z: &[f32],
        obs: &[f64],
        n_states: usize,
    ) -> anyhow::Result<Vec<f64>> {
        let n = self.arch.n_inputs();
        anyhow::ensure!(
            obs.len() == n * n_states,
            "expected {} values",
            n * n_states
        );
        let mut out = Vec::with_capacity(n_states * self.params.len());
        let prepared: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = self
            .params
            .iter()
            .map(|p| {
                let w = p.weights.iter().map(|&v| f64::from(v)).collect();
                let m = p
                    .probs
                    .iter()
                    .map(|&q| f64::from(u8::from(is_selected(q))))
                    .collect();
                let b = p.biases.iter().map(|&v| f64::from(v)).collect();
                (w, m, b)
            })
            .collect();
        for s in obs.chunks_exact(n.max(1)).take(n_states) {
            for (w, m, b) in &prepared {
                out.push(self.arch.forward(w, m, b, s));
            }
        }
        Ok(out)
    }
}

impl SymbolicModel for CspModel {
    fn family(&self) -> &str {
        CspModel::family(self)
    }
    fn arch(&self) -> &SymbolicArch {
        CspModel::arch(self)
    }
    fn obs_dim(&self) -> usize {
        CspModel::obs_dim(self)
    }
    fn action_dim(&self) -> usize {
        CspModel::action_dim(self)
    }
    fn latent_dim(&self) -> usize {
        if self.is_single_task() {
            0
        } else {
            CspModel::latent_dim(self)
        }
    }
    fn symbolic_params(&self, z: &[f32]) -> anyhow::Result<Vec<ActionParams>> {
        CspModel::symbolic_params(self, z)
    }
    fn deterministic_forward_f64(
        &self,
        z: &[f32],
        obs: &[f64],
        n_states: usize,
    ) -> anyhow::Result<Vec<f64>> {
        CspModel::deterministic_forward_f64(self, z, obs, n_states)
    }
}
