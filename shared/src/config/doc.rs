//! docs/config.md is generated from the config's own structs: every key of every table, its
//! default (`TrainConfig::default()` as it serialises) and its doc comment. The test fails when
//! the file is not what the code says; `MAAL_BLESS=1 cargo test -p maal-shared config_doc`
//! rewrites it.

use std::path::Path;

use super::TrainConfig;

/// (table, struct, the file that defines it, what the table configures).
const TABLES: [(&str, &str, &str, &str); 13] = [
    (
        "",
        "TrainConfig",
        "config/run.rs",
        "the run: its length, seed, method, `P^i`, recognition, checkpoints, evaluation",
    ),
    (
        "env",
        "EnvConfig",
        "config/domain.rs",
        "the domain (`kind`) and its parameters; a key of another domain is refused by name",
    ),
    ("rules", "MazeRules", "config/domain.rs", "the maze's rewards and time limit"),
    ("learner", "LearnerConfig", "config/learner.rs", "the tabular learners (Q-learning, SARSA)"),
    ("dqn", "DqnConfig", "neural.rs", "DQN"),
    ("ddpg", "Td3Config", "neural.rs", "DDPG (TD3's struct with DDPG's defaults: one critic, no smoothing)"),
    ("td3", "Td3Config", "neural.rs", "TD3"),
    ("lstm", "LstmConfig", "neural.rs", "the LSTM recognizer (Simple Navigation, `recognizer = \"lstm\"`)"),
    ("marl", "MarlConfig", "marl.rs", "the value-based MARL baselines (IQL, VDN, QMIX, QTRAN, MAVEN)"),
    ("central_v", "CentralVConfig", "marl.rs", "COMA-style Central-V"),
    ("ppo", "PpoConfig", "marl.rs", "MAPPO and IPPO"),
    ("maddpg", "MaddpgConfig", "marl.rs", "MADDPG and MATD3"),
    ("explore", "ExploreConfig", "marl.rs", "every centralized baseline's common exploration setting (the maze)"),
];

/// The `pub` fields of `struct name` in `text`, each with its doc comment joined into one line.
fn fields(text: &str, name: &str) -> Vec<(String, String)> {
    let start = text.find(&format!("pub struct {name} {{")).unwrap_or_else(|| panic!("no struct {name}"));
    let mut out = Vec::new();
    let mut doc: Vec<String> = Vec::new();
    for line in text[start..].lines().skip(1) {
        let t = line.trim();
        if t == "}" {
            break;
        }
        if let Some(d) = t.strip_prefix("///") {
            doc.push(d.trim().to_string());
        } else if let Some(f) = t.strip_prefix("pub ") {
            let key = f.split(':').next().unwrap_or("").trim().to_string();
            out.push((key, doc.join(" ")));
            doc.clear();
        } else if !t.starts_with("#[") && !t.starts_with("//") {
            doc.clear();
        }
    }
    out
}

fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The whole of docs/config.md.
pub(crate) fn config_doc(src: &Path) -> String {
    let defaults: toml::Table =
        toml::from_str(&toml::to_string_pretty(&TrainConfig::default()).unwrap()).expect("the defaults parse");
    let sections: Vec<&str> = TABLES.iter().map(|t| t.0).filter(|s| !s.is_empty()).collect();
    let mut md = String::from(
        "# Configuration keys\n\n\
         Every key a run's `config.toml` (or `maal train --config FILE`) can set, by table, with its\n\
         default and meaning. An unknown key, a key of another domain and a bad value are errors\n\
         that name the file, the line and the key. `maal train` writes the resolved config of a\n\
         run, holding only the keys that run reads, to `RUN/config.toml`. Flags override the file\n\
         (docs/cli.md).\n\n\
         Generated from the structs' doc comments in `shared/src/` (see\n\
         `shared/src/config/doc.rs`; `MAAL_BLESS=1 cargo test -p maal-shared config_doc`\n\
         regenerates it, and `cargo test` fails when it is stale). A default of `unset` means the\n\
         key is absent unless given.\n",
    );
    for (table, name, file, what) in TABLES {
        let text = std::fs::read_to_string(src.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let heading = if table.is_empty() { "Top level".to_string() } else { format!("`[{table}]`") };
        md.push_str(&format!("\n## {heading}\n\n{}: `shared/src/{file}` (`{name}`).\n\n", cap(what)));
        // the top level's and `[env]`'s keys say which domains read them
        let read_by = |key: &str| -> Option<String> {
            let kinds = match table {
                "" => super::key_domains(key),
                "env" => super::env_key_domains(key),
                _ => return None,
            };
            Some(kinds.map_or("every".to_string(), |k| k.iter().map(|d| d.name()).collect::<Vec<_>>().join(", ")))
        };
        let with_domains = matches!(table, "" | "env");
        md.push_str(if with_domains {
            "| key | default | domains | meaning |\n| --- | --- | --- | --- |\n"
        } else {
            "| key | default | meaning |\n| --- | --- | --- |\n"
        });
        let values = if table.is_empty() { Some(&defaults) } else { defaults.get(table).and_then(|v| v.as_table()) };
        for (key, doc) in fields(&text, name) {
            if table.is_empty() && sections.contains(&key.as_str()) {
                continue;
            }
            let default = values.and_then(|t| t.get(&key)).map_or("unset".to_string(), |v| format!("`{v}`"));
            match read_by(&key) {
                Some(d) => md.push_str(&format!("| `{key}` | {} | {d} | {} |\n", cell(&default), cell(&doc))),
                None => md.push_str(&format!("| `{key}` | {} | {} |\n", cell(&default), cell(&doc))),
            }
        }
    }
    md
}

fn cap(s: &str) -> String {
    let mut c = s.chars();
    c.next().map_or(String::new(), |f| f.to_uppercase().collect::<String>() + c.as_str())
}

#[test]
fn config_doc_is_the_table_of_every_key() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let want = config_doc(&root.join("src"));
    let path = root.join("../docs/config.md");
    if std::env::var_os("MAAL_BLESS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let got = std::fs::read_to_string(&path).unwrap_or_default();
    let first = got.lines().zip(want.lines()).position(|(a, b)| a != b);
    assert!(
        got == want,
        "docs/config.md is not the table of the config's keys (first difference at line {}): regenerate it with \
         MAAL_BLESS=1 cargo test -p maal-shared config_doc",
        first.map_or(got.lines().count().min(want.lines().count()) + 1, |i| i + 1)
    );
    // every key the defaults serialise is a row of its own table
    let section = |heading: &str| -> String {
        let at = want.find(&format!("\n## {heading}\n")).unwrap_or_else(|| panic!("no section {heading}"));
        let rest = &want[at + 1..];
        rest[..rest[3..].find("\n## ").map_or(rest.len(), |e| e + 3)].to_string()
    };
    let defaults: toml::Table = toml::from_str(&toml::to_string_pretty(&TrainConfig::default()).unwrap()).unwrap();
    let top = section("Top level");
    let mut rows = 0;
    for (k, v) in &defaults {
        match v.as_table() {
            Some(t) => {
                let s = section(&format!("`[{k}]`"));
                for key in t.keys() {
                    assert!(s.contains(&format!("| `{key}` |")), "docs/config.md has no row for {k}.{key}");
                    rows += 1;
                }
            }
            None => assert!(top.contains(&format!("| `{k}` |")), "docs/config.md has no row for {k}"),
        }
    }
    assert!(rows > 50, "only {rows} keys in tables");
}
