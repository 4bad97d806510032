//! The Lead-Follow Maze's map: the ASCII format, its parser, and breadth-first distances.
//!
//! Format: `#` wall, `.` floor, `A`..`H` exits (each letter at most once; `F` is the follower
//! start, not an exit, so a maze has 2 to 7 exits), `L` the
//! leader's start (exactly one), `F` a follower's start (one or more), lines starting with `;`
//! are comments; every map row has the same width. Every exit must be reachable from every
//! start without crossing another exit (stepping on another exit ends an episode in failure).

use std::collections::VecDeque;
use std::path::Path;

use maal_shared::wire::MAX_AGENTS;

/// The maze of the paper, embedded in the binary (also shipped as `env-server/mazes/default.maze`).
pub const DEFAULT_MAZE: &str = include_str!("../../mazes/default.maze");

/// Action indices: up, down, left, right, stay.
pub const ACTIONS: [&str; 5] = ["up", "down", "left", "right", "stay"];
pub const STAY: usize = 4;
const DELTAS: [(i32, i32); 5] = [(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)];

/// Distance marking "unreachable".
pub const UNREACHABLE: u32 = u32::MAX;

/// See [`Maze::first_move_bound`].
#[derive(Debug, Clone, PartialEq)]
pub struct FirstMoveBound {
    /// Each follower's first move (an index into [`ACTIONS`]).
    pub moves: Vec<usize>,
    /// The team's completion time for each goal.
    pub steps: Vec<u32>,
    /// The mean over the goals of `steps` over the oracle team's.
    pub gap: f64,
}

/// A parse error, with the place it was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}:{line}:{column}: {message}")]
pub struct MazeError {
    pub source_name: String,
    /// 1-based line in the file (0 when the error concerns the whole file).
    pub line: usize,
    /// 1-based column (0 when the error concerns a whole line or the file).
    pub column: usize,
    pub message: String,
}

/// A parsed maze. Cells are addressed by a dense index over the non-wall squares.
#[derive(Debug, Clone, PartialEq)]
pub struct Maze {
    pub rows: usize,
    pub cols: usize,
    walls: Vec<bool>,
    /// (row, col) of every non-wall cell, by cell index.
    positions: Vec<(usize, usize)>,
    /// Cell index of every square (`u32::MAX` for walls).
    index: Vec<u32>,
    /// Exit letters in alphabetical order; goal `g` is `exits[g]`.
    pub exit_letters: Vec<char>,
    /// Cell of every exit, by goal.
    pub exit_cells: Vec<u32>,
    pub leader_start: u32,
    pub follower_starts: Vec<u32>,
    /// `next[cell * 5 + a]`: the cell after action `a` (a move into a wall stays).
    next: Vec<u32>,
    /// `dist[goal][cell]`: steps from `cell` to exit `goal` without crossing another exit.
    dist: Vec<Vec<u32>>,
}

impl Maze {
    /// The embedded default maze.
    pub fn default_maze() -> Maze {
        Maze::parse(DEFAULT_MAZE, "<default maze>").expect("the default maze parses")
    }

    /// Read a maze file; errors name the file.
    pub fn from_file(path: &Path) -> Result<Maze, MazeError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| MazeError {
            source_name: name.clone(),
            line: 0,
            column: 0,
            message: format!("cannot read maze file: {e}"),
        })?;
        Maze::parse(&text, &name)
    }

    /// Parse maze text; `source_name` is used in error messages.
    pub fn parse(text: &str, source_name: &str) -> Result<Maze, MazeError> {
        let err = |line, column, message: String| MazeError { source_name: source_name.into(), line, column, message };
        let mut grid: Vec<(usize, Vec<char>)> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim_end_matches('\r');
            if line.starts_with(';') || (line.trim().is_empty() && grid.is_empty()) {
                continue;
            }
            if line.trim().is_empty() {
                // trailing blank lines end the map; blank lines inside it are an error
                grid.push((i + 1, Vec::new()));
                continue;
            }
            grid.push((i + 1, line.chars().collect()));
        }
        while grid.last().is_some_and(|(_, r)| r.is_empty()) {
            grid.pop();
        }
        if grid.is_empty() {
            return Err(err(0, 0, "empty maze: no map rows (only comments or blank lines)".into()));
        }
        let cols = grid[0].1.len();
        for (line, row) in &grid {
            if row.is_empty() {
                return Err(err(*line, 0, "blank line inside the map".into()));
            }
            if row.len() != cols {
                return Err(err(
                    *line,
                    row.len().min(cols) + 1,
                    format!("ragged row: {} columns, the first row has {cols}", row.len()),
                ));
            }
        }
        let rows = grid.len();
        let mut walls = vec![true; rows * cols];
        let mut exits: Vec<(char, usize, usize, usize)> = Vec::new(); // letter, r, c, line
        let mut leader: Option<(usize, usize)> = None;
        let mut followers = Vec::new();
        for (r, (line, row)) in grid.iter().enumerate() {
            for (c, &ch) in row.iter().enumerate() {
                match ch {
                    '#' => continue,
                    '.' => {}
                    'F' => followers.push((r, c)),
                    'A'..='H' => {
                        if let Some(&(_, _, _, l0)) = exits.iter().find(|e| e.0 == ch) {
                            return Err(err(*line, c + 1, format!("exit {ch} appears twice (first on line {l0})")));
                        }
                        exits.push((ch, r, c, *line));
                    }
                    'L' => {
                        if leader.is_some() {
                            return Err(err(
                                *line,
                                c + 1,
                                "a second leader start 'L': the maze has exactly one leader".into(),
                            ));
                        }
                        leader = Some((r, c));
                    }
                    other => {
                        return Err(err(*line, c + 1, format!("unknown character {other:?}: expected '#', '.', an exit 'A'..'H' (not 'F'), 'L' or 'F'")));
                    }
                }
                walls[r * cols + c] = false;
            }
        }
        let Some(leader) = leader else {
            return Err(err(0, 0, "no leader start 'L'".into()));
        };
        if exits.len() < 2 {
            return Err(err(0, 0, format!("{} exit(s): a maze needs at least two exits 'A'..'H'", exits.len())));
        }
        if followers.is_empty() {
            return Err(err(0, 0, "no follower start 'F'".into()));
        }
        if followers.len() + 1 > MAX_AGENTS {
            return Err(err(0, 0, format!("{} followers: at most {} agents in all", followers.len(), MAX_AGENTS)));
        }
        exits.sort_by_key(|e| e.0);

        let mut index = vec![u32::MAX; rows * cols];
        let mut positions = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                if !walls[r * cols + c] {
                    index[r * cols + c] = positions.len() as u32;
                    positions.push((r, c));
                }
            }
        }
        let mut next = Vec::with_capacity(positions.len() * 5);
        for &(r, c) in &positions {
            for (dr, dc) in DELTAS {
                let (nr, nc) = (r as i32 + dr, c as i32 + dc);
                let inside = nr >= 0 && nc >= 0 && (nr as usize) < rows && (nc as usize) < cols;
                let target = if inside && !walls[nr as usize * cols + nc as usize] {
                    index[nr as usize * cols + nc as usize]
                } else {
                    index[r * cols + c]
                };
                next.push(target);
            }
        }
        let idx = index.clone();
        let cell = |(r, c): (usize, usize)| idx[r * cols + c];
        let mut maze = Maze {
            rows,
            cols,
            walls,
            exit_letters: exits.iter().map(|e| e.0).collect(),
            exit_cells: exits.iter().map(|e| cell((e.1, e.2))).collect(),
            leader_start: cell(leader),
            follower_starts: followers.iter().map(|&p| cell(p)).collect(),
            positions,
            index,
            next,
            dist: Vec::new(),
        };
        maze.dist = (0..maze.exit_cells.len()).map(|g| maze.bfs(g)).collect();

        let line_of = |r: usize| grid[r].0;
        let starts =
            std::iter::once(("leader start L", leader)).chain(followers.iter().map(|&p| ("follower start F", p)));
        for (what, (r, c)) in starts {
            for (g, e) in exits.iter().enumerate() {
                if maze.dist[g][cell((r, c)) as usize] == UNREACHABLE {
                    return Err(err(
                        line_of(e.1),
                        e.2 + 1,
                        format!("exit {} cannot be reached from the {what} at line {}, column {} (without crossing another exit)", e.0, line_of(r), c + 1),
                    ));
                }
            }
        }
        Ok(maze)
    }

    /// Breadth-first distances to exit `goal`; other exits are absorbing, so no path crosses them.
    fn bfs(&self, goal: usize) -> Vec<u32> {
        let n = self.positions.len();
        let mut dist = vec![UNREACHABLE; n];
        let target = self.exit_cells[goal] as usize;
        dist[target] = 0;
        let mut queue = VecDeque::from([target]);
        while let Some(c) = queue.pop_front() {
            // moves are symmetric, so the neighbours of `c` are the cells that reach it
            for a in 0..4 {
                let nb = self.next[c * 5 + a] as usize;
                if dist[nb] == UNREACHABLE && self.exit_of(nb as u32).is_none() {
                    dist[nb] = dist[c] + 1;
                    queue.push_back(nb);
                }
            }
        }
        dist
    }

    pub fn n_cells(&self) -> usize {
        self.positions.len()
    }

    pub fn n_exits(&self) -> usize {
        self.exit_cells.len()
    }

    /// The cell after action `a` from `cell`.
    #[inline]
    pub fn step(&self, cell: u32, a: usize) -> u32 {
        self.next[cell as usize * 5 + a]
    }

    /// The exit (goal index) at `cell`, if any.
    #[inline]
    pub fn exit_of(&self, cell: u32) -> Option<usize> {
        self.exit_cells.iter().position(|&e| e == cell)
    }

    /// Steps from `cell` to exit `goal` (`UNREACHABLE` if none).
    #[inline]
    pub fn distance(&self, goal: usize, cell: u32) -> u32 {
        self.dist[goal][cell as usize]
    }

    pub fn position(&self, cell: u32) -> (usize, usize) {
        self.positions[cell as usize]
    }

    pub fn cell_at(&self, row: usize, col: usize) -> Option<u32> {
        let i = self.index[row * self.cols + col];
        (i != u32::MAX).then_some(i)
    }

    pub fn is_wall(&self, row: usize, col: usize) -> bool {
        self.walls[row * self.cols + col]
    }

    /// Replace the followers by `k` followers on the first follower start.
    pub fn with_followers(mut self, k: usize) -> Maze {
        let start = self.follower_starts[0];
        self.follower_starts = vec![start; k];
        self
    }

    /// The oracle team's completion time for `goal`: every agent walks its shortest route.
    pub fn oracle_steps(&self, goal: usize) -> u32 {
        std::iter::once(self.leader_start)
            .chain(self.follower_starts.iter().copied())
            .map(|c| self.distance(goal, c))
            .max()
            .unwrap_or(0)
    }

    /// A lower bound on the mean oracle gap of any team that reaches every goal, when the
    /// followers, unlike the oracle's, do not know the goal before their first move: every
    /// follower makes one move (the same for every goal, since nothing has told it the goal
    /// yet), learns the goal from the leader's first move at the earliest, and then walks its
    /// shortest route; the leader walks its own. The first moves are the ones with the least
    /// mean oracle gap (team steps over the oracle's, the gap `eval.csv` reports). Followers
    /// on one start share their move: the team waits for its slowest member, so a second move
    /// from the same cell never lowers the bound. A leader whose first moves are shared by
    /// several goals may tell its goal later, so the best a team can do may be slower still.
    /// (A team that fails a goal has no gap on it, and can report less.)
    pub fn first_move_bound(&self) -> FirstMoveBound {
        let goals = self.n_exits();
        let mut starts: Vec<u32> = self.follower_starts.clone();
        starts.sort_unstable();
        starts.dedup();
        let mut best: Option<FirstMoveBound> = None;
        // every combination of the starts' first moves, as a base-5 number (at most 5^7 with
        // the 7 followers a run can have); digit 0 is `stay`, so that a tie (a move into a
        // wall) keeps the plainer move
        let combos = 5usize.pow(starts.len() as u32);
        for code in 0..combos {
            let per_start: Vec<usize> =
                (0..starts.len()).map(|i| ((code / 5usize.pow(i as u32)) % 5 + STAY) % 5).collect();
            let steps: Vec<u32> = (0..goals)
                .map(|g| {
                    starts.iter().zip(&per_start).fold(self.distance(g, self.leader_start), |t, (&c, &a)| {
                        match self.distance(g, self.step(c, a)) {
                            UNREACHABLE => UNREACHABLE,
                            d => t.max(d + 1),
                        }
                    })
                })
                .collect();
            if steps.contains(&UNREACHABLE) {
                continue;
            }
            let gap = (0..goals).map(|g| steps[g] as f64 / self.oracle_steps(g) as f64).sum::<f64>() / goals as f64;
            if best.as_ref().is_none_or(|b| gap < b.gap) {
                let moves =
                    self.follower_starts.iter().map(|c| per_start[starts.binary_search(c).expect("a start")]).collect();
                best = Some(FirstMoveBound { moves, steps, gap });
            }
        }
        // staying put is always possible, so some combination is feasible
        best.expect("the followers can stay")
    }

    /// The oracle team's score for `goal` under `rules`: every agent walks its shortest route
    /// and pays for its own moves, and the team succeeds (the mean return per agent).
    pub fn oracle_score(&self, goal: usize, rules: &maal_shared::config::MazeRules) -> f64 {
        let starts: Vec<u32> = std::iter::once(self.leader_start).chain(self.follower_starts.iter().copied()).collect();
        let moves: u32 = starts.iter().map(|&c| self.distance(goal, c)).sum();
        rules.success_reward + rules.move_cost * moves as f64 / starts.len() as f64
    }

    /// The map as text, with `marks` drawn over it (later marks win).
    pub fn render(&self, marks: &[(u32, char)]) -> String {
        let mut out = String::with_capacity((self.cols + 1) * self.rows);
        let mut chars: Vec<char> = (0..self.rows * self.cols).map(|i| if self.walls[i] { '#' } else { '.' }).collect();
        for (g, &c) in self.exit_cells.iter().enumerate() {
            let (r, col) = self.position(c);
            chars[r * self.cols + col] = self.exit_letters[g];
        }
        for &(c, ch) in marks {
            let (r, col) = self.position(c);
            chars[r * self.cols + col] = ch;
        }
        for r in 0..self.rows {
            out.extend(&chars[r * self.cols..(r + 1) * self.cols]);
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_err(text: &str) -> MazeError {
        Maze::parse(text, "m.maze").unwrap_err()
    }

    #[test]
    fn default_maze_shape_and_distances() {
        let m = Maze::default_maze();
        assert_eq!((m.rows, m.cols), (10, 16));
        assert_eq!(m.exit_letters, vec!['A', 'B', 'C', 'D']);
        assert_eq!(m.follower_starts.len(), 1);
        let l = m.leader_start;
        assert_eq!(m.position(l), (5, 8));
        // the shortest routes to B (11 steps) and C (10) share the middle corridor
        assert_eq!((m.distance(1, l), m.distance(2, l)), (11, 10));
        assert_eq!(m.distance(0, l), 12);
        // the follower's routes: F (5,1) -> A (0,1) is 5 steps, -> B is 5 + 13 + ... via the top row
        let f = m.follower_starts[0];
        assert_eq!(m.distance(0, f), 5);
        assert_eq!(m.distance(3, f), 4);
        assert_eq!(m.distance(1, f), 4 + 13 + 1);
        assert_eq!(m.distance(2, f), 3 + 13 + 1);
        assert_eq!(m.oracle_steps(1), 18);
        // each agent pays -0.01 per move of its own route: A 1 - 0.01 * (12 + 5) / 2
        let rules = maal_shared::config::MazeRules::default();
        assert!((m.oracle_score(0, &rules) - 0.915).abs() < 1e-12);
        assert!((m.oracle_score(1, &rules) - 0.855).abs() < 1e-12);
        assert_eq!(m.oracle_steps(3), 11);
    }

    #[test]
    fn middle_corridor_is_shared_by_b_and_c() {
        let m = Maze::default_maze();
        // walking right from L along row 5 brings both B and C closer for six steps
        let mut cell = m.leader_start;
        for k in 1..=6 {
            cell = m.step(cell, 3);
            assert_eq!(m.distance(1, cell), 11 - k);
            assert_eq!(m.distance(2, cell), 10 - k);
        }
        // the lower passage (down, left, down) reaches C in 3 + 9 = 12 steps (two more)
        let mut low = m.leader_start;
        for a in [1, 2, 1] {
            low = m.step(low, a);
        }
        assert_eq!(m.distance(2, low), 9);
        // the upper passage, entered by up, left, up, reaches B in 3 + 10 = 13 steps (two more)
        let mut cell = m.leader_start;
        for a in [0, 2, 0] {
            cell = m.step(cell, a);
        }
        assert_eq!(m.position(cell), (3, 7));
        assert_eq!(m.distance(1, cell), 10);
        assert_eq!(m.distance(2, cell), 13);
    }

    #[test]
    fn moves_into_walls_stay() {
        let m = Maze::default_maze();
        let f = m.follower_starts[0];
        assert_eq!(m.step(f, 2), f); // wall on the left
        assert_eq!(m.step(f, 4), f);
        assert_eq!(m.position(m.step(f, 0)), (4, 1));
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = parse_err("; c\n#A#B#\n#L.F#\n#..#\n");
        assert_eq!((e.line, e.column), (4, 5), "{e}");
        assert!(e.to_string().starts_with("m.maze:4:5: ragged row"), "{e}");
        let e = parse_err("#A#B#\n#LxF#\n#####\n");
        assert_eq!((e.line, e.column), (2, 3));
        assert!(e.message.contains("unknown character 'x'"));
        assert!(parse_err("#A#B#\n#..F#\n").message.contains("no leader"));
        assert!(parse_err("#A###\n#L.F#\n").message.contains("at least two exits"));
        assert!(parse_err("; only\n\n").message.contains("empty maze"));
        assert!(parse_err("").message.contains("empty maze"));
        assert!(parse_err("#A#B#\n#L..#\n").message.contains("no follower"));
        let e = parse_err("#A#B#\n#L#F#\n#####\n");
        assert!(e.message.contains("cannot be reached"), "{e}");
        let e = parse_err("#A#A#\n#L.F#\n");
        assert!(e.message.contains("appears twice"), "{e}");
        let e = parse_err("#A#B#\n#L.L#\n#F..#\n");
        assert!(e.message.contains("second leader"), "{e}");
    }

    #[test]
    fn an_exit_behind_another_exit_is_unreachable() {
        // C can only be reached through B
        let e = parse_err("#####\n#LFBC\n#A###\n");
        assert!(e.message.contains("exit C cannot be reached"), "{e}");
    }

    #[test]
    fn the_first_move_bound_matches_the_hand_count() {
        // fork3: A and C are 8 steps from the follower in opposite directions, B 17; the
        // leader's 5, 14 and 5. Staying costs a step on every goal (gap 1.103); going up costs
        // nothing on A and B and 2 steps on C (gap 1.083), as does going down with A and C
        // swapped (up is found first)
        let m = Maze::parse(include_str!("../../../experiments/mazes/fork3.maze"), "fork3").unwrap();
        assert_eq!((0..3).map(|g| m.oracle_steps(g)).collect::<Vec<_>>(), [8, 17, 8]);
        let b = m.first_move_bound();
        assert_eq!((b.moves.as_slice(), b.steps.as_slice()), (&[0][..], &[8, 17, 10][..]));
        assert!((b.gap - (1.0 + 1.0 + 10.0 / 8.0) / 3.0).abs() < 1e-12, "{}", b.gap);
        // hall6: staying (its up and down are walls) costs one step on A, B and C, where the
        // follower is the team's slower member; going left saves A and B that step but costs
        // C and G one each (gap 1.051), going right the reverse (1.066)
        let m = Maze::parse(include_str!("../../../experiments/mazes/hall6.maze"), "hall6").unwrap();
        assert_eq!((0..6).map(|g| m.oracle_steps(g)).collect::<Vec<_>>(), [9, 14, 11, 8, 13, 8]);
        let b = m.first_move_bound();
        assert_eq!((b.moves.as_slice(), b.steps.as_slice()), (&[STAY][..], &[10, 15, 12, 8, 13, 8][..]));
        let want = (10.0 / 9.0 + 15.0 / 14.0 + 12.0 / 11.0 + 3.0) / 6.0;
        assert!((b.gap - want).abs() < 1e-12, "{}", b.gap);
        // two followers on one start share the move: the bound is the one-follower one
        let two = m.clone().with_followers(2).first_move_bound();
        assert_eq!((two.moves, two.steps, two.gap), (vec![STAY, STAY], b.steps, b.gap));
        // followers on two starts each get their own move. A second follower at (1,1), beside
        // A, makes G the second one's (15 steps, oracle 15): staying would cost G a step, so it
        // moves (down, found before right, ties); the first goes left, which costs only C
        let mut m2 = m.clone();
        m2.follower_starts.push(m.cell_at(1, 1).unwrap());
        assert_eq!((0..6).map(|g| m2.oracle_steps(g)).collect::<Vec<_>>(), [9, 14, 11, 8, 13, 15]);
        let b2 = m2.first_move_bound();
        assert_eq!((b2.moves.as_slice(), b2.steps.as_slice()), (&[2, 1][..], &[9, 14, 13, 8, 13, 15][..]));
        assert!((b2.gap - (5.0 + 13.0 / 11.0) / 6.0).abs() < 1e-12, "{}", b2.gap);
    }

    #[test]
    fn render_round_trips_the_map() {
        let m = Maze::default_maze();
        let drawn = m.render(&[(m.leader_start, 'L'), (m.follower_starts[0], 'F')]);
        let map: String = DEFAULT_MAZE.lines().filter(|l| !l.starts_with(';')).map(|l| format!("{l}\n")).collect();
        assert_eq!(drawn, map);
    }
}
