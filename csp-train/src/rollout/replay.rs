//! Per-task replay buffers (PEARL keeps two per task: the RL buffer and the encoder buffer).
//!
//! A buffer is a ring of preallocated `f32` columns; terminal and truncated are stored apart
//! (only `terminated` stops bootstrapping; a horizon cut is not a terminal). Sampling is
//! uniform with replacement, as PEARL's `random_batch`, from the caller's seeded RNG.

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
