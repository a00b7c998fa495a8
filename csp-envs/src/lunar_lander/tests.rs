use super::*;

fn env_with(gravity: f64) -> LunarLander {
    let mut env = LunarLander::new();
    env.set_params(LunarLanderTask { gravity }).unwrap();
    env
}

#[test]
fn tasks_are_deterministic_and_in_range() {
    let fam = LunarLanderFamily;
    let a = fam.sample_tasks(5);
    assert_eq!(a, fam.sample_tasks(5));
    assert_eq!((a.train.len(), a.test.len()), (40, 10));
    for t in a.train.iter().chain(&a.test) {
        let g = t.parse::<LunarLanderTask>(NAME).unwrap().gravity;
        assert!(g > -12.0 && g <= -4.0, "{g}");
    }
}

#[test]
fn gravity_outside_gymnasiums_range_is_rejected() {
    let mut env = LunarLander::new();
    for g in [-12.0, 0.0, 3.0, f64::NAN] {
        let err = env.set_params(LunarLanderTask { gravity: g }).unwrap_err();
        assert!(err.to_string().contains("-12 < g < 0"), "{err}");
    }
    let t: Task = serde_json::from_str(r#"{"gravity": -5, "wind": 1}"#).unwrap();
    let err = env.set_task(&t).unwrap_err().to_string();
    assert!(err.contains("wind"), "{err}");
}

/// Python's `height[i - 1]` wraps to the last height at `i = 0`; the helipad chunks are flat.
#[test]
fn terrain_smoothing_matches_gymnasium() {
    let mut env = LunarLander::new();
    let heights = std::array::from_fn(|i| i as f64 * 0.5);
    let mut obs = [0.0; 8];
    env.reset_to(
        &ResetDraw {
            heights,
            force: [0.0; 2],
        },
        [0.0; 2],
        &mut obs,
    );
    let y = env.terrain();
    assert_eq!(y[0], 0.33 * (5.5 + 0.0 + 0.5));
    assert_eq!(y[1], 0.33 * (0.0 + 0.5 + 1.0));
    assert_eq!(y[5], 0.33 * (HELIPAD_Y + HELIPAD_Y + HELIPAD_Y));
    assert_eq!(y[10], 0.33 * (4.5 + 5.0 + 5.5));
}

/// With the engines off and before any contact, the lander falls freely: after `n` steps its
/// vertical velocity changes by `g n / FPS` (in Gymnasium's units, scaled by `(H/2)/FPS`),
/// within 3%: the legs' joints exchange some momentum with the hull.
#[test]
fn gravity_sets_the_free_fall() {
    let mut falls = Vec::new();
    for g in [-4.0, -11.0] {
        let mut env = env_with(g);
        let mut obs = [0.0; 8];
        env.reset(7, &mut obs);
        let vy0 = obs[3];
        for _ in 0..10 {
            let r = env.step(&[-1.0, 0.0], &mut obs);
            assert!(!r.terminated);
        }
        let dv = (obs[3] - vy0) / ((VIEWPORT_H / SCALE / 2.0) / FPS);
        falls.push(dv);
        assert!(
            (dv - g * 10.0 / FPS).abs() < 0.03 * g.abs() * 10.0 / FPS,
            "g {g}: dv {dv}"
        );
    }
    assert!(falls[1] < 2.5 * falls[0], "{falls:?}");
}

/// The main engine pushes up; the two side engines turn the lander opposite ways.
#[test]
fn engines_push_and_turn() {
    let run = |action: [f64; 2]| {
        let mut env = env_with(-10.0);
        let mut obs = [0.0; 8];
        env.reset(3, &mut obs);
        for _ in 0..10 {
            env.step(&action, &mut obs);
        }
        obs
    };
    let (off, main, left, right) = (
        run([-1.0, 0.0]),
        run([1.0, 0.0]),
        run([-1.0, -1.0]),
        run([-1.0, 1.0]),
    );
    assert!(main[3] > off[3] + 0.1, "main {main:?} off {off:?}");
    assert!((left[5] - off[5]) * (right[5] - off[5]) < 0.0);
    assert!((left[5] - right[5]).abs() > 0.05);
}

/// Gymnasium's heuristic lands at the default gravity: legs touch, the lander comes to rest
/// and falls asleep (+100), well before the horizon. Pushing sideways at full power instead
/// leaves the view or crashes (-100).
#[test]
fn heuristic_lands_and_sleeps_and_crashing_costs_100() {
    for seed in 0..3 {
        let mut env = env_with(-10.0);
        let mut obs = [0.0; 8];
        let mut act = [0.0; 2];
        env.reset(seed, &mut obs);
        let mut touched = false;
        let last = loop {
            heuristic(&obs, &mut act);
            let r = env.step(&act, &mut obs);
            touched |= obs[6] == 1.0 || obs[7] == 1.0;
            if r.terminated || r.truncated {
                break r;
            }
        };
        assert!(
            last.terminated && last.reward == 100.0,
            "seed {seed}: {last:?}"
        );
        assert!(touched && env.steps < HORIZON);
    }
    let mut env = env_with(-10.0);
    let mut obs = [0.0; 8];
    env.reset(0, &mut obs);
    let last = loop {
        let r = env.step(&[1.0, 1.0], &mut obs);
        if r.terminated || r.truncated {
            break r;
        }
    };
    assert_eq!(last.reward, -100.0);
}

/// The first observation is that of one step with the engines off: legs not touching, the
/// lander near the top centre, shaping started (the next reward is a difference).
#[test]
fn reset_takes_gymnasiums_first_step() {
    let mut env = env_with(-10.0);
    let mut obs = [0.0; 8];
    env.reset(1, &mut obs);
    assert_eq!(env.steps, 0);
    assert!(
        obs[0].abs() < 0.05 && (obs[1] - 1.4).abs() < 0.05,
        "{obs:?}"
    );
    assert_eq!(&obs[6..], &[0.0, 0.0]);
    assert!(env.prev_shaping.is_some());
}

/// Resets build a fresh world each time; the lander can move to another thread.
#[test]
fn many_resets_and_send() {
    fn assert_send<T: Send>(_: &T) {}
    let mut env = env_with(-8.0);
    assert_send(&env);
    let mut obs = [0.0; 8];
    for seed in 0..200 {
        env.reset(seed, &mut obs);
        env.step(&[0.5, 0.7], &mut obs);
    }
    let handle = std::thread::spawn(move || {
        let mut obs = [0.0; 8];
        env.reset(0, &mut obs);
        obs
    });
    let mut fresh = env_with(-8.0);
    let mut expect = [0.0; 8];
    fresh.reset(0, &mut expect);
    assert_eq!(handle.join().unwrap(), expect);
}

#[test]
fn scene_shows_terrain_lander_and_legs() {
    let mut env = env_with(-10.0);
    let mut obs = [0.0; 8];
    env.reset(2, &mut obs);
    env.step(&[1.0, 1.0], &mut obs);
    let scene = env.scene();
    assert_eq!(scene.view, [0.0, 0.0, W, H]);
    let polygons = scene
        .shapes
        .iter()
        .filter(|s| matches!(s, Shape::Polygon { .. }))
        .count();
    // Ground, two flags, the hull and two legs.
    assert_eq!(polygons, 6);
    // Both engines fired: two flames.
    let flames = scene
        .shapes
        .iter()
        .filter(|s| matches!(s, Shape::Circle { .. }))
        .count();
    assert_eq!(flames, 2);
}

/// A new gravity set mid-episode acts from the next step, like a reset's world would.
#[test]
fn gravity_set_mid_episode_acts_at_once() {
    let mut a = env_with(-10.0);
    let mut b = env_with(-10.0);
    let (mut oa, mut ob) = ([0.0; 8], [0.0; 8]);
    a.reset(4, &mut oa);
    b.reset(4, &mut ob);
    b.set_params(LunarLanderTask { gravity: -4.0 }).unwrap();
    for _ in 0..5 {
        a.step(&[-1.0, 0.0], &mut oa);
        b.step(&[-1.0, 0.0], &mut ob);
    }
    assert!(ob[3] > oa[3] + 0.05, "{ob:?} vs {oa:?}");
}
