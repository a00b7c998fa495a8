//! Random dynamics parameters of the "params" families, as in rand_param_envs.
//!
//! A task holds one **multiplier per element** of four model arrays (not one factor per array):
//!
//! | array            | shape       | multiplier          |
//! |------------------|-------------|---------------------|
//! | `body_mass`      | nbody       | `1.5 ** U(-3, 3)`   |
//! | `body_inertia`   | nbody x 3   | `1.5 ** U(-3, 3)`   |
//! | `dof_damping`    | nv          | `1.3 ** U(-3, 3)`   |
//! | `geom_friction`  | ngeom x 3   | `1.5 ** U(-3, 3)`   |
//!
//! The environment sets `value = nominal * multiplier`, the nominal being the compiled model's
//! own value, then recomputes the derived constants (`mj_setConst`). Entries whose nominal is
//! zero (the world body's mass and inertia, the root joints' damping) stay zero.
//!
//! **Choice**: a task stores the multipliers, not the log-scale exponents nor the resulting
//! values: `1.0` everywhere is the nominal model, a user can read "this body is 2.1x heavier",
//! and the same task applies to the model no matter what else changed. In JSON:
//! `{"body_mass": [..], "body_inertia": [[..3], ..], "dof_damping": [..], "geom_friction":
//! [[..3], ..]}`, all four required (an empty or partial task is an error, like a misspelt
//! field; the nominal model is all ones).
//! The sampler draws the exponents from one ChaCha8 stream per seed, array by array in the order
//! above, row-major, train tasks first.

use crate::{EnvError, Task, TaskSet};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// rand_param_envs' `log_scale_limit`.
pub const LOG_SCALE_LIMIT: f64 = 3.0;
/// Base of the mass, inertia and friction multipliers.
pub const MASS_INERTIA_FRICTION_BASE: f64 = 1.5;
/// Base of the damping multipliers.
pub const DAMPING_BASE: f64 = 1.3;

/// Values (or multipliers) of the four randomised model arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct Dynamics {
    pub body_mass: Vec<f64>,
    pub body_inertia: Vec<[f64; 3]>,
    pub dof_damping: Vec<f64>,
    pub geom_friction: Vec<[f64; 3]>,
}

/// The sizes of a model's randomised arrays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DynamicsShape {
    pub nbody: usize,
    pub nv: usize,
    pub ngeom: usize,
}

impl Dynamics {
    /// All multipliers one: the nominal model.
    pub fn ones(shape: DynamicsShape) -> Self {
        Self {
            body_mass: vec![1.0; shape.nbody],
            body_inertia: vec![[1.0; 3]; shape.nbody],
            dof_damping: vec![1.0; shape.nv],
            geom_friction: vec![[1.0; 3]; shape.ngeom],
        }
    }
}

/// A params task: the multipliers of the four arrays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsTask {
    pub body_mass: Vec<f64>,
    pub body_inertia: Vec<[f64; 3]>,
    pub dof_damping: Vec<f64>,
    pub geom_friction: Vec<[f64; 3]>,
}

impl DynamicsTask {
    pub fn from_multipliers(m: Dynamics) -> Self {
        Self {
            body_mass: m.body_mass,
            body_inertia: m.body_inertia,
            dof_damping: m.dof_damping,
            geom_friction: m.geom_friction,
        }
    }

    /// All multipliers one: the nominal model.
    pub fn nominal(shape: DynamicsShape) -> Self {
        Self::from_multipliers(Dynamics::ones(shape))
    }

    pub fn to_task(&self) -> Task {
        Task::from_params(self)
    }

    /// Parses and checks a task for `family`, whose model has `shape`: all four arrays, of the
    /// model's lengths, every multiplier finite and positive.
    pub fn validate(
        task: &Task,
        family: &'static str,
        shape: DynamicsShape,
    ) -> Result<Dynamics, EnvError> {
        let t: DynamicsTask = task.parse(family)?;
        let scalar = |x: &f64| std::slice::from_ref(x).to_vec();
        let row = |r: &[f64; 3]| r.to_vec();
        checked(family, "body_mass", &t.body_mass, shape.nbody, scalar)?;
        checked(family, "body_inertia", &t.body_inertia, shape.nbody, row)?;
        checked(family, "dof_damping", &t.dof_damping, shape.nv, scalar)?;
        checked(family, "geom_friction", &t.geom_friction, shape.ngeom, row)?;
        Ok(Dynamics {
            body_mass: t.body_mass,
            body_inertia: t.body_inertia,
            dof_damping: t.dof_damping,
            geom_friction: t.geom_friction,
        })
    }
}

/// Checks that `given` has `expected` entries and that every number is finite and positive.
fn checked<T>(
    family: &'static str,
    field: &str,
    given: &[T],
    expected: usize,
    numbers: impl Fn(&T) -> Vec<f64>,
) -> Result<(), EnvError> {
    if given.len() != expected {
        return Err(EnvError::WrongLength {
            context: format!("{family} task field `{field}`"),
            what: "entries",
            expected,
            got: given.len(),
        });
    }
    for (i, row) in given.iter().enumerate() {
        if let Some(x) = numbers(row)
            .into_iter()
            .find(|x| !(x.is_finite() && *x > 0.0))
        {
            return Err(EnvError::BadTask {
                family,
                message: format!("`{field}`[{i}] is {x}: multipliers must be finite and positive"),
            });
        }
    }
    Ok(())
}

/// Draws one task's multipliers.
pub fn sample_multipliers(rng: &mut impl Rng, shape: DynamicsShape) -> Dynamics {
    let mut draw = |base: f64| base.powf(rng.random_range(-LOG_SCALE_LIMIT..LOG_SCALE_LIMIT));
    let body_mass = (0..shape.nbody)
        .map(|_| draw(MASS_INERTIA_FRICTION_BASE))
        .collect();
    let body_inertia = (0..shape.nbody)
        .map(|_| std::array::from_fn(|_| draw(MASS_INERTIA_FRICTION_BASE)))
        .collect();
    let dof_damping = (0..shape.nv).map(|_| draw(DAMPING_BASE)).collect();
    let geom_friction = (0..shape.ngeom)
        .map(|_| std::array::from_fn(|_| draw(MASS_INERTIA_FRICTION_BASE)))
        .collect();
    Dynamics {
        body_mass,
        body_inertia,
        dof_damping,
        geom_friction,
    }
}

/// `n_train` then `n_test` tasks from one seed (the params families draw both sets from the
/// same distribution).
pub fn sample_task_set(seed: u64, shape: DynamicsShape, n_train: usize, n_test: usize) -> TaskSet {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut one = || DynamicsTask::from_multipliers(sample_multipliers(&mut rng, shape)).to_task();
    let train = (0..n_train).map(|_| one()).collect();
    let test = (0..n_test).map(|_| one()).collect();
    TaskSet { train, test }
}
