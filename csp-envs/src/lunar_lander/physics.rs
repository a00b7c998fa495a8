//! The lander's Box2D world: terrain, lander body, two legs on motorised revolute joints, and
//! the contact detector, built exactly as Gymnasium's `LunarLander.reset` builds them (same
//! creation order, shapes, densities, frictions, collision filters, joint limits and motors).
//!
//! `box2d-rs` is a line-by-line port of Box2D 2.4.1 and shares its object graph through `Rc`
//! and `RefCell`, so a [`Physics`] is `!Send` by default. Every handle into the graph is
//! created in [`Physics::new`] and kept private to this struct (no method returns an `Rc`), so
//! the whole graph always moves between threads together; see the `unsafe impl Send` below.

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use box2d_rs::b2_body::{B2body, B2bodyDef, B2bodyType, BodyPtr};
use box2d_rs::b2_contact::B2contactDynTrait;
use box2d_rs::b2_fixture::{B2filter, B2fixtureDef};
use box2d_rs::b2_joint::B2JointDefEnum;
use box2d_rs::b2_math::{B2Transform, B2vec2, b2_mul_transform_by_vec2};
use box2d_rs::b2_world::{B2world, B2worldPtr};
use box2d_rs::b2_world_callbacks::B2contactListener;
use box2d_rs::b2rs_common::UserDataType;
use box2d_rs::joints::b2_revolute_joint::B2revoluteJointDef;
use box2d_rs::shapes::b2_edge_shape::B2edgeShape;
use box2d_rs::shapes::b2_polygon_shape::B2polygonShape;

use super::consts::*;

/// Which body a fixture belongs to (the fixture's user data), for the contact detector.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) enum Part {
    #[default]
    Ground,
    Lander,
    /// Gymnasium's `legs[i]`: leg 0 is the one at `+x` (created with `i = -1`).
    Leg(usize),
}

/// The user-data types of this world.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LanderData;

impl UserDataType for LanderData {
    type Fixture = Part;
    type Body = ();
    type Joint = ();
}

/// What Gymnasium's `ContactDetector` records: the lander body touched something (game over)
/// and each leg's current ground contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Contacts {
    pub game_over: bool,
    pub legs: [bool; 2],
}

struct ContactDetector {
    contacts: Rc<Cell<Contacts>>,
}

impl ContactDetector {
    fn parts(contact: &dyn B2contactDynTrait<LanderData>) -> [Part; 2] {
        let base = contact.get_base();
        let part = |f: box2d_rs::b2_fixture::FixturePtr<LanderData>| {
            f.borrow().get_user_data().unwrap_or_default()
        };
        [part(base.get_fixture_a()), part(base.get_fixture_b())]
    }
}

impl B2contactListener<LanderData> for ContactDetector {
    fn begin_contact(&mut self, contact: &mut dyn B2contactDynTrait<LanderData>) {
        let mut c = self.contacts.get();
        for p in Self::parts(contact) {
            match p {
                Part::Lander => c.game_over = true,
                Part::Leg(i) => c.legs[i] = true,
                Part::Ground => {}
            }
        }
        self.contacts.set(c);
    }

    fn end_contact(&mut self, contact: &mut dyn B2contactDynTrait<LanderData>) {
        let mut c = self.contacts.get();
        for p in Self::parts(contact) {
            if let Part::Leg(i) = p {
                c.legs[i] = false;
            }
        }
        self.contacts.set(c);
    }
}

/// The kinematic state of one body (Box2D's f32 values).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct BodyState {
    pub position: [f32; 2],
    pub angle: f32,
    pub velocity: [f32; 2],
    pub angular_velocity: f32,
}

/// One lander world. Private handles only; see the module doc.
pub(super) struct Physics {
    world: B2worldPtr<LanderData>,
    lander: BodyPtr<LanderData>,
    legs: [BodyPtr<LanderData>; 2],
    contacts: Rc<Cell<Contacts>>,
}

// SAFETY: `Physics` is `!Send` only because of the `Rc`/`RefCell` handles of box2d-rs. All of
// them (world, bodies, fixtures, joints, contacts, the listener and its `Rc<Cell<Contacts>>`)
// are created by `Physics::new` and are reachable only through this struct's private fields:
// no method hands out a clone, so no two threads can ever hold clones of the same `Rc`. Moving
// a `Physics` moves the whole graph at once, and `Physics` is not `Sync`, so it is only ever
// used from one thread at a time. box2d-rs keeps no thread-local state (its only statics are
// atomic profiling counters).
unsafe impl Send for Physics {}

impl std::fmt::Debug for Physics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Physics")
            .field("lander", &self.lander_state())
            .field("contacts", &self.contacts.get())
            .finish_non_exhaustive()
    }
}

fn v(x: f64, y: f64) -> B2vec2 {
    B2vec2::new(x as f32, y as f32)
}

impl Physics {
    /// Builds the world of Gymnasium's `reset`: the terrain through `smooth_y` (11 points at
    /// `chunk_x`), the lander at the top centre with `initial_force` applied to its centre, and
    /// the two legs. `gravity` is the world's y gravity.
    pub fn new(gravity: f64, smooth_y: &[f64; CHUNKS], initial_force: [f64; 2]) -> Physics {
        let world = B2world::<LanderData>::new(v(0.0, gravity));
        let contacts = Rc::new(Cell::new(Contacts::default()));
        world
            .borrow_mut()
            .set_contact_listener(Rc::new(RefCell::new(ContactDetector {
                contacts: contacts.clone(),
            })));

        // The moon: a static body with the bottom edge (default fixture: friction 0.2) and
        // the ten terrain edges (friction 0.1), in Gymnasium's order.
        let moon = B2world::create_body(world.clone(), &B2bodyDef::default());
        let mut bottom = B2edgeShape::default();
        bottom.set_two_sided(v(0.0, 0.0), v(W, 0.0));
        B2body::create_fixture(
            moon.clone(),
            &B2fixtureDef {
                shape: Some(Rc::new(RefCell::new(bottom))),
                user_data: Some(Part::Ground),
                ..Default::default()
            },
        );
        for i in 0..CHUNKS - 1 {
            let mut edge = B2edgeShape::default();
            edge.set_two_sided(
                v(chunk_x(i), smooth_y[i]),
                v(chunk_x(i + 1), smooth_y[i + 1]),
            );
            B2body::create_fixture(
                moon.clone(),
                &B2fixtureDef {
                    shape: Some(Rc::new(RefCell::new(edge))),
                    user_data: Some(Part::Ground),
                    density: 0.0,
                    friction: 0.1,
                    ..Default::default()
                },
            );
        }

        let lander = B2world::create_body(
            world.clone(),
            &B2bodyDef {
                body_type: B2bodyType::B2DynamicBody,
                position: v(INITIAL_X, INITIAL_Y),
                angle: 0.0,
                ..Default::default()
            },
        );
        let mut hull = B2polygonShape::default();
        let points: Vec<B2vec2> = LANDER_POLY
            .iter()
            .map(|&(x, y)| v(x / SCALE, y / SCALE))
            .collect();
        hull.set(&points);
        B2body::create_fixture(
            lander.clone(),
            &B2fixtureDef {
                shape: Some(Rc::new(RefCell::new(hull))),
                user_data: Some(Part::Lander),
                density: 5.0,
                friction: 0.1,
                restitution: 0.0,
                filter: B2filter {
                    category_bits: 0x0010,
                    mask_bits: 0x001,
                    group_index: 0,
                },
                ..Default::default()
            },
        );
        lander
            .borrow_mut()
            .apply_force_to_center(v(initial_force[0], initial_force[1]), true);

        let legs = [-1.0f64, 1.0].map(|i| {
            let leg = B2world::create_body(
                world.clone(),
                &B2bodyDef {
                    body_type: B2bodyType::B2DynamicBody,
                    position: v(INITIAL_X - i * LEG_AWAY / SCALE, INITIAL_Y),
                    angle: (i * 0.05) as f32,
                    ..Default::default()
                },
            );
            let mut shape = B2polygonShape::default();
            shape.set_as_box((LEG_W / SCALE) as f32, (LEG_H / SCALE) as f32);
            B2body::create_fixture(
                leg.clone(),
                &B2fixtureDef {
                    shape: Some(Rc::new(RefCell::new(shape))),
                    user_data: Some(Part::Leg(if i < 0.0 { 0 } else { 1 })),
                    density: 1.0,
                    restitution: 0.0,
                    filter: B2filter {
                        category_bits: 0x0020,
                        mask_bits: 0x001,
                        group_index: 0,
                    },
                    ..Default::default()
                },
            );
            let (lower, upper) = if i < 0.0 {
                (0.9 - 0.5, 0.9)
            } else {
                (-0.9, -0.9 + 0.5)
            };
            let mut rjd = B2revoluteJointDef::<LanderData> {
                local_anchor_a: v(0.0, 0.0),
                local_anchor_b: v(i * LEG_AWAY / SCALE, LEG_DOWN / SCALE),
                enable_motor: true,
                enable_limit: true,
                max_motor_torque: LEG_SPRING_TORQUE as f32,
                motor_speed: (0.3 * i) as f32,
                lower_angle: lower as f32,
                upper_angle: upper as f32,
                ..Default::default()
            };
            rjd.base.body_a = Some(lander.clone());
            rjd.base.body_b = Some(leg.clone());
            world
                .borrow_mut()
                .create_joint(&B2JointDefEnum::RevoluteJoint(rjd));
            leg
        });

        Physics {
            world,
            lander,
            legs,
            contacts,
        }
    }

    /// Applies a linear impulse to the lander at a world point (waking it), as the engines do.
    pub fn apply_impulse(&mut self, impulse: [f64; 2], point: [f64; 2]) {
        self.lander.borrow_mut().apply_linear_impulse(
            v(impulse[0], impulse[1]),
            v(point[0], point[1]),
            true,
        );
    }

    /// Changes the world's y gravity (from the next step on).
    pub fn set_gravity(&mut self, gravity: f64) {
        self.world.borrow_mut().set_gravity(v(0.0, gravity));
    }

    /// One world step of `1/FPS` s with Gymnasium's iteration counts.
    pub fn step(&mut self) {
        self.world
            .borrow_mut()
            .step((1.0 / FPS) as f32, VELOCITY_ITERATIONS, POSITION_ITERATIONS);
    }

    fn state_of(body: &BodyPtr<LanderData>) -> BodyState {
        let b = body.borrow();
        let (p, vel) = (b.get_position(), b.get_linear_velocity());
        BodyState {
            position: [p.x, p.y],
            angle: b.get_angle(),
            velocity: [vel.x, vel.y],
            angular_velocity: b.get_angular_velocity(),
        }
    }

    pub fn lander_state(&self) -> BodyState {
        Self::state_of(&self.lander)
    }

    pub fn leg_state(&self, i: usize) -> BodyState {
        Self::state_of(&self.legs[i])
    }

    pub fn lander_awake(&self) -> bool {
        self.lander.borrow().is_awake()
    }

    pub fn contacts(&self) -> Contacts {
        self.contacts.get()
    }

    /// `points` (body-local, metres) mapped through the lander's (`None`) or a leg's transform.
    pub fn to_world(&self, leg: Option<usize>, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let body = leg.map_or(&self.lander, |i| &self.legs[i]);
        let xf: B2Transform = body.borrow().get_transform();
        points
            .iter()
            .map(|p| {
                let w = b2_mul_transform_by_vec2(xf, v(p[0], p[1]));
                [f64::from(w.x), f64::from(w.y)]
            })
            .collect()
    }
}
