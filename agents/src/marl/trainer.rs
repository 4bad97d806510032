//! The loop the episode-batch baselines share (PyMARL's `episode_runner` and `run.py` around a
//! learner): IQL/VDN/QMIX ([`super::q_learner`]), QTRAN ([`super::qtran`]), MAVEN
//! ([`super::maven`]) and Central-V, MAPPO and IPPO ([`super::central_v`]). Each of them is an
//! [`EpisodeBatch`]: what differs is only its loss ([`EpisodeBatch::train_batch`]), how it
//! picks the joint action ([`EpisodeBatch::act`]) and when its stored episodes make a batch;
//! the episode bookkeeping, the greedy evaluation copy, the progress and the checkpoint are
//! written once, here, as every such baseline's [`JointTrainer`].
//!
//! One step: the collector takes the joint observation; when it ends an episode, a training
//! trainer stores the episode and, once its batch is ready, takes one training step on it
//! (its loss must be finite); a greedy copy keeps nothing. Otherwise the trainer acts.

use std::path::Path;

use serde::Serialize;

use maal_shared::rundir::{save_checkpoint, RunDirError};
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Collector, Episode, EpisodeBuffer};
use super::{check_finite, evaluation_copy, JointTrainer, MarlError};

/// The accessors of [`EpisodeBatch`] for a trainer whose fields are named as the baselines
/// name them: `collector`, `greedy`, `train_steps`, `last_loss`, and `$episodes`, the field
/// holding its stored episodes.
macro_rules! episode_batch_fields {
    ($episodes:ident) => {
        fn collector(&mut self) -> &mut Collector {
            &mut self.collector
        }

        fn episodes(&mut self) -> &mut EpisodeBuffer {
            &mut self.$episodes
        }

        fn is_greedy(&self) -> bool {
            self.greedy
        }

        fn make_greedy(&mut self) {
            self.greedy = true;
        }

        fn progress(&self) -> (u64, Option<f64>) {
            (self.train_steps, self.last_loss)
        }

        fn set_last_loss(&mut self, loss: f64) {
            self.last_loss = Some(loss);
        }
    };
}
pub(crate) use episode_batch_fields;

/// An episode-batch baseline (see the module docs).
pub trait EpisodeBatch: Clone + Serialize + Send + 'static {
    /// The method's name in errors.
    fn method(&self) -> &'static str;
    fn collector(&mut self) -> &mut Collector;
    /// The stored episodes (the replay buffer, or the on-policy batch).
    fn episodes(&mut self) -> &mut EpisodeBuffer;
    /// Whether this is a greedy evaluation copy (acts without exploration, learns nothing).
    fn is_greedy(&self) -> bool;
    fn make_greedy(&mut self);
    /// Store a finished training episode; true when the stored episodes make a batch to train
    /// on.
    fn store(&mut self, episode: Episode) -> bool;
    /// One training step on the stored episodes; its loss (`train_steps` counted).
    fn train_batch(&mut self) -> f64;
    /// After a training step whose loss was finite (an on-policy batch is dropped here).
    fn trained(&mut self) {}
    /// Train steps taken and the last loss.
    fn progress(&self) -> (u64, Option<f64>);
    fn set_last_loss(&mut self, loss: f64);
    /// Every agent's action for the current step, recorded with the collector.
    fn act(&mut self, obs: &[Observation], actions: &mut [ActionData]);
}

impl<T: EpisodeBatch> JointTrainer for T {
    fn step(&mut self, obs: &[Observation], state: &[f32], actions: &mut [ActionData]) -> Result<(), MarlError> {
        if let Some(episode) = self.collector().observe(obs, state) {
            if self.is_greedy() {
                return Ok(());
            }
            if self.store(episode) {
                let loss = self.train_batch();
                check_finite(self.method(), EpisodeBatch::progress(self).0, loss)?;
                self.set_last_loss(loss);
                self.trained();
            }
            return Ok(());
        }
        self.act(obs, actions);
        Ok(())
    }

    fn progress(&self) -> (u64, Option<f64>) {
        EpisodeBatch::progress(self)
    }

    fn save(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, self)
    }

    fn evaluator(&mut self) -> Box<dyn JointTrainer> {
        Box::new(evaluation_copy(self, |t| t.episodes(), |t| t.make_greedy()))
    }
}
