//! LunarLander-params: Gymnasium's continuous `LunarLander` (v3) on Box2D, with the world's
//! gravity as the task.
//!
//! The environment follows Gymnasium 1.4's `lunar_lander.py` line by line: the same terrain
//! draw (12 heights `U(0, H/2)`, helipad flattened, 3-point smoothing with Python's wrap-around
//! at index -1), the same initial random force `U(-1000, 1000)^2`, the same engine impulses with
//! dispersion (two `U(-1, 1)/SCALE` draws every step, fired or not), the world step `1/50` s
//! with 180 velocity and 60 position iterations, the same observation normalisation, shaping
//! reward, fuel costs, crash / out-of-view (`-100`) and sleep (`+100`) terminations. A reset
//! runs one step with action `[0, 0]` and returns that step's observation, as Gymnasium does.
//! Episodes are truncated at the horizon of 1000 steps (Gymnasium's `TimeLimit`).
//!
//! Randomness: each reset seeds a ChaCha8 stream with the reset seed and draws, in Gymnasium's
//! order, the terrain heights, the initial force, then two dispersion numbers per step. The
//! numbers differ from Gymnasium's PCG64 stream; for parity tests [`LunarLander::reset_to`]
//! and [`LunarLander::step_with_dispersion`] take them explicitly.
//!
//! Particles: Gymnasium 1.4 creates engine particles only when rendering (`render_mode` set),
//! and they collide only with the ground, never with the lander, so they have no effect on the
//! lander's physics. This environment has none; the scene draws a flame where an engine fired.
//!
//! Parity with Gymnasium (Box2D 2.3.10 through `box2d-py`) is close, not bitwise: this crate
//! runs the Rust port of Box2D 2.4.1. `tests/lunar_lander_gym_parity.rs` replays four
//! episodes recorded by `tools/gym_reference_box2d.py` (gravities -10, -5.5, -11.5, -7.25; same
//! terrain, initial force, dispersions and actions). The observation's continuous components
//! agree within 1.8e-4 over the first 10 steps (f32 rounding) until a leg's revolute joint
//! meets its limit (about step 14), where 2.3's block solver and 2.4's separate limit rows
//! differ; within 5.4e-3 over the first 50 steps, and within 3.0e-2 over the whole flight
//! (123-207 steps) before the first leg contact. Rewards agree within 0.1 over the first 50
//! steps. The two open-loop episodes crash on exactly the step Gymnasium's do; the two
//! heuristic landings fall asleep (+100) 9 and 19 steps after Gymnasium's. The test asserts
//! these numbers with about 2x headroom (`cargo test -p csp-envs --test
//! lunar_lander_gym_parity -- --nocapture print` prints them).

mod physics;

use crate::scene::{Rgb, Scene, Shape};
use crate::{Env, EnvError, EnvSpec, StepResult, Task, TaskFamily, TaskSet};
use physics::Physics;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Gymnasium's constants (`lunar_lander.py`), as f64 like Python's floats.
mod consts {
    pub const FPS: f64 = 50.0;
    pub const SCALE: f64 = 30.0;
    pub const MAIN_ENGINE_POWER: f64 = 13.0;
    pub const SIDE_ENGINE_POWER: f64 = 0.6;
    pub const INITIAL_RANDOM: f64 = 1000.0;
    pub const LANDER_POLY: [(f64, f64); 6] = [
        (-14.0, 17.0),
        (-17.0, 0.0),
        (-17.0, -10.0),
        (17.0, -10.0),
        (17.0, 0.0),
        (14.0, 17.0),
    ];
    pub const LEG_AWAY: f64 = 20.0;
    pub const LEG_DOWN: f64 = 18.0;
    pub const LEG_W: f64 = 2.0;
    pub const LEG_H: f64 = 8.0;
    pub const LEG_SPRING_TORQUE: f64 = 40.0;
    pub const SIDE_ENGINE_HEIGHT: f64 = 14.0;
    pub const SIDE_ENGINE_AWAY: f64 = 12.0;
    pub const MAIN_ENGINE_Y_LOCATION: f64 = 4.0;
    pub const VIEWPORT_W: f64 = 600.0;
    pub const VIEWPORT_H: f64 = 400.0;
    pub const VELOCITY_ITERATIONS: i32 = 6 * 30;
    pub const POSITION_ITERATIONS: i32 = 2 * 30;
    /// World width and height (metres).
    pub const W: f64 = VIEWPORT_W / SCALE;
    pub const H: f64 = VIEWPORT_H / SCALE;
    pub const CHUNKS: usize = 11;
    pub const HELIPAD_Y: f64 = H / 4.0;
    pub const INITIAL_X: f64 = VIEWPORT_W / SCALE / 2.0;
    pub const INITIAL_Y: f64 = VIEWPORT_H / SCALE;

    /// `chunk_x[i] = W / (CHUNKS - 1) * i`.
    pub fn chunk_x(i: usize) -> f64 {
        W / (CHUNKS - 1) as f64 * i as f64
    }
}
use consts::*;

const NAME: &str = "lunarlander-params";
const HORIZON: usize = 1000;
const N_TRAIN: usize = 40;
const N_TEST: usize = 10;
/// Gymnasium's default gravity.
const DEFAULT_GRAVITY: f64 = -10.0;

/// The lander's task parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LunarLanderTask {
    /// The world's y gravity (m/s²), in Gymnasium's open range `(-12, 0)`.
    pub gravity: f64,
}

impl Default for LunarLanderTask {
    fn default() -> Self {
        Self {
            gravity: DEFAULT_GRAVITY,
        }
    }
}

impl LunarLanderTask {
    pub fn to_task(self) -> Task {
        Task::from_params(&self)
    }
}

/// What a reset draws: the 12 raw terrain heights (before the helipad is flattened) and the
/// initial force on the lander. Gymnasium draws the same numbers from its own generator; a
/// parity test passes the ones it recorded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResetDraw {
    pub heights: [f64; CHUNKS + 1],
    pub force: [f64; 2],
}

/// Which engines fired in the last step and where (for drawing flames).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Firing {
    main: Option<([f64; 2], f64)>,
    side: Option<([f64; 2], f64)>,
}

/// The lunar lander environment.
#[derive(Debug)]
pub struct LunarLander {
    spec: EnvSpec,
    task: LunarLanderTask,
    rng: ChaCha8Rng,
    /// `None` until the first reset.
    physics: Option<Physics>,
    smooth_y: [f64; CHUNKS],
    prev_shaping: Option<f64>,
    firing: Firing,
    steps: usize,
}

impl Default for LunarLander {
    fn default() -> Self {
        Self::new()
    }
}

fn spec() -> EnvSpec {
    let names = [
        "x",
        "y",
        "vx",
        "vy",
        "angle",
        "omega",
        "contact_r",
        "contact_l",
    ];
    let latex = ["x", "y", "v_x", "v_y", r"\theta", r"\omega", "c_r", "c_l"];
    // Box2D caps a body's motion per step at 2 m and 0.5*pi rad, so the velocities are
    // bounded: 100 m/s gives |vx| <= 20 and |vy| <= 13.34 after normalisation, 25*pi rad/s
    // gives |omega| <= 31.5. |x| >= 1 terminates, so x overshoots by one step at most; the
    // lander cannot go below the ground (y >= -0.6). Height and angle are unbounded.
    let inf = f64::INFINITY;
    EnvSpec {
        name: NAME,
        obs_dim: 8,
        action_dim: 2,
        obs_names: names.iter().map(|s| s.to_string()).collect(),
        obs_latex: latex.iter().map(|s| s.to_string()).collect(),
        obs_low: vec![-1.2, -1.0, -20.0, -13.34, -inf, -31.5, 0.0, 0.0],
        obs_high: vec![1.2, inf, 20.0, 13.34, inf, 31.5, 1.0, 1.0],
        action_low: vec![-1.0; 2],
        action_high: vec![1.0; 2],
        horizon: HORIZON,
    }
}

impl LunarLander {
    pub fn new() -> Self {
        Self {
            spec: spec(),
            task: LunarLanderTask::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
            physics: None,
            smooth_y: [0.0; CHUNKS],
            prev_shaping: None,
            firing: Firing::default(),
            steps: 0,
        }
    }

    pub fn task(&self) -> LunarLanderTask {
        self.task
    }

    /// Sets the typed task directly. The gravity applies from the next step on, and every
    /// reset builds its world with it.
    pub fn set_params(&mut self, task: LunarLanderTask) -> Result<(), EnvError> {
        if !(task.gravity > -12.0 && task.gravity < 0.0) {
            return Err(EnvError::BadTask {
                family: NAME,
                message: format!(
                    "gravity must lie in Gymnasium's range -12 < g < 0, got {}",
                    task.gravity
                ),
            });
        }
        self.task = task;
        if let Some(p) = &mut self.physics {
            p.set_gravity(task.gravity);
        }
        Ok(())
    }

    /// Resets to the world Gymnasium would build from `draw`, then runs the reset's step with
    /// action `[0, 0]` and the given raw dispersion numbers (`U(-1, 1)` each).
    pub fn reset_to(&mut self, draw: &ResetDraw, dispersion: [f64; 2], obs: &mut [f64]) {
        let mut height = draw.heights;
        for h in &mut height[CHUNKS / 2 - 2..=CHUNKS / 2 + 2] {
            *h = HELIPAD_Y;
        }
        // Python's `height[i - 1]` at i = 0 is the last element.
        let at = |i: isize| height[i.rem_euclid((CHUNKS + 1) as isize) as usize];
        for i in 0..CHUNKS {
            let i = i as isize;
            self.smooth_y[i as usize] = 0.33 * (at(i - 1) + at(i) + at(i + 1));
        }
        self.physics = Some(Physics::new(self.task.gravity, &self.smooth_y, draw.force));
        self.prev_shaping = None;
        self.steps = 0;
        self.step_with_dispersion(&[0.0, 0.0], dispersion, obs);
        self.steps = 0;
    }

    /// One step with the given raw dispersion numbers instead of the environment's own draws.
    pub fn step_with_dispersion(
        &mut self,
        action: &[f64],
        dispersion: [f64; 2],
        obs: &mut [f64],
    ) -> StepResult {
        let physics = self
            .physics
            .as_mut()
            .expect("LunarLander::step called before reset");
        let a = [action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)];
        let lander = physics.lander_state();
        let angle = f64::from(lander.angle);
        let pos = lander.position.map(f64::from);
        let tip = (angle.sin(), angle.cos());
        let side = (-tip.1, tip.0);
        let dispersion = dispersion.map(|u| u / SCALE);
        self.firing = Firing::default();

        let mut m_power = 0.0;
        if a[0] > 0.0 {
            m_power = (a[0].clamp(0.0, 1.0) + 1.0) * 0.5;
            let ox = tip.0 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0])
                + side.0 * dispersion[1];
            let oy = -tip.1 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0])
                - side.1 * dispersion[1];
            let impulse_pos = [pos[0] + ox, pos[1] + oy];
            physics.apply_impulse(
                [
                    -ox * MAIN_ENGINE_POWER * m_power,
                    -oy * MAIN_ENGINE_POWER * m_power,
                ],
                impulse_pos,
            );
            self.firing.main = Some((impulse_pos, m_power));
        }

        let mut s_power = 0.0;
        if a[1].abs() > 0.5 {
            let direction = a[1].signum();
            s_power = a[1].abs().clamp(0.5, 1.0);
            let ox = tip.0 * dispersion[0]
                + side.0 * (3.0 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE);
            let oy = -tip.1 * dispersion[0]
                - side.1 * (3.0 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE);
            // Gymnasium's 17 (not SIDE_ENGINE_HEIGHT) in x: kept for parity.
            let impulse_pos = [
                pos[0] + ox - tip.0 * 17.0 / SCALE,
                pos[1] + oy + tip.1 * SIDE_ENGINE_HEIGHT / SCALE,
            ];
            physics.apply_impulse(
                [
                    -ox * SIDE_ENGINE_POWER * s_power,
                    -oy * SIDE_ENGINE_POWER * s_power,
                ],
                impulse_pos,
            );
            self.firing.side = Some((impulse_pos, s_power));
        }

        physics.step();

        let lander = physics.lander_state();
        let contacts = physics.contacts();
        let [px, py] = lander.position.map(f64::from);
        let [vx, vy] = lander.velocity.map(f64::from);
        let state = [
            (px - VIEWPORT_W / SCALE / 2.0) / (VIEWPORT_W / SCALE / 2.0),
            (py - (HELIPAD_Y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2.0),
            vx * (VIEWPORT_W / SCALE / 2.0) / FPS,
            vy * (VIEWPORT_H / SCALE / 2.0) / FPS,
            f64::from(lander.angle),
            20.0 * f64::from(lander.angular_velocity) / FPS,
            if contacts.legs[0] { 1.0 } else { 0.0 },
            if contacts.legs[1] { 1.0 } else { 0.0 },
        ];
        obs[..8].copy_from_slice(&state);

        let shaping = -100.0 * (state[0] * state[0] + state[1] * state[1]).sqrt()
            - 100.0 * (state[2] * state[2] + state[3] * state[3]).sqrt()
            - 100.0 * state[4].abs()
            + 10.0 * state[6]
            + 10.0 * state[7];
        let mut reward = self.prev_shaping.map_or(0.0, |prev| shaping - prev);
        self.prev_shaping = Some(shaping);
        reward -= m_power * 0.30;
        reward -= s_power * 0.03;

        let mut terminated = false;
        if contacts.game_over || state[0].abs() >= 1.0 {
            terminated = true;
            reward = -100.0;
        }
        if !physics.lander_awake() {
            terminated = true;
            reward = 100.0;
        }
        self.steps += 1;
        StepResult {
            reward,
            terminated,
            truncated: !terminated && self.steps >= HORIZON,
        }
    }

    /// The smoothed terrain heights at `x = 2 i` of the current episode.
    pub fn terrain(&self) -> [f64; CHUNKS] {
        self.smooth_y
    }

    /// The raw Box2D state of the lander body: `[x, y, angle, vx, vy, omega]` (world units).
    pub fn lander_state(&self) -> Option<[f32; 6]> {
        self.physics.as_ref().map(|p| {
            let s = p.lander_state();
            [
                s.position[0],
                s.position[1],
                s.angle,
                s.velocity[0],
                s.velocity[1],
                s.angular_velocity,
            ]
        })
    }

    /// The raw Box2D pose of leg `i` (Gymnasium's `legs[i]`): `[x, y, angle]`.
    pub fn leg_pose(&self, i: usize) -> Option<[f32; 3]> {
        self.physics.as_ref().map(|p| {
            let s = p.leg_state(i);
            [s.position[0], s.position[1], s.angle]
        })
    }
}

impl Env for LunarLander {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn set_task(&mut self, task: &Task) -> Result<(), EnvError> {
        self.set_params(task.parse(NAME)?)
    }

    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let heights = std::array::from_fn(|_| self.rng.random_range(0.0..H / 2.0));
        let force = [(); 2].map(|_| self.rng.random_range(-INITIAL_RANDOM..INITIAL_RANDOM));
        let dispersion = self.draw_dispersion();
        self.reset_to(&ResetDraw { heights, force }, dispersion, obs);
    }

    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> StepResult {
        let dispersion = self.draw_dispersion();
        self.step_with_dispersion(action, dispersion, obs)
    }

    fn scene(&self) -> Scene {
        self.draw()
    }
}

impl LunarLander {
    fn draw_dispersion(&mut self) -> [f64; 2] {
        [(); 2].map(|_| self.rng.random_range(-1.0..1.0))
    }

    fn draw(&self) -> Scene {
        const SKY: Rgb = [0, 0, 0];
        const GROUND: Rgb = [255, 255, 255];
        const BODY: Rgb = [128, 102, 230];
        const FLAG: Rgb = [204, 204, 0];
        const FLAME: Rgb = [255, 140, 40];
        let mut shapes = Vec::new();
        let mut ground = vec![[0.0, 0.0]];
        ground.extend((0..CHUNKS).map(|i| [chunk_x(i), self.smooth_y[i]]));
        ground.push([W, 0.0]);
        shapes.push(Shape::Polygon {
            points: ground,
            fill: GROUND,
        });
        for x in [chunk_x(CHUNKS / 2 - 1), chunk_x(CHUNKS / 2 + 1)] {
            let (y1, y2) = (HELIPAD_Y, HELIPAD_Y + 50.0 / SCALE);
            shapes.push(Shape::Line {
                a: [x, y1],
                b: [x, y2],
                width: 1.5 / SCALE,
                color: [255, 255, 255],
            });
            shapes.push(Shape::Polygon {
                points: vec![
                    [x, y2],
                    [x, y2 - 10.0 / SCALE],
                    [x + 25.0 / SCALE, y2 - 5.0 / SCALE],
                ],
                fill: FLAG,
            });
        }
        if let Some(p) = &self.physics {
            for (point, power) in [self.firing.main, self.firing.side].into_iter().flatten() {
                shapes.push(Shape::Circle {
                    center: point,
                    radius: (2.0 + 4.0 * power) / SCALE,
                    fill: FLAME,
                });
            }
            let hull: Vec<[f64; 2]> = LANDER_POLY
                .iter()
                .map(|&(x, y)| [x / SCALE, y / SCALE])
                .collect();
            shapes.push(Shape::Polygon {
                points: p.to_world(None, &hull),
                fill: BODY,
            });
            let (hw, hh) = (LEG_W / SCALE, LEG_H / SCALE);
            let leg_box = [[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]];
            for i in 0..2 {
                shapes.push(Shape::Polygon {
                    points: p.to_world(Some(i), &leg_box),
                    fill: BODY,
                });
            }
        }
        Scene {
            shapes,
            view: [0.0, 0.0, W, H],
            background: SKY,
        }
    }
}

/// Gymnasium's `heuristic` controller for the continuous lander (`lunar_lander.py`): points the
/// lander towards the pad, holds a target height proportional to the horizontal offset, and
/// only damps the fall once a leg touches. Lands most episodes at gravity -10.
pub fn heuristic(obs: &[f64], action: &mut [f64]) {
    let s = obs;
    let angle_targ = (s[0] * 0.5 + s[2] * 1.0).clamp(-0.4, 0.4);
    let hover_targ = 0.55 * s[0].abs();
    let mut angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0;
    let mut hover_todo = (hover_targ - s[1]) * 0.5 - s[3] * 0.5;
    if s[6] != 0.0 || s[7] != 0.0 {
        angle_todo = 0.0;
        hover_todo = -s[3] * 0.5;
    }
    action[0] = (hover_todo * 20.0 - 1.0).clamp(-1.0, 1.0);
    action[1] = (-angle_todo * 20.0).clamp(-1.0, 1.0);
}

/// The LunarLander-params family.
#[derive(Debug, Clone, Copy, Default)]
pub struct LunarLanderFamily;

impl TaskFamily for LunarLanderFamily {
    fn name(&self) -> &'static str {
        NAME
    }

    fn spec(&self) -> EnvSpec {
        spec()
    }

    fn make_env(&self) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(LunarLander::new()))
    }

    /// Train and test gravities both `U(-12, -4)`, open at -12: `g = -4 - 8 u`, `u ~ U[0, 1)`.
    fn sample_tasks(&self, seed: u64) -> TaskSet {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut draw = |n: usize| -> Vec<Task> {
            (0..n)
                .map(|_| {
                    let u: f64 = rng.random_range(0.0..1.0);
                    LunarLanderTask {
                        gravity: -4.0 - 8.0 * u,
                    }
                    .to_task()
                })
                .collect()
        };
        let train = draw(N_TRAIN);
        let test = draw(N_TEST);
        TaskSet { train, test }
    }
}

#[cfg(test)]
mod tests;
