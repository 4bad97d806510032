//! The run directory (docs/design.md §5): `config.toml`, `metrics.csv`, `summary.json` and
//! `checkpoints/`. Whole files are written to a temporary name and renamed, so a crash never
//! leaves a half-written result; `metrics.csv` is appended episode by episode and flushed at
//! every checkpoint, and a resume rewrites it to exactly the checkpoint's episodes.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::metrics::{Arrival, EpisodeMetrics, MetricsLayout, PairOutcome};

/// Version of the checkpoint encoding; bump it when a checkpointed type changes
/// (2: Q-tables are dense or sparse; 4: a tabular follower's goal-blind table, issue 31; 5: the
/// CartPole/Pendulum agent's state is the generic agent's, its learner optional, issue 28; 6: so
/// is the maze agent's, its table or network the learner's, issue 28; 7: IQL, VDN and QMIX hold a
/// feed-forward or a recurrent agent network, issue 27; 8: `[marl]` gained `target_tau` and
/// `weight_decay`, and a trainer may sit inside the count bonus's wrapper, issue 27).
pub const CHECKPOINT_FORMAT_VERSION: u32 = 8;
const CHECKPOINT_MAGIC: &[u8; 8] = b"MAALCKPT";

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a maal checkpoint")]
    NotACheckpoint { path: PathBuf },
    #[error("{path}: checkpoint format version {found}, this build reads version {CHECKPOINT_FORMAT_VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: corrupt checkpoint: {message}")]
    Corrupt { path: PathBuf, message: String },
    #[error("{path}, line {line}: {message}")]
    Csv { path: PathBuf, line: u64, message: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Io { path: path.to_path_buf(), source }
}

/// Write `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), RunDirError> {
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    {
        let mut f = File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(bytes).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Save a versioned bincode checkpoint atomically.
pub fn save_checkpoint<T: Serialize>(path: &Path, value: &T) -> Result<(), RunDirError> {
    let mut bytes = Vec::with_capacity(1 << 16);
    bytes.extend_from_slice(CHECKPOINT_MAGIC);
    bytes.extend_from_slice(&CHECKPOINT_FORMAT_VERSION.to_le_bytes());
    bincode::serialize_into(&mut bytes, value)
        .map_err(|e| RunDirError::Corrupt { path: path.into(), message: e.to_string() })?;
    atomic_write(path, &bytes)
}

/// Load a checkpoint written by [`save_checkpoint`], checking magic and version.
pub fn load_checkpoint<T: DeserializeOwned>(path: &Path) -> Result<T, RunDirError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    if bytes.len() < 12 || &bytes[..8] != CHECKPOINT_MAGIC {
        return Err(RunDirError::NotACheckpoint { path: path.into() });
    }
    let found = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if found != CHECKPOINT_FORMAT_VERSION {
        return Err(RunDirError::Version { path: path.into(), found });
    }
    bincode::deserialize(&bytes[12..]).map_err(|e| RunDirError::Corrupt { path: path.into(), message: e.to_string() })
}

/// Paths inside a run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    pub root: PathBuf,
}

impl RunDir {
    pub fn create(root: &Path) -> Result<Self, RunDirError> {
        std::fs::create_dir_all(root.join("checkpoints")).map_err(io_err(root))?;
        Ok(RunDir { root: root.to_path_buf() })
    }

    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.csv")
    }
    /// The greedy evaluation episodes (`eval_every > 0`).
    pub fn eval(&self) -> PathBuf {
        self.root.join("eval.csv")
    }

    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }
    /// The folder of the checkpoint taken after `episodes` episodes. A checkpoint is complete
    /// once its `env.bin` exists: the env side writes it last, after every agent's file.
    pub fn checkpoint_dir(&self, episodes: u64) -> PathBuf {
        self.root.join("checkpoints").join(format!("ep-{episodes:010}"))
    }
    /// The environment side's checkpoint (episode counter, env generator, ...).
    pub fn env_checkpoint(&self, episodes: u64) -> PathBuf {
        self.checkpoint_dir(episodes).join("env.bin")
    }
    /// Agent `id`'s checkpoint (learner, recognizer, generator).
    pub fn agent_checkpoint(&self, episodes: u64, id: usize) -> PathBuf {
        self.checkpoint_dir(episodes).join(format!("agent-{id}.bin"))
    }

    /// Make the folder for the checkpoint after `episodes` episodes.
    pub fn prepare_checkpoint(&self, episodes: u64) -> Result<(), RunDirError> {
        let d = self.checkpoint_dir(episodes);
        std::fs::create_dir_all(&d).map_err(io_err(&d))
    }

    /// The latest complete checkpoint (its episode count), if any.
    pub fn latest_checkpoint(&self) -> Result<Option<u64>, RunDirError> {
        let dir = self.root.join("checkpoints");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            return Ok(None);
        };
        let mut best = None;
        for e in entries {
            let e = e.map_err(io_err(&dir))?;
            let name = e.file_name();
            let Some(n) = name.to_str().and_then(|s| s.strip_prefix("ep-")).and_then(|s| s.parse::<u64>().ok()) else {
                continue;
            };
            if e.path().join("env.bin").exists() && best.is_none_or(|b| n > b) {
                best = Some(n);
            }
        }
        Ok(best)
    }

    /// Remove every checkpoint older than `keep` (called after `keep` is complete).
    pub fn prune_checkpoints(&self, keep: u64) -> Result<(), RunDirError> {
        let dir = self.root.join("checkpoints");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            return Ok(());
        };
        for e in entries.flatten() {
            let name = e.file_name();
            if let Some(n) = name.to_str().and_then(|s| s.strip_prefix("ep-")).and_then(|s| s.parse::<u64>().ok()) {
                if n < keep {
                    std::fs::remove_dir_all(e.path()).map_err(io_err(&e.path()))?;
                }
            }
        }
        Ok(())
    }
}

/// Column names of `metrics.csv` for the given agent names and layout: the maze's columns, then
/// (other domains) `score` and `ptr_<observer>_on_<target>`, `correct_<observer>_on_<target>`
/// for every recognition pair.
pub fn metrics_header(agents: &[String], layout: &MetricsLayout) -> Vec<String> {
    let mut h: Vec<String> = [
        "episode",
        "goal",
        "success",
        "terminated",
        "truncated",
        "steps",
        "ptr",
        "final_prediction_correct",
        "estimator_error",
        "oracle_steps",
        "oracle_gap",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    h.extend(agents.iter().map(|a| format!("return_{a}")));
    h.extend(agents.iter().map(|a| format!("shaped_return_{a}")));
    if layout.step_score {
        h.push("score".into());
    }
    for (o, t) in &layout.pair_names {
        h.push(format!("ptr_{o}_on_{t}"));
        h.push(format!("correct_{o}_on_{t}"));
    }
    for (o, t) in &layout.pair_names {
        h.extend(layout.prefix_steps.iter().map(|s| format!("correct_at{s}_{o}_on_{t}")));
    }
    if layout.arrivals {
        h.extend(agents.iter().map(|a| format!("final_distance_{a}")));
        h.extend(agents.iter().map(|a| format!("reached_{a}")));
    }
    h
}

/// `write!(out, "{x}")`, cheaper (a run writes a row of floats per episode): Ryu's shortest
/// digits laid out as `Display` lays them out (no `.0` on a whole number), and `Display`
/// itself below 1e-5 and from 1e16 on, where Ryu writes an exponent and `Display` does not.
/// The value reads back exactly. For a few values of 16-17 digits, Ryu and `Display` pick
/// different last digits, both shortest (47 of 800k in the test below).
pub fn push_f64(out: &mut String, x: f64) {
    if x.is_finite() {
        let mut b = ryu::Buffer::new();
        let s = b.format_finite(x);
        if !s.contains('e') {
            out.push_str(s.strip_suffix(".0").unwrap_or(s));
            return;
        }
    }
    use std::fmt::Write as _;
    write!(out, "{x}").expect("formatting into a String");
}

fn metrics_record(m: &EpisodeMetrics, r: &mut Vec<String>) {
    use Field::*;
    enum Field<'a> {
        F(f64),
        U(u64),
        S(&'a str),
    }
    let mut k = 0;
    // the fields go into `r`'s strings, reused from row to row
    let mut put = |r: &mut Vec<String>, v: Field| {
        if k == r.len() {
            r.push(String::new());
        }
        let out = &mut r[k];
        out.clear();
        match v {
            F(x) => push_f64(out, x),
            U(x) => out.push_str(itoa::Buffer::new().format(x)),
            S(x) => out.push_str(x),
        }
        k += 1;
    };
    let b = |v: bool| S(if v { "1" } else { "0" });
    put(r, U(m.episode));
    put(r, S(&m.goal));
    put(r, b(m.success));
    put(r, b(m.terminated));
    put(r, b(m.truncated));
    put(r, U(m.steps as u64));
    put(r, F(m.ptr));
    put(r, F(m.final_prediction_correct));
    put(r, F(m.estimator_error));
    put(r, m.oracle_steps.map_or(S(""), |v| U(v as u64)));
    put(r, m.oracle_gap.map_or(S(""), F));
    for &v in m.returns.iter().chain(&m.shaped_returns) {
        put(r, F(v));
    }
    if let Some(s) = m.score {
        put(r, F(s));
    }
    for p in &m.pairs {
        put(r, F(p.ptr));
        put(r, b(p.correct));
    }
    for &c in &m.prefix_correct {
        put(r, b(c));
    }
    for a in &m.arrivals {
        put(r, F(a.final_distance));
    }
    for a in &m.arrivals {
        put(r, b(a.reached));
    }
    r.truncate(k);
}

/// Appends rows to `metrics.csv`.
pub struct MetricsWriter {
    path: PathBuf,
    out: csv::Writer<BufWriter<File>>,
    /// The fields of the row being written, reused.
    fields: Vec<String>,
    /// When the rows were last flushed: they reach the file at least every [`FLUSH_EVERY`], so
    /// its size and time say how far a running run is (`maal sweep --status`).
    flushed: std::time::Instant,
}

/// The longest a written row waits in the buffer.
pub const FLUSH_EVERY: std::time::Duration = std::time::Duration::from_secs(2);

impl MetricsWriter {
    /// Start `metrics.csv` afresh with `rows` already in it (empty for a new run, the
    /// checkpoint's episodes on resume), written atomically.
    pub fn start(
        path: &Path,
        agents: &[String],
        layout: &MetricsLayout,
        rows: &[EpisodeMetrics],
    ) -> Result<Self, RunDirError> {
        Self::start_with(path, metrics_header(agents, layout), rows)
    }

    /// Start `eval.csv`: the columns of `metrics.csv`, except that the first, `after_episodes`,
    /// is the number of training episodes done when the evaluation episode ran.
    pub fn start_eval(
        path: &Path,
        agents: &[String],
        layout: &MetricsLayout,
        rows: &[EpisodeMetrics],
    ) -> Result<Self, RunDirError> {
        let mut header = metrics_header(agents, layout);
        header[0] = "after_episodes".into();
        Self::start_with(path, header, rows)
    }

    fn start_with(path: &Path, header: Vec<String>, rows: &[EpisodeMetrics]) -> Result<Self, RunDirError> {
        let csv_err = |e: csv::Error| RunDirError::Csv { path: path.into(), line: 0, message: e.to_string() };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(header).map_err(csv_err)?;
        let mut fields = Vec::new();
        for m in rows {
            metrics_record(m, &mut fields);
            w.write_record(&fields).map_err(csv_err)?;
        }
        let bytes =
            w.into_inner().map_err(|e| RunDirError::Csv { path: path.into(), line: 0, message: e.to_string() })?;
        atomic_write(path, &bytes)?;
        let f = std::fs::OpenOptions::new().append(true).open(path).map_err(io_err(path))?;
        let out = csv::WriterBuilder::new().has_headers(false).from_writer(BufWriter::with_capacity(1 << 16, f));
        Ok(MetricsWriter { path: path.into(), out, fields, flushed: std::time::Instant::now() })
    }

    pub fn append(&mut self, m: &EpisodeMetrics) -> Result<(), RunDirError> {
        metrics_record(m, &mut self.fields);
        self.out.write_record(&self.fields).map_err(|e| RunDirError::Csv {
            path: self.path.clone(),
            line: m.episode + 2,
            message: e.to_string(),
        })?;
        if self.flushed.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), RunDirError> {
        self.flushed = std::time::Instant::now();
        self.out.flush().map_err(io_err(&self.path))
    }
}

/// Read `metrics.csv` back (for reports).
pub fn read_metrics(path: &Path) -> Result<Vec<EpisodeMetrics>, RunDirError> {
    read_metrics_prefix(path, usize::MAX)
}

/// Read the first `n` rows of `metrics.csv` (for resume: rows after the checkpoint, possibly a
/// half-written last line of a killed run, are not read).
pub fn read_metrics_prefix(path: &Path, n: usize) -> Result<Vec<EpisodeMetrics>, RunDirError> {
    let rd = csv::Reader::from_path(path).map_err(|e| RunDirError::Csv {
        path: path.into(),
        line: 0,
        message: e.to_string(),
    })?;
    read_metrics_from(rd, path, n)
}

/// [`read_metrics`] of a file that a running training may be appending to: a last line
/// without its newline (the row being written) is left out; every complete line is read as
/// strictly as ever.
pub fn read_metrics_written(path: &Path) -> Result<Vec<EpisodeMetrics>, RunDirError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1);
    read_metrics_from(csv::Reader::from_reader(&bytes[..complete]), path, usize::MAX)
}

fn read_metrics_from<R: std::io::Read>(
    mut rd: csv::Reader<R>,
    path: &Path,
    n: usize,
) -> Result<Vec<EpisodeMetrics>, RunDirError> {
    let headers =
        rd.headers().map_err(|e| RunDirError::Csv { path: path.into(), line: 1, message: e.to_string() })?.clone();
    let n_returns = headers.iter().filter(|h| h.starts_with("return_")).count();
    let score_col = headers.iter().position(|h| h == "score");
    let pair_cols: Vec<usize> =
        headers.iter().enumerate().filter(|(_, h)| h.starts_with("ptr_")).map(|(k, _)| k).collect();
    let distance_cols: Vec<usize> =
        headers.iter().enumerate().filter(|(_, h)| h.starts_with("final_distance_")).map(|(k, _)| k).collect();
    let n_arrivals = distance_cols.len();
    let prefix_cols: Vec<usize> =
        headers.iter().enumerate().filter(|(_, h)| h.starts_with("correct_at")).map(|(k, _)| k).collect();
    let n_fields =
        11 + 2 * n_returns + score_col.is_some() as usize + 2 * pair_cols.len() + prefix_cols.len() + 2 * n_arrivals;
    let mut rows = Vec::new();
    for (i, rec) in rd.records().enumerate().take(n) {
        let line = i as u64 + 2;
        let err = |message: String| RunDirError::Csv { path: path.into(), line, message };
        let rec = rec.map_err(|e| err(e.to_string()))?;
        if rec.len() != n_fields {
            return Err(err(format!("expected {n_fields} fields, found {}", rec.len())));
        }
        let f = |k: usize| -> Result<f64, RunDirError> {
            rec[k].parse::<f64>().map_err(|_| err(format!("column {} is not a number: {:?}", &headers[k], &rec[k])))
        };
        let opt = |k: usize| -> Result<Option<f64>, RunDirError> {
            if rec[k].is_empty() {
                Ok(None)
            } else {
                f(k).map(Some)
            }
        };
        rows.push(EpisodeMetrics {
            episode: f(0)? as u64,
            goal: rec[1].to_string(),
            success: f(2)? != 0.0,
            terminated: f(3)? != 0.0,
            truncated: f(4)? != 0.0,
            steps: f(5)? as u32,
            ptr: f(6)?,
            final_prediction_correct: f(7)?,
            estimator_error: f(8)?,
            oracle_steps: opt(9)?.map(|v| v as u32),
            oracle_gap: opt(10)?,
            returns: (0..n_returns).map(|k| f(11 + k)).collect::<Result<_, _>>()?,
            shaped_returns: (0..n_returns).map(|k| f(11 + n_returns + k)).collect::<Result<_, _>>()?,
            score: score_col.map(f).transpose()?,
            pairs: pair_cols
                .iter()
                .map(|&k| Ok(PairOutcome { ptr: f(k)?, correct: f(k + 1)? != 0.0 }))
                .collect::<Result<_, RunDirError>>()?,
            arrivals: distance_cols
                .iter()
                .map(|&k| Ok(Arrival { final_distance: f(k)?, reached: f(k + n_arrivals)? != 0.0 }))
                .collect::<Result<_, RunDirError>>()?,
            prefix_correct: prefix_cols.iter().map(|&k| Ok(f(k)? != 0.0)).collect::<Result<_, RunDirError>>()?,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_f64_writes_what_display_writes() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let mut xs = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1e-5,
            9.99999e-6,
            1e-6,
            1e15,
            9.999999999999998e15,
            1e16,
            1e300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            123456789.0,
            -0.17,
            2.0 / 3.0,
        ];
        for _ in 0..200_000 {
            xs.push(f64::from_bits(rng.random::<u64>()));
            // the metrics' own ranges: rewards, ratios, KL errors, step counts
            xs.push(rng.random_range(-2.0..2.0));
            xs.push(rng.random_range(0.0..1.0f64).powi(8));
            xs.push((rng.random_range(0..2000) as f64) / 20.0);
        }
        let mut out = String::new();
        let mut other_digit = 0;
        for &x in &xs {
            out.clear();
            push_f64(&mut out, x);
            let display = format!("{x}");
            // the same value back, as short, laid out alike; Ryu and `Display` may pick two
            // different shortest digit strings when both round-trip (rare, at 16-17 digits)
            let back: f64 = out.parse().unwrap();
            assert!(
                back.to_bits() == x.to_bits() || (x.is_nan() && back.is_nan()),
                "{out} for bits {:#x}",
                x.to_bits()
            );
            assert_eq!(out.len(), display.len(), "{out} against {display}");
            if out != display {
                assert_eq!(out[..out.len() - 1], display[..display.len() - 1], "{out} against {display}");
                other_digit += 1;
            }
        }
        assert!(other_digit < xs.len() / 1000, "{other_digit} of {} differ in the last digit", xs.len());
    }

    #[test]
    fn checkpoint_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bin");
        save_checkpoint(&p, &(1u32, vec![2.5f64])).unwrap();
        let back: (u32, Vec<f64>) = load_checkpoint(&p).unwrap();
        assert_eq!(back, (1, vec![2.5]));
        assert!(!dir.path().join("x.bin.tmp").exists());
        std::fs::write(&p, b"garbage").unwrap();
        assert!(matches!(load_checkpoint::<u32>(&p), Err(RunDirError::NotACheckpoint { .. })));
        let mut bytes = CHECKPOINT_MAGIC.to_vec();
        bytes.extend_from_slice(&99u32.to_le_bytes());
        std::fs::write(&p, bytes).unwrap();
        assert!(matches!(load_checkpoint::<u32>(&p), Err(RunDirError::Version { found: 99, .. })));
    }

    /// Rows reach the file without a flush once [`FLUSH_EVERY`] has passed (what `maal sweep
    /// --status` reads), and wait in the buffer before that.
    #[test]
    fn rows_reach_the_file_at_least_every_flush_interval() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.csv");
        let names = vec!["leader".to_string()];
        let mut w = MetricsWriter::start(&p, &names, &MetricsLayout::default(), &[]).unwrap();
        let row = |episode| EpisodeMetrics {
            episode,
            goal: "A".into(),
            success: true,
            terminated: true,
            truncated: false,
            steps: 3,
            ptr: 0.5,
            final_prediction_correct: 1.0,
            estimator_error: 0.0,
            oracle_steps: None,
            oracle_gap: None,
            returns: vec![0.5],
            shaped_returns: vec![0.5],
            score: None,
            pairs: Vec::new(),
            arrivals: Vec::new(),
            prefix_correct: Vec::new(),
        };
        let lines = || std::fs::read_to_string(&p).unwrap().lines().count();
        w.append(&row(0)).unwrap();
        assert_eq!(lines(), 1, "the first row waits in the buffer");
        std::thread::sleep(FLUSH_EVERY + std::time::Duration::from_millis(100));
        w.append(&row(1)).unwrap();
        assert_eq!(lines(), 3, "both rows are in the file, unflushed by the caller");
    }

    #[test]
    fn metrics_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.csv");
        let m = EpisodeMetrics {
            episode: 3,
            goal: "B".into(),
            success: true,
            terminated: true,
            truncated: false,
            steps: 12,
            ptr: 0.25,
            final_prediction_correct: 1.0,
            estimator_error: 0.125,
            oracle_steps: Some(10),
            oracle_gap: Some(1.2),
            returns: vec![0.9, 0.8],
            shaped_returns: vec![0.95, 0.8],
            score: None,
            pairs: Vec::new(),
            arrivals: Vec::new(),
            prefix_correct: Vec::new(),
        };
        let names = vec!["leader".to_string(), "follower".to_string()];
        let mut w = MetricsWriter::start(&p, &names, &MetricsLayout::default(), std::slice::from_ref(&m)).unwrap();
        let mut m2 = m.clone();
        m2.episode = 4;
        m2.oracle_gap = None;
        w.append(&m2).unwrap();
        w.flush().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with("episode,goal,success,terminated,truncated,steps,ptr,final_prediction_correct,estimator_error,oracle_steps,oracle_gap,return_leader,return_follower,shaped_return_leader,shaped_return_follower\n"), "{text}");
        assert_eq!(read_metrics(&p).unwrap(), vec![m.clone(), m2]);
        // a killed run may leave half a line after the last checkpoint: the prefix still reads
        std::fs::OpenOptions::new().append(true).open(&p).unwrap().write_all(b"5,B,1,1").unwrap();
        assert!(read_metrics(&p).is_err());
        assert_eq!(read_metrics_prefix(&p, 1).unwrap(), vec![m.clone()]);

        // a domain scored per step, with per-pair columns
        let layout = MetricsLayout {
            step_score: true,
            pair_names: vec![("a2".into(), "a1".into()), ("a3".into(), "a2".into())],
            arrivals: false,
            prefix_steps: Vec::new(),
        };
        let mut m3 = m;
        m3.score = Some(-0.5);
        m3.pairs = vec![PairOutcome { ptr: 0.25, correct: true }, PairOutcome { ptr: 1.0, correct: false }];
        let mut w = MetricsWriter::start(&p, &names, &layout, std::slice::from_ref(&m3)).unwrap();
        w.flush().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            text.lines()
                .next()
                .unwrap()
                .ends_with(",score,ptr_a2_on_a1,correct_a2_on_a1,ptr_a3_on_a2,correct_a3_on_a2"),
            "{text}"
        );
        assert_eq!(read_metrics(&p).unwrap(), vec![m3.clone()]);

        // and with each agent's final distance and touch (Simple Navigation)
        let layout = MetricsLayout { arrivals: true, prefix_steps: vec![10, 20], ..layout };
        let mut m4 = m3;
        m4.prefix_correct = vec![false, true, true, true];
        m4.arrivals =
            vec![Arrival { final_distance: 0.125, reached: true }, Arrival { final_distance: 1.5, reached: false }];
        let mut w = MetricsWriter::start(&p, &names, &layout, std::slice::from_ref(&m4)).unwrap();
        w.flush().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        assert!(
            header.ends_with(
                ",correct_a3_on_a2,correct_at10_a2_on_a1,correct_at20_a2_on_a1,correct_at10_a3_on_a2,\
                 correct_at20_a3_on_a2,final_distance_leader,final_distance_follower,reached_leader,reached_follower"
            ),
            "{text}"
        );
        assert!(lines.next().unwrap().ends_with(",0,1,1,1,0.125,1.5,1,0"), "{text}");
        assert_eq!(read_metrics(&p).unwrap(), vec![m4]);
    }
}
