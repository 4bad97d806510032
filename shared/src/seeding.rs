//! Seeded generators: a run is a function of its config and seed.
//!
//! Each agent draws from its own generator seeded from (run seed, agent id), the environment from
//! (run seed, "env"); with the lockstep order this makes a multi-process run equal to the
//! in-process run of the same config, episode for episode. Generators are serialisable and
//! travel in checkpoints.

use rand::SeedableRng;

/// The generator every component uses.
pub type Rng = rand_pcg::Pcg64Mcg;

/// Stream id of the environment's generator ("env" in ASCII, with the top bit set so it can
/// never collide with an agent id).
const ENV_STREAM: u64 = (1 << 63) | 0x656e76;

/// Stream id of a centralized trainer's generator ("joint"), top bit set like the env's.
const TRAINER_STREAM: u64 = (1 << 63) | 0x6a6f696e74;

/// Stream id of the evaluation environment's generator ("eval"), top bit set like the env's.
const EVAL_STREAM: u64 = (1 << 63) | 0x6576616c;

/// Stream id of the maze generator's generator ("maze"), top bit set like the env's.
const MAZE_STREAM: u64 = (1 << 63) | 0x6d617a65;

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn stream_rng(run_seed: u64, stream: u64) -> Rng {
    Rng::seed_from_u64(splitmix64(splitmix64(run_seed) ^ splitmix64(stream)))
}

/// Agent `id`'s generator.
pub fn agent_rng(run_seed: u64, id: usize) -> Rng {
    stream_rng(run_seed, id as u64)
}

/// The environment's generator.
pub fn env_rng(run_seed: u64) -> Rng {
    stream_rng(run_seed, ENV_STREAM)
}

/// The generator of a centralized-training baseline (one trainer for every agent).
pub fn trainer_rng(run_seed: u64) -> Rng {
    stream_rng(run_seed, TRAINER_STREAM)
}

/// The generator of `maal maze generate --seed S`.
pub fn maze_rng(seed: u64) -> Rng {
    stream_rng(seed, MAZE_STREAM)
}

/// The generator of the greedy evaluation block run after `after` training episodes: the
/// environment's (`agent = None`) or agent `id`'s. Apart from every training stream, so turning
/// evaluation on changes no training episode.
pub fn eval_rng(run_seed: u64, after: u64, agent: Option<usize>) -> Rng {
    let who = agent.map_or(EVAL_STREAM, |id| EVAL_STREAM ^ splitmix64(id as u64 + 1));
    stream_rng(run_seed, splitmix64(who) ^ after)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = agent_rng(7, 0).random();
        assert_eq!(a, agent_rng(7, 0).random::<u64>());
        assert_ne!(a, agent_rng(7, 1).random::<u64>());
        assert_ne!(a, env_rng(7).random::<u64>());
        assert_ne!(a, agent_rng(8, 0).random::<u64>());
        let e: u64 = eval_rng(7, 100, None).random();
        assert_eq!(e, eval_rng(7, 100, None).random::<u64>());
        assert_ne!(e, eval_rng(7, 200, None).random::<u64>());
        assert_ne!(e, eval_rng(7, 100, Some(0)).random::<u64>());
        assert_ne!(eval_rng(7, 100, Some(0)).random::<u64>(), eval_rng(7, 100, Some(1)).random::<u64>());
        assert_ne!(e, env_rng(7).random::<u64>());
    }
}
