//! The safe layer around `mujoco-rs`: one compiled model, its data, and the few operations the
//! families need, each in the order Gymnasium's `MujocoEnv` performs it.
//!
//! - [`Sim::reset_to`] is Gymnasium's `reset` + `set_state`: `mj_resetData`, write qpos and
//!   qvel, `mj_forward`.
//! - [`Sim::step`] is Gymnasium's `do_simulation`: write `ctrl`, then `mj_step` `frame_skip`
//!   times. (Gymnasium also calls `mj_rnePostConstraint` afterwards; it only fills `cacc`,
//!   `cfrc_int` and `cfrc_ext`, which neither the next step nor any observation here reads, so it
//!   is left out.) As in Gymnasium, body and site positions read after a step are those MuJoCo
//!   computed at the start of the last substep.
//! - [`Sim::set_dynamics`] writes `nominal * multiplier` into `body_mass`, `body_inertia`,
//!   `dof_damping` and `geom_friction`, then `mj_setConst`. It always starts from the nominal
//!   values kept at load time, so tasks never compound, and a reset (which only touches
//!   `mjData`) never undoes them.
//!
//! The model is owned by its `MjData` (`MjData<Box<MjModel>>`), so an environment is one
//! `Send` value with no self-reference; nothing is copied per step.

use super::randomize::Dynamics;
use crate::EnvError;
use mujoco_rs::prelude::{MjData, MjModel};

/// A compiled MuJoCo model with its simulation state.
#[derive(Debug)]
pub struct Sim {
    data: MjData<Box<MjModel>>,
    frame_skip: usize,
    /// The model's `qpos0`/initial `qvel` (Gymnasium's `init_qpos`/`init_qvel`).
    init_qpos: Box<[f64]>,
    init_qvel: Box<[f64]>,
    /// The compiled model's own dynamics, the base of every task's multipliers.
    nominal: Dynamics,
}

impl Sim {
    /// Compiles `xml` (an MJCF document) for family `family`.
    pub fn from_xml(family: &'static str, xml: &str, frame_skip: usize) -> Result<Self, EnvError> {
        super::no_mujoco_log_file();
        let model = MjModel::from_xml_string(xml).map_err(|e| {
            EnvError::Unavailable(format!("{family}: MuJoCo rejected the model file: {e}"))
        })?;
        let data = MjData::new(Box::new(model));
        let init_qpos = data.qpos().into();
        let init_qvel = data.qvel().into();
        let m = data.model();
        let nominal = Dynamics {
            body_mass: m.body_mass().to_vec(),
            body_inertia: m.body_inertia().to_vec(),
            dof_damping: m.dof_damping().to_vec(),
            geom_friction: m.geom_friction().to_vec(),
        };
        Ok(Self {
            data,
            frame_skip,
            init_qpos,
            init_qvel,
            nominal,
        })
    }

    /// The compiled model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The simulation state (read-only).
    pub fn data(&self) -> &MjData<Box<MjModel>> {
        &self.data
    }

    /// The compiled model's own dynamics parameters.
    pub fn nominal(&self) -> &Dynamics {
        &self.nominal
    }

    /// The dynamics parameters now in the model.
    pub fn current(&self) -> Dynamics {
        let m = self.model();
        Dynamics {
            body_mass: m.body_mass().to_vec(),
            body_inertia: m.body_inertia().to_vec(),
            dof_damping: m.dof_damping().to_vec(),
            geom_friction: m.geom_friction().to_vec(),
        }
    }

    /// Seconds per environment step: `timestep * frame_skip` (Gymnasium's `dt`).
    pub fn dt(&self) -> f64 {
        self.model().opt().timestep * self.frame_skip as f64
    }

    pub fn init_qpos(&self) -> &[f64] {
        &self.init_qpos
    }

    pub fn init_qvel(&self) -> &[f64] {
        &self.init_qvel
    }

    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// MuJoCo warnings raised since the last reset (e.g. an unstable simulation that MuJoCo
    /// itself reset). Zero in a healthy run.
    pub fn warning_count(&self) -> u64 {
        self.data
            .warning()
            .iter()
            .map(|w| w.number.max(0) as u64)
            .sum()
    }

    /// Sets the model's dynamics to `nominal[i] * multiplier[i]` element by element, then
    /// recomputes the derived constants (`mj_setConst`). Lengths are the caller's to check
    /// ([`super::randomize::DynamicsTask::validate`]).
    pub fn set_dynamics(&mut self, mult: &Dynamics) {
        let nominal = &self.nominal;
        // SAFETY: only values of four parameter arrays change; no size, index, address or
        // plugin of the model changes, so the data stays consistent with it.
        let m = unsafe { self.data.model_mut() };
        for (dst, (b, k)) in m
            .body_mass_mut()
            .iter_mut()
            .zip(nominal.body_mass.iter().zip(&mult.body_mass))
        {
            *dst = b * k;
        }
        for (dst, (b, k)) in m
            .body_inertia_mut()
            .iter_mut()
            .zip(nominal.body_inertia.iter().zip(&mult.body_inertia))
        {
            *dst = [b[0] * k[0], b[1] * k[1], b[2] * k[2]];
        }
        for (dst, (b, k)) in m
            .dof_damping_mut()
            .iter_mut()
            .zip(nominal.dof_damping.iter().zip(&mult.dof_damping))
        {
            *dst = b * k;
        }
        for (dst, (b, k)) in m
            .geom_friction_mut()
            .iter_mut()
            .zip(nominal.geom_friction.iter().zip(&mult.geom_friction))
        {
            *dst = [b[0] * k[0], b[1] * k[1], b[2] * k[2]];
        }
        self.data.set_const();
    }

    /// Gymnasium's `reset` + `set_state(qpos, qvel)`: `mj_resetData`, then the state, then
    /// `mj_forward`.
    pub fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
    }

    /// Writes `action` clipped to `[-1, 1]` into `ctrl` and advances `frame_skip` MuJoCo steps.
    pub fn step(&mut self, action: &[f64]) {
        for (c, a) in self.data.ctrl_mut().iter_mut().zip(action) {
            *c = a.clamp(-1.0, 1.0);
        }
        for _ in 0..self.frame_skip {
            self.data.step();
        }
    }
}
