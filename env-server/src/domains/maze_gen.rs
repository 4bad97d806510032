//! Generated mazes (`maal maze generate`, issue 31; docs/maze.md, "Generated mazes"): corridors
//! carved as a random spanning tree over the odd squares (an iterative depth-first backtracker),
//! a share of the remaining inner walls between two corridors knocked through (the loops),
//! exits on the border where a corridor meets it, and the two starts in the interior. The text
//! is the ordinary maze format, a function of the parameters and the seed, and it is parsed by
//! [`Maze::parse`] before it is returned, so a generated maze is never one that `maal train
//! --maze` refuses.
//!
//! Every exit is a border square with one open neighbour and no exit beside it, so it is a dead
//! end and no route from a start to an exit crosses another exit; the corridors are connected,
//! so every exit is reachable from both starts.

use rand::seq::{IndexedRandom, SliceRandom};
use rand::Rng as _;

use maal_shared::seeding::{maze_rng, Rng};

use super::maze::Maze;

/// Exit letters in the order they are handed out (`F` is the follower's start, not an exit).
pub const EXIT_LETTERS: [char; 7] = ['A', 'B', 'C', 'D', 'E', 'G', 'H'];

/// The smallest and largest side (border walls included).
pub const MIN_SIDE: usize = 7;
pub const MAX_SIDE: usize = 99;

/// What `maal maze generate` was asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct MazeParams {
    /// Columns, border walls included.
    pub width: usize,
    /// Rows, border walls included.
    pub height: usize,
    /// Number of exits, 2 to 7 (the format's letters).
    pub exits: usize,
    /// The share of inner walls between two corridors that are opened, in [0, 1].
    pub loops: f64,
    pub seed: u64,
}

impl Default for MazeParams {
    fn default() -> Self {
        MazeParams { width: 11, height: 11, exits: 4, loops: 0.15, seed: 0 }
    }
}

/// Parameters that cannot make a maze, named by their flag.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    #[error("--{flag}: must be between {MIN_SIDE} and {MAX_SIDE} (border walls included), got {value}")]
    Side { flag: &'static str, value: usize },
    #[error("--exits: must be between 2 and 7 (the exit letters A-E, G, H), got {0}")]
    Exits(usize),
    #[error("--loops: must be a share between 0 and 1, got {0}")]
    Loops(f64),
    #[error(
        "--exits {wanted}: a {width} x {height} maze has room for {room} exits on its border (no two side by side); \
         ask for fewer exits or a larger maze"
    )]
    NoRoom { wanted: usize, width: usize, height: usize, room: usize },
    /// A bug, not bad input: the generator made text the parser refuses.
    #[error("the generated maze does not parse ({0}); this is a bug, please report it with the flags")]
    Invalid(String),
}

impl MazeParams {
    fn check(&self) -> Result<(), GenerateError> {
        for (flag, value) in [("width", self.width), ("height", self.height)] {
            if !(MIN_SIDE..=MAX_SIDE).contains(&value) {
                return Err(GenerateError::Side { flag, value });
            }
        }
        if !(2..=EXIT_LETTERS.len()).contains(&self.exits) {
            return Err(GenerateError::Exits(self.exits));
        }
        if !(0.0..=1.0).contains(&self.loops) {
            return Err(GenerateError::Loops(self.loops));
        }
        Ok(())
    }

    /// The command line that makes this maze again.
    pub fn command(&self) -> String {
        format!(
            "maal maze generate --width {} --height {} --exits {} --loops {} --seed {}",
            self.width, self.height, self.exits, self.loops, self.seed
        )
    }
}

/// The generated maze's text (comment header included) and the parsed maze.
pub fn generate(p: &MazeParams) -> Result<(String, Maze), GenerateError> {
    p.check()?;
    let (w, h) = (p.width, p.height);
    let mut rng = maze_rng(p.seed);
    let mut open = vec![false; w * h];
    let at = |r: usize, c: usize| r * w + c;
    // corridor squares: odd row and column inside the border; an even side leaves its last
    // inner row or column to the extension below
    let (rmax, cmax) = (h - 2, w - 2);
    carve_tree(&mut open, w, rmax, cmax, &mut rng);
    // an even side: open some squares of the last inner row/column next to a corridor, so the
    // far border gets exits too
    if cmax % 2 == 0 {
        for r in (1..=rmax).step_by(2) {
            if open[at(r, cmax - 1)] && rng.random_bool(0.5) {
                open[at(r, cmax)] = true;
            }
        }
    }
    if rmax % 2 == 0 {
        for c in (1..=cmax).step_by(2) {
            if open[at(rmax - 1, c)] && rng.random_bool(0.5) {
                open[at(rmax, c)] = true;
            }
        }
    }
    // loops: inner walls with a corridor on both sides of one axis
    for r in 1..=rmax {
        for c in 1..=cmax {
            if open[at(r, c)] {
                continue;
            }
            let across = (open[at(r, c - 1)] && open[at(r, c + 1)] && !open[at(r - 1, c)] && !open[at(r + 1, c)])
                || (open[at(r - 1, c)] && open[at(r + 1, c)] && !open[at(r, c - 1)] && !open[at(r, c + 1)]);
            if across && rng.random_bool(p.loops) {
                open[at(r, c)] = true;
            }
        }
    }
    let exits = place_exits(&open, p, &mut rng)?;
    let mut grid: Vec<Vec<char>> =
        (0..h).map(|r| (0..w).map(|c| if open[at(r, c)] { '.' } else { '#' }).collect()).collect();
    for (k, &(r, c)) in exits.iter().enumerate() {
        grid[r][c] = EXIT_LETTERS[k];
    }
    // the starts: interior corridor squares, at least 3 steps from every exit where the maze
    // has such squares (else any), the leader first
    let inner: Vec<(usize, usize)> =
        (1..=rmax).flat_map(|r| (1..=cmax).map(move |c| (r, c))).filter(|&(r, c)| open[at(r, c)]).collect();
    let far: Vec<(usize, usize)> = inner
        .iter()
        .copied()
        .filter(|&(r, c)| exits.iter().all(|&(er, ec)| er.abs_diff(r) + ec.abs_diff(c) >= 3))
        .collect();
    let pool = if far.len() >= 2 { far } else { inner };
    let mut picks = pool.choose_multiple(&mut rng, 2);
    let (leader, follower) = (*picks.next().expect("two squares"), *picks.next().expect("two squares"));
    grid[leader.0][leader.1] = 'L';
    grid[follower.0][follower.1] = 'F';
    let map: String = grid.iter().map(|row| row.iter().collect::<String>() + "\n").collect();
    let maze = Maze::parse(&map, "<generated maze>").map_err(|e| GenerateError::Invalid(e.to_string()))?;
    let mut text = format!("; {}\n", p.command());
    let steps = |cell: u32| -> String {
        (0..maze.n_exits())
            .map(|g| format!("{} {}", maze.exit_letters[g], maze.distance(g, cell)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    text += &format!("; steps to each exit from L: {}\n", steps(maze.leader_start));
    text += &format!("; steps to each exit from F: {}\n", steps(maze.follower_starts[0]));
    let team: Vec<String> =
        (0..maze.n_exits()).map(|g| format!("{} {}", maze.exit_letters[g], maze.oracle_steps(g))).collect();
    text += &format!("; the oracle team's steps (both agents on the exit): {}\n", team.join(", "));
    text += &map;
    Ok((text, maze))
}

/// A random spanning tree over the odd squares `(r, c)`, `1 <= r <= rmax`, `1 <= c <= cmax`:
/// the depth-first backtracker, with an explicit stack.
fn carve_tree(open: &mut [bool], w: usize, rmax: usize, cmax: usize, rng: &mut Rng) {
    let start = (2 * rng.random_range(0..rmax.div_ceil(2)) + 1, 2 * rng.random_range(0..cmax.div_ceil(2)) + 1);
    open[start.0 * w + start.1] = true;
    let mut stack = vec![start];
    while let Some(&(r, c)) = stack.last() {
        let mut next: Vec<(usize, usize)> = [(0isize, 2isize), (0, -2), (2, 0), (-2, 0)]
            .iter()
            .filter_map(|&(dr, dc)| {
                let (nr, nc) = (r as isize + dr, c as isize + dc);
                (nr >= 1 && nc >= 1 && nr as usize <= rmax && nc as usize <= cmax).then_some((nr as usize, nc as usize))
            })
            .filter(|&(nr, nc)| !open[nr * w + nc])
            .collect();
        if next.is_empty() {
            stack.pop();
            continue;
        }
        next.shuffle(rng);
        let (nr, nc) = next[0];
        open[((r + nr) / 2) * w + (c + nc) / 2] = true;
        open[nr * w + nc] = true;
        stack.push((nr, nc));
    }
}

/// `p.exits` border squares (corners excluded) whose inward neighbour is a corridor, no two
/// side by side along the border, drawn at random.
fn place_exits(open: &[bool], p: &MazeParams, rng: &mut Rng) -> Result<Vec<(usize, usize)>, GenerateError> {
    let (w, h) = (p.width, p.height);
    let mut candidates: Vec<(usize, usize)> = Vec::new();
    for c in 1..w - 1 {
        if open[w + c] {
            candidates.push((0, c));
        }
        if open[(h - 2) * w + c] {
            candidates.push((h - 1, c));
        }
    }
    for r in 1..h - 1 {
        if open[r * w + 1] {
            candidates.push((r, 0));
        }
        if open[r * w + w - 2] {
            candidates.push((r, w - 1));
        }
    }
    candidates.shuffle(rng);
    let mut chosen: Vec<(usize, usize)> = Vec::new();
    for &(r, c) in &candidates {
        if chosen.iter().all(|&(cr, cc)| cr.abs_diff(r) + cc.abs_diff(c) > 1) {
            chosen.push((r, c));
            if chosen.len() == p.exits {
                // letters in reading order, so the map reads A, B, ... from the top
                chosen.sort();
                return Ok(chosen);
            }
        }
    }
    Err(GenerateError::NoRoom { wanted: p.exits, width: w, height: h, room: chosen.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_generated_maze_parses_with_its_exits_reachable_and_is_a_function_of_its_seed() {
        for (width, height, exits) in [(7, 7, 3), (11, 21, 6), (9, 20, 5), (8, 13, 4), (21, 11, 7), (7, 8, 2)] {
            for seed in 0..25 {
                let p = MazeParams { width, height, exits, loops: 0.15, seed };
                let (text, maze) = generate(&p).unwrap_or_else(|e| panic!("{p:?}: {e}"));
                assert_eq!((maze.cols, maze.rows), (width, height), "{p:?}");
                assert_eq!(maze.n_exits(), exits, "{p:?}");
                for g in 0..exits {
                    assert!(maze.distance(g, maze.leader_start) >= 1, "{p:?}");
                    assert!(maze.distance(g, maze.follower_starts[0]) < u32::MAX, "{p:?}");
                }
                assert_ne!(maze.leader_start, maze.follower_starts[0]);
                assert_eq!(generate(&p).unwrap().0, text, "{p:?} twice");
                // the text as a file reads back to the same maze
                assert_eq!(Maze::parse(&text, "again").unwrap().exit_cells, maze.exit_cells);
            }
        }
        let a = generate(&MazeParams { seed: 1, ..Default::default() }).unwrap().0;
        let b = generate(&MazeParams { seed: 2, ..Default::default() }).unwrap().0;
        assert_ne!(a, b, "two seeds, one maze");
    }

    #[test]
    fn loops_open_walls_and_zero_loops_leave_a_tree() {
        // a tree on the odd squares of an odd-sided maze: corridor squares = 2 * nodes - 1
        let p = MazeParams { width: 15, height: 11, exits: 3, loops: 0.0, seed: 4 };
        let (_, tree) = generate(&p).unwrap();
        let nodes = 7 * 5;
        assert_eq!(tree.n_cells() - 3, 2 * nodes - 1, "exits aside, a spanning tree");
        let (_, looped) = generate(&MazeParams { loops: 1.0, ..p }).unwrap();
        assert!(looped.n_cells() > tree.n_cells() + 10, "{} against {}", looped.n_cells(), tree.n_cells());
    }

    #[test]
    fn bad_parameters_are_refused_by_flag() {
        let bad = |p: MazeParams| generate(&p).unwrap_err().to_string();
        assert!(bad(MazeParams { width: 5, ..Default::default() }).starts_with("--width: must be between 7 and 99"));
        assert!(bad(MazeParams { height: 100, ..Default::default() }).starts_with("--height:"));
        assert!(bad(MazeParams { exits: 1, ..Default::default() }).starts_with("--exits: must be between 2 and 7"));
        assert!(bad(MazeParams { exits: 8, ..Default::default() }).starts_with("--exits:"));
        assert!(bad(MazeParams { loops: 1.5, ..Default::default() }).starts_with("--loops:"));
        assert!(bad(MazeParams { loops: f64::NAN, ..Default::default() }).starts_with("--loops:"));
        // a 7 x 7 whose only corridor is the middle column: two border squares meet it
        let mut open = vec![false; 49];
        for r in 1..6 {
            open[r * 7 + 3] = true;
        }
        let p = MazeParams { width: 7, height: 7, exits: 2, ..Default::default() };
        assert_eq!(place_exits(&open, &p, &mut maze_rng(0)).unwrap(), vec![(0, 3), (6, 3)]);
        let e = place_exits(&open, &MazeParams { exits: 3, ..p }, &mut maze_rng(0)).unwrap_err();
        assert_eq!(e, GenerateError::NoRoom { wanted: 3, width: 7, height: 7, room: 2 });
        assert!(e.to_string().starts_with("--exits 3: a 7 x 7 maze has room for 2 exits"), "{e}");
    }
}
