//! Per-task replay buffers (PEARL keeps two per task: the RL buffer and the encoder buffer).
//!
//! A buffer is a ring of preallocated `f32` columns; terminal and truncated are stored apart
//! (only `terminated` stops bootstrapping; a horizon cut is not a terminal). Sampling is
//! uniform with replacement, as PEARL's `random_batch`, from the caller's seeded RNG.

use crate::config::ContextDraw;
use crate::nets::params::HostTensors;
use anyhow::{Result, bail};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One transition, in the learner's precision.
#[derive(Clone, Debug, PartialEq)]
pub struct Step<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub truncated: bool,
}

/// A ring buffer of transitions of one task.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    action_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    truncated: Vec<f32>,
}

/// Gathered columns of a batch (row-major, `rows` rows).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    pub rows: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer; memory grows with the data up to `capacity` transitions.
    pub fn new(obs_dim: usize, action_dim: usize, capacity: usize) -> Self {
        Self {
            obs_dim,
            action_dim,
            capacity,
            len: 0,
            next: 0,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn clear(&mut self) {
        *self = Self::new(self.obs_dim, self.action_dim, self.capacity);
    }

    pub fn push(&mut self, s: &Step) {
        let (n, a) = (self.obs_dim, self.action_dim);
        debug_assert!(s.obs.len() == n && s.next_obs.len() == n && s.action.len() == a);
        if self.len < self.capacity {
            self.obs.extend_from_slice(s.obs);
            self.actions.extend_from_slice(s.action);
            self.rewards.push(s.reward);
            self.next_obs.extend_from_slice(s.next_obs);
            self.terminated.push(s.terminated as u8 as f32);
            self.truncated.push(s.truncated as u8 as f32);
            self.len += 1;
        } else {
            let i = self.next;
            self.obs[i * n..(i + 1) * n].copy_from_slice(s.obs);
            self.actions[i * a..(i + 1) * a].copy_from_slice(s.action);
            self.rewards[i] = s.reward;
            self.next_obs[i * n..(i + 1) * n].copy_from_slice(s.next_obs);
            self.terminated[i] = s.terminated as u8 as f32;
            self.truncated[i] = s.truncated as u8 as f32;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Appends `count` uniformly sampled transitions (with replacement) to `out`.
    pub fn sample_into(&self, count: usize, rng: &mut ChaCha8Rng, out: &mut Batch) -> Result<()> {
        if self.len == 0 {
            bail!("sampling from an empty replay buffer");
        }
        for _ in 0..count {
            let i = rng.random_range(0..self.len);
            self.push_row(i, out);
        }
        out.rows += count;
        Ok(())
    }

    /// Appends `draw.size` transitions of the buffer to `out` as a task's context: uniform over
    /// the whole buffer when `draw.episodes` is 0 (PEARL's, the same draws as
    /// [`ReplayBuffer::sample_into`]), else uniform over the union of `draw.episodes` of its
    /// episodes, chosen uniformly without replacement (all of them when it holds fewer).
    pub fn sample_context_into(
        &self,
        draw: ContextDraw,
        rng: &mut ChaCha8Rng,
        out: &mut Batch,
    ) -> Result<()> {
        if draw.episodes == 0 {
            return self.sample_into(draw.size, rng, out);
        }
        if self.len == 0 {
            bail!("sampling from an empty replay buffer");
        }
        let episodes = self.episodes();
        let chosen: Vec<&std::ops::Range<usize>> =
            rand::seq::index::sample(rng, episodes.len(), draw.episodes.min(episodes.len()))
                .into_iter()
                .map(|k| &episodes[k])
                .collect();
        let total: usize = chosen.iter().map(|e| e.len()).sum();
        for _ in 0..draw.size {
            let mut k = rng.random_range(0..total);
            for e in &chosen {
                if k < e.len() {
                    self.push_row(e.start + k, out);
                    break;
                }
                k -= e.len();
            }
        }
        out.rows += draw.size;
        Ok(())
    }

    /// The stored episodes as index ranges: each ends at a terminal or truncated transition,
    /// the newest at the newest transition. (A ring that has wrapped splits the episode that
    /// crosses the end of its storage in two; an encoder buffer, cleared at every collection,
    /// never wraps.)
    pub fn episodes(&self) -> Vec<std::ops::Range<usize>> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 0..self.len {
            if self.terminated[i] != 0.0 || self.truncated[i] != 0.0 || i + 1 == self.next {
                out.push(start..i + 1);
                start = i + 1;
            }
        }
        if start < self.len {
            out.push(start..self.len);
        }
        out
    }

    /// Appends stored transition `i` to `out`'s columns.
    #[inline]
    fn push_row(&self, i: usize, out: &mut Batch) {
        let (n, a) = (self.obs_dim, self.action_dim);
        out.obs.extend_from_slice(&self.obs[i * n..(i + 1) * n]);
        out.actions
            .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
        out.rewards.push(self.rewards[i]);
        out.next_obs
            .extend_from_slice(&self.next_obs[i * n..(i + 1) * n]);
        out.terminated.push(self.terminated[i]);
    }

    /// Every stored transition, oldest first.
    pub fn all(&self) -> Batch {
        let mut out = Batch::default();
        let start = if self.len < self.capacity {
            0
        } else {
            self.next
        };
        for k in 0..self.len {
            let i = (start + k) % self.len.max(1);
            self.push_row(i, &mut out);
        }
        out.rows = self.len;
        out
    }

    /// The stored columns with their names and widths (`None`: one scalar per transition), in
    /// the order checkpoints keep them.
    fn columns(&self) -> [(&'static str, Option<usize>, &Vec<f32>); 6] {
        let (n, a) = (Some(self.obs_dim), Some(self.action_dim));
        [
            ("obs", n, &self.obs),
            ("actions", a, &self.actions),
            ("rewards", None, &self.rewards),
            ("next_obs", n, &self.next_obs),
            ("terminated", None, &self.terminated),
            ("truncated", None, &self.truncated),
        ]
    }

    /// Stores the buffer's columns under `prefix` (for checkpoints).
    pub fn save_into(&self, prefix: &str, out: &mut HostTensors) {
        let rows = self.len;
        for (name, width, data) in self.columns() {
            let shape = width.map_or(vec![rows], |w| vec![rows, w]);
            out.insert_raw(&format!("{prefix}.{name}"), shape, data.clone());
        }
        out.insert_raw(&format!("{prefix}.cursor"), vec![1], vec![self.next as f32]);
    }

    /// Restores what [`ReplayBuffer::save_into`] stored.
    pub fn load_from(&mut self, prefix: &str, t: &HostTensors, origin: &str) -> Result<()> {
        let get = |name: &str| -> Result<&Vec<f32>> {
            let key = format!("{prefix}.{name}");
            t.get(&key)
                .map(|(_, d)| d)
                .ok_or_else(|| anyhow::anyhow!("{origin}: replay column `{key}` is missing"))
        };
        let rewards = get("rewards")?.clone();
        let rows = rewards.len();
        let (n, a) = (self.obs_dim, self.action_dim);
        let obs = get("obs")?.clone();
        let actions = get("actions")?.clone();
        let next_obs = get("next_obs")?.clone();
        let terminated = get("terminated")?.clone();
        let truncated = get("truncated")?.clone();
        if obs.len() != rows * n || next_obs.len() != rows * n || actions.len() != rows * a {
            bail!("{origin}: replay `{prefix}` has columns of inconsistent lengths");
        }
        if rows > self.capacity {
            bail!(
                "{origin}: replay `{prefix}` holds {rows} transitions, capacity is {}",
                self.capacity
            );
        }
        let cursor = get("cursor")?.first().copied().unwrap_or(0.0) as usize;
        *self = Self {
            obs_dim: n,
            action_dim: a,
            capacity: self.capacity,
            len: rows,
            next: cursor % self.capacity,
            obs,
            actions,
            rewards,
            next_obs,
            terminated,
            truncated,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn step(v: f32, term: bool) -> (Vec<f32>, Vec<f32>, Vec<f32>, bool) {
        (vec![v, v], vec![v], vec![v + 1.0, v + 1.0], term)
    }

    /// A buffer of episodes of lengths `lens`, each transition's reward its episode's index.
    fn episodes_of(lens: &[usize]) -> ReplayBuffer {
        let mut b = ReplayBuffer::new(2, 1, 100);
        for (e, &n) in lens.iter().enumerate() {
            for k in 0..n {
                let (o, a, nx, _) = step(k as f32, false);
                b.push(&Step {
                    obs: &o,
                    action: &a,
                    reward: e as f32,
                    next_obs: &nx,
                    terminated: k + 1 == n && e % 2 == 0,
                    truncated: k + 1 == n && e % 2 == 1,
                });
            }
        }
        b
    }

    #[test]
    fn episodes_end_at_terminals_and_truncations() {
        let b = episodes_of(&[3, 1, 4]);
        assert_eq!(b.episodes(), vec![0..3, 3..4, 4..8]);
        // A collection cut mid-episode leaves an open last episode.
        let mut c = episodes_of(&[2]);
        let (o, a, n, _) = step(9.0, false);
        c.push(&Step {
            obs: &o,
            action: &a,
            reward: 9.0,
            next_obs: &n,
            terminated: false,
            truncated: false,
        });
        assert_eq!(c.episodes(), vec![0..2, 2..3]);
    }

    #[test]
    fn a_context_of_k_episodes_comes_from_k_episodes_only() {
        let b = episodes_of(&[5, 5, 5, 5, 5, 5]);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut seen_sets = std::collections::BTreeSet::new();
        for _ in 0..50 {
            let mut out = Batch::default();
            let draw = ContextDraw {
                size: 40,
                episodes: 2,
            };
            b.sample_context_into(draw, &mut rng, &mut out).unwrap();
            assert_eq!(out.rows, 40);
            let set: std::collections::BTreeSet<u32> =
                out.rewards.iter().map(|&r| r as u32).collect();
            assert_eq!(set.len(), 2, "40 draws from two episodes of 5 cover both");
            seen_sets.insert(set.into_iter().collect::<Vec<_>>());
        }
        assert!(seen_sets.len() > 5, "the episodes are chosen at random");
        // Asking for more episodes than stored takes them all.
        let mut out = Batch::default();
        let draw = ContextDraw {
            size: 200,
            episodes: 9,
        };
        b.sample_context_into(draw, &mut rng, &mut out).unwrap();
        let set: std::collections::BTreeSet<u32> = out.rewards.iter().map(|&r| r as u32).collect();
        assert_eq!(set.len(), 6);
    }

    #[test]
    fn a_whole_buffer_context_draws_as_uniform_sampling_does() {
        let b = episodes_of(&[5, 7, 3]);
        let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(8), ChaCha8Rng::seed_from_u64(8));
        let (mut a, mut c) = (Batch::default(), Batch::default());
        b.sample_into(30, &mut r1, &mut a).unwrap();
        let whole = ContextDraw {
            size: 30,
            episodes: 0,
        };
        b.sample_context_into(whole, &mut r2, &mut c).unwrap();
        assert_eq!(a, c);
    }

    #[test]
    fn ring_overwrites_the_oldest_and_round_trips() {
        let mut b = ReplayBuffer::new(2, 1, 3);
        for k in 0..5 {
            let (o, a, n, t) = step(k as f32, k == 4);
            b.push(&Step {
                obs: &o,
                action: &a,
                reward: k as f32,
                next_obs: &n,
                terminated: t,
                truncated: false,
            });
        }
        assert_eq!(b.len(), 3);
        let all = b.all();
        assert_eq!(all.rewards, vec![2.0, 3.0, 4.0]);
        assert_eq!(all.terminated, vec![0.0, 0.0, 1.0]);
        let mut t = HostTensors::default();
        b.save_into("r", &mut t);
        let mut c = ReplayBuffer::new(2, 1, 3);
        c.load_from("r", &t, "test").unwrap();
        assert_eq!(b, c);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        c.sample_into(10, &mut rng, &mut batch).unwrap();
        assert_eq!(batch.rows, 10);
        assert!(batch.rewards.iter().all(|r| (2.0..=4.0).contains(r)));
        for (r, o) in batch.rewards.iter().zip(batch.obs.chunks(2)) {
            assert_eq!(o, [*r, *r]);
        }
    }
}
