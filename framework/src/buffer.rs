//! Uniform replay of fixed capacity: a flat structure-of-arrays ring buffer of
//! `(s, a_b, u, r_1..r_K, s', a_b', terminated)`.

use crate::checkpoint::{Checkpoint, CheckpointError};
use rand::Rng;

/// Errors of the replay buffer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BufferError {
    /// A field of a transition has the wrong length.
    #[error("transition field `{field}` has length {got}, expected {expected}")]
    Dimension {
        /// Field name.
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Capacity or a dimension is zero.
    #[error("invalid buffer layout: {0}")]
    Layout(&'static str),
    /// Sampling from an empty buffer or with a zero batch size.
    #[error("cannot sample {batch} transitions from a buffer holding {len}")]
    Empty {
        /// Requested batch size.
        batch: usize,
        /// Stored transitions.
        len: usize,
    },
    /// A NaN or infinity in a transition.
    #[error("non-finite value in transition field `{0}`")]
    NonFinite(&'static str),
}

/// One transition, borrowed. `u` is the actor's residual action, not the clipped
/// executed action.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// `s`.
    pub obs: &'a [f32],
    /// What the networks see of `a_b = π_b(s)`: its
    /// [`BaseView`](crate::residual::BaseView) (the trainer stores the view, so a batch's
    /// input is the networks' input as it is).
    pub base: &'a [f32],
    /// `u ∈ (−1, 1)^m`.
    pub u: &'a [f32],
    /// `(r_1, …, r_K)`.
    pub reward: &'a [f32],
    /// `s'` (ignored when the buffer does not keep next states).
    pub next_obs: &'a [f32],
    /// The view of `a_b' = π_b(s')` (ignored when the buffer does not keep next states).
    pub next_base: &'a [f32],
    /// Whether `s'` is terminal (no bootstrapping).
    pub terminated: bool,
}

/// A sampled mini-batch, row-major. `input = (s, a_b)` rows of length `n + m`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Number of rows `B`.
    pub len: usize,
    /// `(s, a_b)`, `B × (n + m)`.
    pub input: Vec<f32>,
    /// `u`, `B × m`.
    pub u: Vec<f32>,
    /// Reward components, `B × K`.
    pub reward: Vec<f32>,
    /// `(s', a_b')`, `B × (n + m)`; empty when next states are not kept.
    pub next_input: Vec<f32>,
    /// `1 − terminated`, length `B`.
    pub not_done: Vec<f32>,
}

/// A ring buffer of fixed capacity; once full, the oldest transition is overwritten.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    reward_dim: usize,
    keep_next: bool,
    len: usize,
    head: usize,
    obs: Vec<f32>,
    base: Vec<f32>,
    u: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    next_base: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// Allocates a buffer for `capacity` transitions with observation length `n`,
    /// action length `m` and `K` reward components; `keep_next` stores `(s', a_b')`
    /// (needed for `γ > 0`).
    pub fn new(
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        reward_dim: usize,
        keep_next: bool,
    ) -> Result<Self, BufferError> {
        if capacity == 0 || obs_dim == 0 || act_dim == 0 || reward_dim == 0 {
            return Err(BufferError::Layout(
                "capacity and dimensions must be positive",
            ));
        }
        let nx = if keep_next { capacity } else { 0 };
        Ok(Self {
            capacity,
            obs_dim,
            act_dim,
            reward_dim,
            keep_next,
            len: 0,
            head: 0,
            obs: vec![0.0; capacity * obs_dim],
            base: vec![0.0; capacity * act_dim],
            u: vec![0.0; capacity * act_dim],
            reward: vec![0.0; capacity * reward_dim],
            next_obs: vec![0.0; nx * obs_dim],
            next_base: vec![0.0; nx * act_dim],
            terminated: vec![0.0; capacity],
        })
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Whether `(s', a_b')` are stored.
    pub fn keeps_next(&self) -> bool {
        self.keep_next
    }

    /// Appends a transition, overwriting the oldest when full.
    pub fn push(&mut self, t: Transition<'_>) -> Result<(), BufferError> {
        let (n, m, k) = (self.obs_dim, self.act_dim, self.reward_dim);
        let mut fields = vec![
            ("obs", t.obs, n),
            ("base", t.base, m),
            ("u", t.u, m),
            ("reward", t.reward, k),
        ];
        if self.keep_next {
            fields.push(("next_obs", t.next_obs, n));
            fields.push(("next_base", t.next_base, m));
        }
        for (field, v, expected) in fields {
            if v.len() != expected {
                return Err(BufferError::Dimension {
                    field,
                    expected,
                    got: v.len(),
                });
            }
            if !v.iter().all(|x| x.is_finite()) {
                return Err(BufferError::NonFinite(field));
            }
        }
        let i = self.head;
        self.obs[i * n..(i + 1) * n].copy_from_slice(t.obs);
        self.base[i * m..(i + 1) * m].copy_from_slice(t.base);
        self.u[i * m..(i + 1) * m].copy_from_slice(t.u);
        self.reward[i * k..(i + 1) * k].copy_from_slice(t.reward);
        if self.keep_next {
            self.next_obs[i * n..(i + 1) * n].copy_from_slice(t.next_obs);
            self.next_base[i * m..(i + 1) * m].copy_from_slice(t.next_base);
        }
        self.terminated[i] = if t.terminated { 1.0 } else { 0.0 };
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// The `i`-th stored transition in storage order (for inspection and tests).
    pub fn get(&self, i: usize) -> Option<Transition<'_>> {
        if i >= self.len {
            return None;
        }
        let (n, m, k) = (self.obs_dim, self.act_dim, self.reward_dim);
        let (no, nb): (&[f32], &[f32]) = if self.keep_next {
            (
                &self.next_obs[i * n..(i + 1) * n],
                &self.next_base[i * m..(i + 1) * m],
            )
        } else {
            (&[], &[])
        };
        Some(Transition {
            obs: &self.obs[i * n..(i + 1) * n],
            base: &self.base[i * m..(i + 1) * m],
            u: &self.u[i * m..(i + 1) * m],
            reward: &self.reward[i * k..(i + 1) * k],
            next_obs: no,
            next_base: nb,
            terminated: self.terminated[i] != 0.0,
        })
    }

    /// Writes the stored transitions and the ring position under `prefix` (only the
    /// filled rows: a checkpoint early in training stays small).
    pub fn save_state(&self, prefix: &str, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        let layout = (
            self.capacity,
            self.obs_dim,
            self.act_dim,
            self.reward_dim,
            self.keep_next,
        );
        ckpt.set_meta(&format!("{prefix}.layout"), &layout)?;
        ckpt.set_meta(&format!("{prefix}.len_head"), &(self.len, self.head))?;
        let rows = self.len;
        let nx = if self.keep_next { rows } else { 0 };
        for (name, data, width, n) in self.fields() {
            let n = if n == 1 { rows } else { nx };
            ckpt.push(
                format!("{prefix}.{name}"),
                vec![n, width],
                data[..n * width].to_vec(),
            );
        }
        Ok(())
    }

    /// Restores transitions written by [`Self::save_state`] into a buffer of the same
    /// layout. On error the buffer is unchanged.
    pub fn load_state(&mut self, prefix: &str, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
        let layout: (usize, usize, usize, usize, bool) = ckpt.meta(&format!("{prefix}.layout"))?;
        let mine = (
            self.capacity,
            self.obs_dim,
            self.act_dim,
            self.reward_dim,
            self.keep_next,
        );
        if layout != mine {
            return Err(CheckpointError::Invalid {
                name: format!("{prefix}.layout"),
                reason: format!(
                    "(capacity, obs, act, reward, keep_next) = {layout:?}, this buffer has {mine:?}"
                ),
            });
        }
        let (len, head): (usize, usize) = ckpt.meta(&format!("{prefix}.len_head"))?;
        if len > self.capacity || head >= self.capacity || (len < self.capacity && head != len) {
            return Err(CheckpointError::Invalid {
                name: format!("{prefix}.len_head"),
                reason: format!("len {len}, head {head} for capacity {}", self.capacity),
            });
        }
        let nx = if self.keep_next { len } else { 0 };
        let mut loaded = Vec::new();
        for (name, _, width, n) in self.fields() {
            let n = if n == 1 { len } else { nx };
            let t = ckpt.tensor(&format!("{prefix}.{name}"), n * width)?;
            if !t.data.iter().all(|x| x.is_finite()) {
                return Err(CheckpointError::Invalid {
                    name: format!("{prefix}.{name}"),
                    reason: "non-finite value".into(),
                });
            }
            loaded.push(t.data.clone());
        }
        let mut it = loaded.into_iter();
        for dst in [
            &mut self.obs,
            &mut self.base,
            &mut self.u,
            &mut self.reward,
            &mut self.next_obs,
            &mut self.next_base,
            &mut self.terminated,
        ] {
            let src = it.next().unwrap_or_default();
            dst[..src.len()].copy_from_slice(&src);
        }
        (self.len, self.head) = (len, head);
        Ok(())
    }

    /// `(name, storage, row width, rows kind)` of every stored field, in a fixed order;
    /// rows kind `1` = one row per transition, `2` = only when next states are kept.
    fn fields(&self) -> [(&'static str, &[f32], usize, u8); 7] {
        let (n, m, k) = (self.obs_dim, self.act_dim, self.reward_dim);
        [
            ("obs", &self.obs, n, 1),
            ("base", &self.base, m, 1),
            ("u", &self.u, m, 1),
            ("reward", &self.reward, k, 1),
            ("next_obs", &self.next_obs, n, 2),
            ("next_base", &self.next_base, m, 2),
            ("terminated", &self.terminated, 1, 1),
        ]
    }

    /// Samples `batch` transitions uniformly with replacement into `out` (buffers reused).
    pub fn sample_into(
        &self,
        batch: usize,
        rng: &mut (impl Rng + ?Sized),
        out: &mut Batch,
    ) -> Result<(), BufferError> {
        if self.len == 0 || batch == 0 {
            return Err(BufferError::Empty {
                batch,
                len: self.len,
            });
        }
        let (n, m, k) = (self.obs_dim, self.act_dim, self.reward_dim);
        out.len = batch;
        out.input.clear();
        out.u.clear();
        out.reward.clear();
        out.next_input.clear();
        out.not_done.clear();
        for _ in 0..batch {
            let i = rng.gen_range(0..self.len);
            out.input.extend_from_slice(&self.obs[i * n..(i + 1) * n]);
            out.input.extend_from_slice(&self.base[i * m..(i + 1) * m]);
            out.u.extend_from_slice(&self.u[i * m..(i + 1) * m]);
            out.reward
                .extend_from_slice(&self.reward[i * k..(i + 1) * k]);
            if self.keep_next {
                out.next_input
                    .extend_from_slice(&self.next_obs[i * n..(i + 1) * n]);
                out.next_input
                    .extend_from_slice(&self.next_base[i * m..(i + 1) * m]);
            }
            out.not_done.push(1.0 - self.terminated[i]);
        }
        Ok(())
    }
}
